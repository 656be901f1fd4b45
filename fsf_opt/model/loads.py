"""Loads: the ``[disturbance]`` and ``[outputs]`` sections of a problem file.

``[disturbance]`` states a stochastic load::

    kind = "ground"                 # M w'' + C w' + K w = D u - M r a_g
    influence = ["m*"]              # r: labels (weight 1) or {label = value}; default all ones
    # kind = "force"; pattern = {m5 = 1.0} (one input) or an N x k matrix (k inputs)
    spectrum = "kanai_tajimi"       # "white", "kanai_tajimi", "clough_penzien", "davenport"
    S0 = 0.01                       # two-sided PSD of the white noise w
    omega_g = 15.6                  # rad/s   (Kanai-Tajimi ground filter)
    zeta_g = 0.6
    omega_f = 1.6                   # rad/s   (Clough-Penzien high-pass, clough_penzien only)
    zeta_f = 0.6
    # spectrum = "davenport"; U = 30.0 (m/s), L = 1200.0 (m): a wind force, kind = "force"

Convention: ``w`` is white noise with the **two-sided** power spectral density ``S0``
over ``-inf < omega < inf``, so ``E[w(t) w(s)] = 2 pi S0 delta(t - s)``.  For a white
spectrum ``w`` is the load itself (the ground acceleration, or the force of each pattern
column); otherwise it drives the shaping filter (:func:`shaping_filter`), whose output is
the ground acceleration (Kanai-Tajimi: ``a_g = (2 zg wg s + wg^2) / (s^2 + 2 zg wg s + wg^2)
w``; Clough-Penzien: that times ``s^2 / (s^2 + 2 zf wf s + wf^2)``).

``[outputs]`` names the physical responses of the disturbance index
``J_d = E[z'z] = sum_i q_i E[y_i^2] + E[u'R_d u]`` in stationary response::

    displacement = {m10 = 1.0}                        # label = weight q_i
    drift = [{upper = "m1", weight = 1.0},           # w_upper - w_lower (lower: ground)
             {upper = "m2", lower = "m1", weight = 1.0}]
    acceleration = ["m10"]                            # absolute; reported, not in J_d
    force = {u1 = 1e-4, u2 = 1e-4}                    # R_d = diag (default: weights.R)

Absolute accelerations ``w'' + r a_g`` depend on ``u`` directly (a cross weight the
index does not take), so they are reported (stationary RMS and time histories) but never
weighted in ``J_d``.
"""

from __future__ import annotations

import fnmatch
import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from fsf_opt._errors import InputError, ProblemFileError
from fsf_opt.model.problem_sections import check_fields

__all__ = ["Disturbance", "Loads", "Outputs", "disturbance_covariance", "index_of",
           "initial_view", "parse_loads", "shaping_filter", "with_index"]

SPECTRA = {"white": (), "kanai_tajimi": ("omega_g", "zeta_g"),
           "clough_penzien": ("omega_g", "zeta_g", "omega_f", "zeta_f"),
           "davenport": ("U", "L")}
_GROUND_SPECTRA = ("kanai_tajimi", "clough_penzien")
_PARAMS = {"omega_g", "zeta_g", "omega_f", "zeta_f", "U", "L"}
_DIST_KEYS = {"kind", "influence", "pattern", "spectrum", "S0", *_PARAMS}
_OUT_KEYS = {"displacement", "drift", "acceleration", "force"}


@dataclass(frozen=True, kw_only=True)
class Disturbance:
    """A stochastic load ``f = E w`` (``E``: N x k) with white ``w`` of two-sided PSD ``S0``
    or a shaping filter in front of it (ground motion: ``E = -M r``)."""

    kind: str
    E: np.ndarray
    spectrum: str
    S0: float
    params: tuple[tuple[str, float], ...] = ()

    @property
    def intensity(self) -> float:
        """``2 pi S0``: ``E[w(t) w(s)'] = 2 pi S0 I delta(t - s)``."""
        return 2.0 * math.pi * self.S0

    def param(self, key: str) -> float:
        """A spectrum parameter (``omega_g``, ...)."""
        return dict(self.params)[key]


@dataclass(frozen=True, kw_only=True)
class Outputs:
    """Performance outputs: rows ``Cw`` on ``w`` with weights ``q`` (displacements and
    drifts), accelerated DOFs (reported only), and the control weight ``R`` (or ``None``)."""

    names: tuple[str, ...]
    Cw: np.ndarray
    q: np.ndarray
    acceleration: tuple[str, ...] = ()
    R: np.ndarray | None = None


@dataclass(frozen=True, kw_only=True)
class Loads:
    """``[disturbance]`` and ``[outputs]`` of a problem (``initial``: the problem's own
    ``(Q, R, X0_spec)`` in its disturbance view, :func:`with_index`)."""

    disturbance: Disturbance
    outputs: Outputs
    initial: tuple | None = None


def _number(value: Any, name: str, *, positive: bool = True) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ProblemFileError(f"`{name}` must be a number; got {value!r}")
    v = float(value)
    if not math.isfinite(v) or (v <= 0 if positive else v < 0):
        raise InputError(f"`{name}` must be a finite {'positive' if positive else 'non-negative'}"
                         f" number; got {value!r}")
    return v


def _labels(pattern: str, labels: tuple[str, ...], name: str) -> list[int]:
    hits = [i for i, lab in enumerate(labels) if fnmatch.fnmatchcase(lab, pattern)]
    if not hits:
        raise InputError(f"`{name}` names the unknown DOF {pattern!r}; DOFs: "
                         f"{', '.join(labels[:8])}{' ...' if len(labels) > 8 else ''}")
    return hits


def _vector(spec: Any, labels: tuple[str, ...], name: str) -> np.ndarray:
    """A DOF vector from labels (weight 1) or ``{label = value}``."""
    out = np.zeros(len(labels))
    if isinstance(spec, list) and all(isinstance(v, str) for v in spec) and spec:
        spec = dict.fromkeys(spec, 1.0)
    if not isinstance(spec, dict) or not spec:
        raise ProblemFileError(f"`{name}` must be a list of DOF labels or a table "
                               "{label = value}")
    for lab, v in spec.items():
        val = _number(v, f"{name}.{lab}", positive=False)
        out[_labels(str(lab), labels, name)] = val
    return out


def _disturbance(sec: dict, structure) -> Disturbance:
    check_fields(sec, _DIST_KEYS, "disturbance")
    labels, N = structure.dof_labels, structure.n_dof
    kind = sec.get("kind", "ground")
    if kind == "ground":
        if "pattern" in sec:
            raise ProblemFileError("`disturbance.pattern` is for kind = \"force\"; ground motion "
                                   "takes `disturbance.influence`")
        r = (_vector(sec["influence"], labels, "disturbance.influence") if "influence" in sec
             else np.ones(N))
        E = -(structure.M @ r)[:, None]
    elif kind == "force":
        if "pattern" not in sec:
            raise ProblemFileError("[disturbance] kind = \"force\" needs `pattern` (labels, "
                                   "{label = weight} or an N x k matrix)")
        E = _pattern(sec["pattern"], labels)
    else:
        raise ProblemFileError(f"`disturbance.kind` must be \"ground\" or \"force\"; got {kind!r}")
    if not np.any(E):
        raise InputError("the disturbance acts on no DOF (`disturbance.pattern`/`influence` "
                         "is zero): give a non-zero load")
    spectrum = sec.get("spectrum", "white")
    if spectrum not in SPECTRA:
        raise ProblemFileError(f"`disturbance.spectrum` must be one of {', '.join(SPECTRA)}; "
                               f"got {spectrum!r}")
    if spectrum in _GROUND_SPECTRA and kind != "ground":
        raise InputError(f"`disturbance.spectrum` = {spectrum!r} is a ground-motion spectrum: "
                         "use kind = \"ground\" or spectrum = \"white\"")
    if spectrum == "davenport" and (kind != "force" or E.shape[1] != 1):
        raise InputError("`disturbance.spectrum` = \"davenport\" is a wind force: use kind = "
                         "\"force\" with one pattern column ({label = weight})")
    if "S0" not in sec:
        raise ProblemFileError("[disturbance] needs `S0` (two-sided PSD of the white noise)")
    S0 = _number(sec["S0"], "disturbance.S0")
    unused = _PARAMS & set(sec) - set(SPECTRA[spectrum])
    if unused:
        raise ProblemFileError(f"[disturbance] spectrum = {spectrum!r} takes no "
                               f"{', '.join(sorted(unused))}")
    params = []
    for key in SPECTRA[spectrum]:
        if key not in sec:
            raise ProblemFileError(f"[disturbance] spectrum = {spectrum!r} needs `{key}`")
        params.append((key, _number(sec[key], f"disturbance.{key}")))
    return Disturbance(kind=kind, E=E, spectrum=spectrum, S0=S0, params=tuple(params))


def _pattern(spec: Any, labels: tuple[str, ...]) -> np.ndarray:
    N = len(labels)
    if isinstance(spec, list) and spec and all(isinstance(r, list) for r in spec):
        try:
            E = np.array(spec, dtype=float)
        except (TypeError, ValueError):
            raise ProblemFileError("`disturbance.pattern` must be a matrix of numbers") from None
        if E.ndim != 2 or E.shape[0] != N:
            raise InputError(f"`disturbance.pattern` must be an {N} x k matrix (one row per "
                             f"DOF); got shape {E.shape}")
        if not np.all(np.isfinite(E)):
            raise InputError("`disturbance.pattern` has NaN or infinite entries")
        return E
    return _vector(spec, labels, "disturbance.pattern")[:, None]


def _outputs(sec: dict, structure) -> Outputs:
    check_fields(sec, _OUT_KEYS, "outputs")
    labels, N = structure.dof_labels, structure.n_dof
    names, rows, q = [], [], []
    disp = sec.get("displacement", {})
    if not isinstance(disp, dict):
        raise ProblemFileError("`outputs.displacement` must be a table {label = weight}")
    for lab, w in disp.items():
        row = np.zeros(N)
        row[structure.dof_index(_one(lab, labels, "outputs.displacement"))] = 1.0
        names.append(str(lab))
        rows.append(row)
        q.append(_number(w, f"outputs.displacement.{lab}", positive=False))
    drifts = sec.get("drift", [])
    if not isinstance(drifts, list) or not all(isinstance(d, dict) for d in drifts):
        raise ProblemFileError("`outputs.drift` must be a list of tables "
                               "{upper = LABEL, lower = LABEL, weight = W}")
    for k, d in enumerate(drifts):
        bad = set(d) - {"upper", "lower", "weight"}
        if bad or "upper" not in d:
            raise ProblemFileError(f"`outputs.drift[{k}]` needs `upper` (and optional `lower`, "
                                   f"`weight`); got {', '.join(sorted(d))}")
        row = np.zeros(N)
        row[structure.dof_index(_one(d["upper"], labels, f"outputs.drift[{k}].upper"))] += 1.0
        lower = d.get("lower")
        if lower is not None:
            i = structure.dof_index(_one(lower, labels, f"outputs.drift[{k}].lower"))
            row[i] -= 1.0
        names.append(f"{d['upper']}-{lower if lower is not None else 'ground'}")
        rows.append(row)
        q.append(_number(d.get("weight", 1.0), f"outputs.drift[{k}].weight", positive=False))
    acc = sec.get("acceleration", [])
    if not isinstance(acc, list):
        raise ProblemFileError("`outputs.acceleration` must be a list of DOF labels")
    acc = tuple(_one(a, labels, "outputs.acceleration") for a in acc)
    R = _force(sec["force"], structure) if "force" in sec else None
    if not rows:
        raise ProblemFileError("[outputs] needs at least one `displacement` or `drift` (the "
                               "accelerations are reported only)")
    if not any(v > 0 for v in q):
        raise InputError("[outputs] needs a positive weight on at least one `displacement` or "
                         "`drift` (all are 0: J_d would weigh the control force only)")
    return Outputs(names=tuple(names), Cw=np.array(rows), q=np.array(q), acceleration=acc, R=R)


def _one(label: Any, labels: tuple[str, ...], name: str) -> str:
    if not isinstance(label, str) or label not in labels:
        raise InputError(f"`{name}` names the unknown DOF {label!r}; DOFs: "
                         f"{', '.join(labels[:8])}{' ...' if len(labels) > 8 else ''}")
    return label


def _force(spec: Any, structure) -> np.ndarray:
    acts = structure.actuator_labels
    if not isinstance(spec, dict) or set(spec) != set(acts):
        raise InputError(f"`outputs.force` must give a positive weight to every actuator "
                         f"({', '.join(acts)}), e.g. {{{acts[0]} = 1e-4}}")
    return np.diag([_number(spec[a], f"outputs.force.{a}") for a in acts])


def parse_loads(disturbance: Any, outputs: Any, structure) -> Loads | None:
    """The :class:`Loads` of a problem's ``[disturbance]`` and ``[outputs]`` tables (both or
    neither), or ``None``.

    Raises
    ------
    ProblemFileError, InputError
        A missing, unknown or ill-typed field; a negative or NaN spectrum parameter; an
        unknown DOF or actuator label; a pattern of the wrong shape.
    """
    if disturbance is None and outputs is None:
        return None
    for name, sec in (("disturbance", disturbance), ("outputs", outputs)):
        if sec is None:
            other = "outputs" if name == "disturbance" else "disturbance"
            raise ProblemFileError(f"[{other}] needs a [{name}] section too")
        if not isinstance(sec, dict):
            raise ProblemFileError(f"[{name}] must be a table")
    return Loads(disturbance=_disturbance(disturbance, structure),
                 outputs=_outputs(outputs, structure))


def shaping_filter(d: Disturbance) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """``(As, Bs, Cs)`` of the ground-motion filter ``xs' = As xs + Bs w``, ``a_g = Cs xs``
    (no feedthrough), or ``None`` for a white spectrum.

    Kanai-Tajimi on ``xs = [x1, x1']``: ``x1'' = -2 zg wg x1' - wg^2 x1 - w`` and
    ``a_g = x1'' + w = -(wg^2 x1 + 2 zg wg x1')``.  Clough-Penzien appends
    ``x2'' = -2 zf wf x2' - wf^2 x2 + a_kt`` with output ``x2'' = a_kt - wf^2 x2 -
    2 zf wf x2'``.  Davenport: the rational fit of :mod:`fsf_opt.model.wind`.
    """
    if d.spectrum == "white":
        return None
    if d.spectrum == "davenport":
        from fsf_opt.model.wind import davenport_filter

        return davenport_filter(d.param("U"), d.param("L"))
    wg, zg = d.param("omega_g"), d.param("zeta_g")
    As = np.array([[0.0, 1.0], [-wg**2, -2 * zg * wg]])
    Bs = np.array([[0.0], [-1.0]])
    Cs = np.array([[-wg**2, -2 * zg * wg]])
    if d.spectrum == "clough_penzien":
        wf, zf = d.param("omega_f"), d.param("zeta_f")
        A2 = np.array([[0.0, 1.0], [-wf**2, -2 * zf * wf]])
        As = np.block([[As, np.zeros((2, 2))], [np.vstack([np.zeros((1, 2)), Cs]), A2]])
        Bs = np.vstack([Bs, np.zeros((2, 1))])
        Cs = np.hstack([Cs, [[-wf**2, -2 * zf * wf]]])
    return As, Bs, Cs


def disturbance_covariance(problem) -> np.ndarray:
    """The physical part ``X0`` (on ``x = [w; w']``) of the load's equivalent initial
    covariance: ``[0; M^-1 E] 2 pi S0 [0; M^-1 E]'`` for a white load, zero when a shaping
    filter carries the noise (its block is added by the realised plant)."""
    s, d = problem.structure, problem.loads.disturbance
    N = s.n_dof
    X0 = np.zeros((2 * N, 2 * N))
    if d.spectrum == "white":
        V = np.linalg.solve(s.M, d.E)
        X0[N:, N:] = d.intensity * (V @ V.T)
    return X0


def with_index(problem, index: str):
    """``problem`` as it is designed for ``index``: itself for ``"initial"``; for
    ``"disturbance"`` the weights of ``J_d`` (``Q = blkdiag(Cw' diag(q) Cw, 0)``,
    ``R = outputs.force`` or ``weights.R``) and ``X0_spec = "disturbance"``, which makes
    ``initial_covariance`` and the realised plant carry the load (the stationary
    ``E[z'z]`` is the initial-condition index with ``X0 = B_w 2 pi S0 B_w'``)."""
    if index == "initial":
        return problem
    if index != "disturbance":
        raise InputError(f"`--index` must be initial or disturbance; got {index!r}")
    loads = getattr(problem, "loads", None)
    if loads is None:
        raise InputError(f"`--index disturbance` needs [disturbance] and [outputs] sections in "
                         f"the problem file of {problem.name!r}")
    N = problem.structure.n_dof
    out = loads.outputs
    Q = np.zeros((2 * N, 2 * N))
    Q[:N, :N] = out.Cw.T @ (out.q[:, None] * out.Cw)
    if problem.X0_spec == "disturbance":
        return problem
    R = problem.R if out.R is None else out.R
    return replace(problem, Q=Q, R=R, X0_spec="disturbance", loads=replace(
        loads, initial=(problem.Q, problem.R, problem.X0_spec)))


def initial_view(problem):
    """The problem of a disturbance view with its own weights and ``X0`` back (no shaping
    filter in its realised plant): the loop a certificate is about, since the load's
    filter lies outside the loop; any other problem itself."""
    loads = getattr(problem, "loads", None)
    if problem.X0_spec != "disturbance" or loads is None or loads.initial is None:
        return problem
    Q, R, spec = loads.initial
    return replace(problem, Q=Q, R=R, X0_spec=spec, loads=replace(loads, initial=None))


def index_of(objective: dict) -> str:
    """The index a design was scored with, from its ``design.json`` ``objective``
    (``index``, or ``X0 = "disturbance"``); ``"initial"`` otherwise."""
    obj = objective or {}
    return obj.get("index") or ("disturbance" if obj.get("X0") == "disturbance" else "initial")
