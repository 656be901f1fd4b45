"""The ``[uncertainty]`` section: parameter boxes with an affine FE model.

A problem file may declare relative boxes on named physical parameters, a range of
inherent modal damping, a required damping floor and a truth model::

    [uncertainty]
    EI = 0.10                     # +-10 % on the bending stiffness of every element
    rhoA = [-0.05, 0.10]          # -5 % .. +10 % on the mass per length
    root_translational = 0.20     # +-20 % on a (calibrated) root spring
    damping_ratio = [0.002, 0.01] # inherent modal damping range (absolute)
    min_damping = 1e-3            # damping ratio an engineer requires (the floor)
    truth = {elements = 40}       # or {file = "other.toml", labels = {y5 = "y17"}}

Names by structure kind: beams ``EI``, ``rhoA`` (``{each = w}`` for one parameter
per element), ``root_translational``, ``root_rotational``, ``tip_mass``,
``tip_inertia``; chains ``masses``, ``springs``, ``pads`` (``{each = w}`` per item);
``matrices`` problems ``M``, ``K``, ``K_V`` (scalings of the whole matrix).

Every parameter enters **affinely**: with ``q`` the parameter vector (a multiplier,
nominal 1, for a structural parameter; the damping ratio itself for
``damping_ratio``)

    M(q) = M_r + sum_k q_k M_k,   K(q) = K_r + sum_k q_k K_k,
    C(q) = C_r + sum_k q_k C_k,   K_V(q) = K_V,r + sum_k q_k K_V,k.

Beam element matrices are linear in ``EI`` and ``rhoA`` (thesis Eq 163-164), the root
springs and the tip mass and inertia are rank-one additions; the inherent damping is
``C(zeta) = zeta C_1`` with ``C_1 = 2 M0 Phi0 diag(omega0) Phi0' M0`` from the
**nominal** mass-normalised modes, exactly the ``[weights] damping_ratio`` mechanism
(:func:`fsf_opt.model.problem.with_modal_damping`), so that ``C`` is affine in
``zeta``.  (At a perturbed ``M``, ``K`` this damping is no longer exactly modal; it is
the damping matrix of the nominal model, scaled.)  Calibrated springs keep their
calibrated values: the box is around them, they are not re-calibrated.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from fsf_opt._errors import ProblemFileError
from fsf_opt.model.builders import beam_element_matrices, spring_mass_chain
from fsf_opt.model.limits import MAX_BOX_ENTRIES, MAX_DOFS
from fsf_opt.model.structure import Structure

#: Parameter names by ``structure.kind``.
NAMES = {
    "beam": ("EI", "rhoA", "root_translational", "root_rotational", "tip_mass", "tip_inertia"),
    "chain": ("masses", "springs", "pads"),
    "matrices": ("M", "K", "K_V"),
}
#: Keys of ``[uncertainty]`` besides the parameter names.
OTHER_KEYS = ("damping_ratio", "min_damping", "truth")


@dataclass(frozen=True, kw_only=True)
class Parameter:
    """One uncertain parameter ``q`` in ``[low, high]`` (nominal ``nominal``).

    ``dM``, ``dK``, ``dC``, ``dKV`` are the derivatives of the matrices with respect
    to ``q`` (``None`` for zero); the model is affine, so they are exact.
    """

    name: str
    nominal: float
    low: float
    high: float
    dM: np.ndarray | None = None
    dK: np.ndarray | None = None
    dC: np.ndarray | None = None
    dKV: np.ndarray | None = None


@dataclass(frozen=True, kw_only=True)
class Uncertainty:
    """A parameter box over an affine structure model, a damping floor and a truth model.

    Attributes
    ----------
    parameters
        The uncertain parameters (order = order of the box coordinates).
    min_damping
        The required damping ratio of every physical pole (``None``: the default floor).
    truth
        ``{"elements": k}`` or ``{"file": path, "labels": {...}}`` (``None``: none).
    source
        The raw problem dictionary (used by :mod:`fsf_opt.model.truth`), and its path.
    """

    parameters: tuple[Parameter, ...]
    min_damping: float | None = None
    truth: dict | None = None
    source: dict = field(default_factory=dict, repr=False)
    path: str = ""

    @property
    def names(self) -> tuple[str, ...]:
        """Parameter names, in box order."""
        return tuple(p.name for p in self.parameters)

    def box(self) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper bounds ``(lo, hi)`` of ``q``."""
        return (np.array([p.low for p in self.parameters], dtype=float),
                np.array([p.high for p in self.parameters], dtype=float))

    def nominal(self) -> np.ndarray:
        """Nominal ``q``."""
        return np.array([p.nominal for p in self.parameters], dtype=float)

    def structure_at(self, s: Structure, q: np.ndarray) -> Structure:
        """The structure ``s`` (the nominal one) at the parameter point ``q``."""
        M, K, C, KV = (np.array(x, dtype=float, copy=True) if x is not None else None
                       for x in (s.M, s.K, s.C, s.K_V))
        for p, qk in zip(self.parameters, np.asarray(q, dtype=float), strict=True):
            d = qk - p.nominal
            for mat, dm in ((M, p.dM), (K, p.dK), (C, p.dC), (KV, p.dKV)):
                if dm is not None and mat is not None:
                    mat += d * dm
        return Structure(M=M, K=K, D=s.D, C=C, K_V=KV, b=s.b, dof_labels=s.dof_labels,
                         actuator_labels=s.actuator_labels, name=s.name)

    def problem_at(self, problem: Any, q: np.ndarray) -> Any:
        """``problem`` with its structure at ``q`` (same design data, weights, filters)."""
        return replace(problem, structure=self.structure_at(problem.structure, q))

    def describe(self) -> str:
        """``"EI in [0.9, 1.1], damping_ratio in [0.002, 0.01]"``."""
        return ", ".join(f"{p.name} in [{p.low:.4g}, {p.high:.4g}]" for p in self.parameters)


def _width(value: Any, where: str) -> tuple[float, float]:
    """``0.1`` -> ``(-0.1, 0.1)``; ``[-0.05, 0.1]`` -> itself (checked)."""
    if isinstance(value, bool):
        raise ProblemFileError(f"`{where}` must be a number or [low, high]; got {value!r}")
    if isinstance(value, int | float):
        w = float(value)
        if not np.isfinite(w) or w < 0:
            raise ProblemFileError(f"`{where}` is a relative box width and must be >= 0; "
                                   f"got {value!r}")
        lo, hi = -w, w
    elif (isinstance(value, list) and len(value) == 2
          and all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)):
        lo, hi = float(value[0]), float(value[1])
        if not (np.isfinite(lo) and np.isfinite(hi)) or not lo <= 0 <= hi:
            raise ProblemFileError(f"`{where}` = [low, high] needs low <= 0 <= high (a box "
                                   f"around the nominal value); got {value!r}")
    else:
        raise ProblemFileError(f"`{where}` must be a number (+- relative width) or "
                               f"[low, high]; got {value!r}")
    if lo <= -1:
        raise ProblemFileError(f"`{where}`: a relative change of {lo:g} would make the "
                               "parameter non-positive")
    return lo, hi


def _components(kind: str, name: str, ssec: dict, s: Structure, calibrated: dict
                ) -> Iterator[tuple[str, str, np.ndarray]]:
    """``(label, matrix, nominal contribution)`` of a parameter, one at a time (see module
    docstring): a parameter on the sum of its components never holds them all."""
    N = s.n_dof
    if kind == "matrices":
        mat = {"M": s.M, "K": s.K, "K_V": s.K_V}[name]
        if mat is None:
            raise ProblemFileError(f"`uncertainty.{name}`: the structure has no {name}")
        return iter([(name, {"K_V": "KV"}.get(name, name), np.array(mat))])
    if kind == "beam":
        return _beam_components(name, ssec, s, calibrated)
    return _chain_components(name, ssec, s, N)


def _count(kind: str, name: str, value: Any, ssec: dict, N: int) -> int:
    """How many parameters ``name`` makes: one, or (``{each = w}``) one per component."""
    if not isinstance(value, dict):
        return 1
    if kind == "beam" and name in ("EI", "rhoA"):
        return int(ssec["elements"])
    return N + 1 if kind == "chain" else 1


def _check_box_size(sec: dict, kind: str, ssec: dict, N: int) -> None:
    """Raise before building the box if its derivative matrices would exceed
    :data:`MAX_BOX_ENTRIES` numbers."""
    count = sum(_count(kind, name, sec[name], ssec, N) for name in NAMES[kind] if name in sec)
    count += "damping_ratio" in sec
    if count * N * N > MAX_BOX_ENTRIES:
        raise ProblemFileError(f"[uncertainty]: {count} parameters on a {N}-DOF model hold "
                               f"{count} dense {N} x {N} matrices, more than the "
                               f"{MAX_BOX_ENTRIES:g} numbers fsf-opt takes (MAX_BOX_ENTRIES); "
                               "fix: fewer `{each = w}` boxes or a smaller model")


def _beam_components(name: str, ssec: dict, s: Structure, cal: dict) -> Iterator:
    def val(key: str, default: float = 0.0) -> float:
        v = ssec.get(key, default)
        return float(cal[key] if v == "calibrate" else v)

    ne = int(ssec["elements"])
    nn = 2 * (ne + 1)
    clamped = bool(ssec.get("clamped", False))

    def cut(a: np.ndarray) -> np.ndarray:
        return a[2:, 2:] if clamped else a

    def unit(i: int, x: float) -> np.ndarray:
        a = np.zeros((nn, nn))
        a[i, i] = x
        return cut(a)

    if name in ("EI", "rhoA"):
        ke, me = beam_element_matrices(val("E") * val("I"), val("rho") * val("area"),
                                       val("length") / ne)
        for e in range(ne):
            a = np.zeros((nn, nn))
            a[2 * e:2 * e + 4, 2 * e:2 * e + 4] = ke if name == "EI" else me
            yield f"{name}[{e + 1}]", "K" if name == "EI" else "M", cut(a)
        return
    if name.startswith("root_") and clamped:
        raise ProblemFileError(f"`uncertainty.{name}`: the beam is clamped (no root springs)")
    where = {"root_translational": (0, "K"), "root_rotational": (1, "K"),
             "tip_mass": (nn - 2, "M"), "tip_inertia": (nn - 1, "M")}[name]
    x = val(name)
    if x == 0:
        raise ProblemFileError(f"`uncertainty.{name}`: the structure has no {name} "
                               "(it is 0), so a relative box on it means nothing")
    yield name, where[1], unit(where[0], x)


def _chain_components(name: str, ssec: dict, s: Structure, N: int) -> Iterator:
    if name == "masses":
        m = np.diag(s.M)
        for i in range(N):
            yield f"masses[{i + 1}]", "M", np.diag(np.eye(N)[i] * m[i])
        return
    if name == "pads":
        if s.K_V is None:
            raise ProblemFileError("`uncertainty.pads`: the chain has no pads")
        kv = np.diag(s.K_V)
        for i in range(N):
            if kv[i] != 0:
                yield f"pads[{i + 1}]", "KV", np.diag(np.eye(N)[i] * kv[i])
        return
    v = ssec.get("springs")
    k = np.array([v] * (N + 1) if np.ndim(v) == 0 else v, dtype=float)
    for i, ki in enumerate(k):
        if ki == 0:
            continue
        e = np.zeros(k.size)
        e[i] = ki
        Ki = spring_mass_chain(masses=np.ones(N), springs=e).K
        yield f"springs[{i + 1}]", "K", np.array(Ki)


def _group(name: str, value: Any, comps: Iterator, where: str) -> list[Parameter]:
    """One parameter per component (``{each = w}``) or one for their sum."""
    each = isinstance(value, dict)
    if each:
        if set(value) != {"each"}:
            raise ProblemFileError(f"`{where}` as a table takes only `each` (one box per "
                                   f"element); got {sorted(value)}")
        value = value["each"]
    lo, hi = _width(value, where)
    if each:
        groups = list(comps)
    else:
        first = next(comps, None)
        if first is None:
            return []
        total = np.array(first[2], dtype=float)
        for c in comps:
            total += c[2]
        groups = [(name, first[1], total)]
    out = []
    for label, kind, mat in groups:
        dm = {"M": None, "K": None, "KV": None}
        dm[kind] = mat
        out.append(Parameter(name=label, nominal=1.0, low=1.0 + lo, high=1.0 + hi,
                             dM=dm["M"], dK=dm["K"], dKV=dm["KV"]))
    return out


def damping_matrix(s: Structure) -> np.ndarray:
    """``C_1 = 2 M Phi diag(omega) Phi' M`` of the structure's own (nominal) modes, so that
    ``zeta C_1`` is the modal damping of :func:`fsf_opt.model.problem.with_modal_damping`."""
    from scipy.linalg import eigh

    lam, phi = eigh(s.K, s.M)
    Mphi = s.M @ phi
    C1 = (Mphi * (2 * np.sqrt(np.clip(lam, 0.0, None)))) @ Mphi.T
    return 0.5 * (C1 + C1.T)


def parse_uncertainty(sec: Any, *, kind: str, ssec: dict, structure: Structure,
                      calibrated: dict, zeta0: float, data: dict, path: str = ""
                      ) -> Uncertainty | None:
    """Validate ``[uncertainty]`` and build its affine model (see module docstring).

    Parameters
    ----------
    sec
        The ``[uncertainty]`` table (``None``: no section).
    kind, ssec
        ``structure.kind`` and the ``[structure]`` table (files resolved).
    structure
        The nominal structure (calibrated, with the nominal modal damping).
    calibrated
        Calibrated values of the ``"calibrate"`` fields, by name.
    zeta0
        The nominal ``[weights] damping_ratio``.
    data, path
        The whole problem dictionary and its file (for the truth model).

    Raises
    ------
    ProblemFileError
        A bad field; the message names it (``uncertainty.EI``, ...).
    """
    if sec is None:
        return None
    if not isinstance(sec, dict):
        raise ProblemFileError("[uncertainty] must be a table")
    names = NAMES[kind]
    unknown = set(sec) - set(names) - set(OTHER_KEYS)
    if unknown:
        raise ProblemFileError(f"`uncertainty.{sorted(unknown)[0]}` is not a parameter of a "
                               f"{kind!r} structure; known: {', '.join(names + OTHER_KEYS)}")
    _check_box_size(sec, kind, ssec, structure.n_dof)
    params: list[Parameter] = []
    for name in names:
        if name in sec:
            comps = _components(kind, name, ssec, structure, calibrated)
            params += _group(name, sec[name], comps, f"uncertainty.{name}")
    if "damping_ratio" in sec:
        params.append(_damping_parameter(sec["damping_ratio"], structure, zeta0))
    floor = sec.get("min_damping")
    if floor is not None:
        if isinstance(floor, bool) or not isinstance(floor, int | float) \
                or not 0 <= floor < 1:
            raise ProblemFileError(f"`uncertainty.min_damping` must be a damping ratio in "
                                   f"[0, 1); got {floor!r}")
        floor = float(floor)
    truth = _truth_spec(sec.get("truth"), kind, ssec, structure)
    return Uncertainty(parameters=tuple(params), min_damping=floor, truth=truth,
                       source=data, path=path)


def _damping_parameter(value: Any, s: Structure, zeta0: float) -> Parameter:
    where = "uncertainty.damping_ratio"
    if (not isinstance(value, list) or len(value) != 2
            or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)):
        raise ProblemFileError(f"`{where}` must be [low, high] (absolute damping ratios); "
                               f"got {value!r}")
    lo, hi = float(value[0]), float(value[1])
    if not 0 <= lo <= hi < 1:
        raise ProblemFileError(f"`{where}` must satisfy 0 <= low <= high < 1; got {value!r}")
    if not lo <= zeta0 <= hi:
        raise ProblemFileError(f"`{where}` = {value!r} must contain the nominal "
                               f"`weights.damping_ratio` = {zeta0:g}")
    return Parameter(name="damping_ratio", nominal=zeta0, low=lo, high=hi,
                     dC=damping_matrix(s))


def _truth_spec(value: Any, kind: str, ssec: dict, s: Structure) -> dict | None:
    where = "uncertainty.truth"
    if value is None:
        return None
    if not isinstance(value, dict):
        raise ProblemFileError(f"`{where}` must be {{elements = k}} or {{file = ..., labels = "
                               f"{{...}}}}; got {value!r}")
    if set(value) == {"elements"}:
        ne, coarse = value["elements"], ssec.get("elements")
        if kind != "beam":
            raise ProblemFileError(f"`{where}.elements` needs a beam; this is a {kind!r} "
                                   "structure (use {file = ..., labels = {...}})")
        if isinstance(ne, bool) or not isinstance(ne, int) or ne < coarse or ne % coarse:
            raise ProblemFileError(f"`{where}.elements` must be a whole multiple of the "
                                   f"{coarse} elements of the model; got {ne!r}")
        if 2 * ne + 2 > MAX_DOFS:
            raise ProblemFileError(f"`{where}.elements` = {ne} makes a {2 * ne + 2}-DOF truth "
                                   f"model, more than the {MAX_DOFS} DOFs fsf-opt takes "
                                   f"(MAX_DOFS); fix: at most {MAX_DOFS // 2 - 1} elements")
        return {"elements": ne, "factor": ne // coarse}
    if "file" in value and set(value) <= {"file", "labels"}:
        labels = value.get("labels", {})
        if not isinstance(value["file"], str) or not isinstance(labels, dict) \
                or not all(isinstance(v, str) for v in labels.values()):
            raise ProblemFileError(f"`{where}` needs file = \"path.toml\" and labels = "
                                   "{coarse = \"fine\", ...}")
        bad = [k for k in labels if k not in s.dof_labels]
        if bad:
            raise ProblemFileError(f"`{where}.labels`: {bad[0]!r} is not a DOF label of this "
                                   "model")
        return {"file": value["file"], "labels": dict(labels)}
    raise ProblemFileError(f"`{where}` must be {{elements = k}} or {{file = ..., labels = "
                           f"{{...}}}}; got keys {sorted(value)}")


def scaling_box(s: Structure, pct: float) -> Uncertainty:
    """Today's ``--robust PCT``: ``M``, ``K`` and ``K_V`` each scaled by ``1 +- PCT/100``."""
    w = float(pct) / 100.0
    params = [Parameter(name="M", nominal=1.0, low=1 - w, high=1 + w, dM=np.array(s.M)),
              Parameter(name="K", nominal=1.0, low=1 - w, high=1 + w, dK=np.array(s.K))]
    if s.is_viscoelastic:
        params.append(Parameter(name="K_V", nominal=1.0, low=1 - w, high=1 + w,
                                dKV=np.array(s.K_V)))
    return Uncertainty(parameters=tuple(params))
