"""Problem files: TOML descriptions of a structure, its weights and its sensors.

A problem file has the sections (all documented in the README and in
``problems/*.toml``):

``[structure]``
    ``kind = "matrices"`` (``M``, ``K``, ``D``, optional ``C``, ``K_V``, ``b``,
    ``dof_labels``, ``actuator_labels``; matrices and labels inline or from files,
    see :mod:`fsf_opt.model.matrix_files`), ``kind = "chain"`` (``masses``,
    ``springs``, optional ``pads``, ``b``, ``actuators``) or ``kind = "beam"``
    (``elements``, ``length``, ``E``, ``I``, ``rho``, ``area``, root springs, tip
    mass and inertia, ``actuators``).  A numeric field may be the string
    ``"calibrate"``: it is then solved for by ``[calibration]``.
``[calibration]``
    ``targets`` (rad/s) of the first modes.
``[fractional]``
    ``n`` (base order ``1/n``).
``[weights]``
    ``Q`` (``"blkdiag(K, M)"``, the thesis default, or a matrix), ``R`` (scalar or
    matrix), ``X0`` (``"identity"``, ``"modal"`` or ``{impulse = [DOFs]}``),
    optional ``damping_ratio`` (inherent modal damping, default 0).
``[sensors]``
    ``candidates`` (DOF labels), ``orders`` (default the base grid), ``budget``.
``[baseline]``
    The thesis method: ``sensors``, ``orders``, ``retained_modes``, optional
    ``reduced_sensors`` (Eq 177-186 before the fractional transform).
``[realisation]``
    ``band`` (rad/s) and ``sections`` of the Oustaloup filters.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path
from typing import Any

import numpy as np

from fsf_opt._errors import FsfError, InputError, ProblemFileError
from fsf_opt.model.builders import euler_bernoulli_beam, spring_mass_chain
from fsf_opt.model.calibration import Calibration, calibrate
from fsf_opt.model.matrix_files import resolve_structure_files
from fsf_opt.model.orders import parse_order
from fsf_opt.model.structure import Structure

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

CALIBRATE = "calibrate"


@dataclass(frozen=True, kw_only=True)
class Problem:
    """A validated problem: structure, base order, weights, sensors, baseline spec."""

    name: str
    title: str
    structure: Structure
    n: int
    Q: np.ndarray
    R: np.ndarray
    X0_spec: Any = "identity"
    damping_ratio: float = 0.0
    candidates: tuple[str, ...] = ()
    orders: tuple[Fraction, ...] = ()
    budget: int = 1
    baseline: dict = field(default_factory=dict)
    band: tuple[float, float] = (0.1, 100.0)
    sections: int = 9
    calibration: Calibration | None = None
    source: str = ""
    path: str = ""
    uncertainty: Any = None  # fsf_opt.model.uncertainty.Uncertainty ([uncertainty], issue 9)

    @property
    def elastic_stiffness(self) -> np.ndarray:
        """``K`` (``K_E`` of thesis Eq 68 for a viscoelastic model)."""
        return self.structure.K


def find_problem(name_or_path: str) -> Path:
    """Resolve a shipped problem name or a path to a TOML file.

    Raises
    ------
    ProblemFileError
        If neither a file nor a shipped problem of that name exists.
    """
    from problems import shipped_problems

    p = Path(name_or_path)
    if p.suffix == ".toml" or p.is_file():  # a directory such as ./frame is no problem file
        if not p.is_file():
            raise ProblemFileError(f"problem file {str(p)!r} does not exist")
        return p
    shipped = shipped_problems()
    if name_or_path in shipped:
        return shipped[name_or_path]
    raise ProblemFileError(f"unknown problem {name_or_path!r}; shipped problems: "
                           f"{', '.join(shipped)} (or give a path to a .toml file)")


def load_problem(name_or_path: str) -> Problem:
    """Read, validate and build a problem (calibrating springs if asked).

    Raises
    ------
    ProblemFileError
        Malformed TOML or a missing/ill-typed field (the message names the field).
    InputError
        Invalid values (the message names the field).
    """
    base, size = split_size(name_or_path)
    path = find_problem(base)
    try:
        data = tomllib.loads(path.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ProblemFileError(f"{path.name}: malformed TOML ({exc})") from None
    try:
        data, name = apply_family(data, size, path.stem)
        return problem_from_dict(data, name=name, path=str(path))
    except FsfError as exc:
        msg = str(exc)
        raise type(exc)(msg if msg.startswith(path.name) else f"{path.name}: {msg}") from None


def split_size(name_or_path: str) -> tuple[str, int | None]:
    """``"cantilever_beam:50"`` -> ``("cantilever_beam", 50)``; no suffix -> ``None``."""
    head, sep, tail = str(name_or_path).rpartition(":")
    if sep and head and tail.isdigit():
        return head, int(tail)
    if sep and head and not tail.startswith(("/", "\\")) and tail and "/" not in tail:
        raise ProblemFileError(f"problem size in {name_or_path!r} must be a whole number, e.g. "
                               f"{head}:20")
    return str(name_or_path), None


def apply_family(data: dict, size: int | None, stem: str) -> tuple[dict, str]:
    """Instantiate a parametrised problem (a ``[family]`` section) at ``size``.

    ``[family]`` has ``parameter`` (the ``[structure]`` field set to the size),
    ``default``, ``min`` and ``max``.  Strings in ``structure.actuators``,
    ``sensors.candidates``, ``baseline.sensors`` and ``baseline.reduced_sensors``
    may use ``{N}`` (the size), ``{mid}`` (``N // 2 + 1``) and ``{tip}`` (``N + 1``).
    """
    fam = data.get("family")
    if fam is None:
        if size is not None:
            raise ProblemFileError(f"problem {stem!r} has no [family] section, so it takes no "
                                   f"size suffix ':{size}'")
        return data, str(data.get("name", stem))
    if not isinstance(fam, dict) or not {"parameter", "default"} <= set(fam):
        raise ProblemFileError("[family] needs `parameter` and `default`")
    extra = set(fam) - {"parameter", "default", "min", "max"}
    if extra:
        raise ProblemFileError(f"unknown field(s) in [family]: {', '.join(sorted(extra))}")
    N = int(fam["default"]) if size is None else size
    lo, hi = int(fam.get("min", 1)), int(fam.get("max", 10**6))
    if not lo <= N <= hi:
        raise InputError(f"size {N} of {stem!r} must lie in [{lo}, {hi}] (`family.min`, "
                         "`family.max`)")
    fmt = {"N": N, "mid": N // 2 + 1, "tip": N + 1}
    out = {k: (dict(v) if isinstance(v, dict) else v) for k, v in data.items() if k != "family"}
    out.setdefault("structure", {})[fam["parameter"]] = N
    for sec, key in (("structure", "actuators"), ("sensors", "candidates"),
                     ("baseline", "sensors"), ("baseline", "reduced_sensors")):
        vals = out.get(sec, {}).get(key)
        if isinstance(vals, list):
            out[sec][key] = [v.format(**fmt) if isinstance(v, str) else v for v in vals]
    name = f"{out.get('name', stem)}:{N}"
    out["name"] = name
    return out, name


_SECTION_KEYS = {
    "calibration": {"targets", "initial", "rtol"},
    "fractional": {"n"},
    "weights": {"Q", "R", "X0", "damping_ratio"},
    "sensors": {"candidates", "orders", "budget"},
    "baseline": {"sensors", "orders", "retained_modes", "reduced_sensors"},
    "realisation": {"band", "sections"},
}


def _section(data: dict, key: str, *, required: bool = False) -> dict:
    sec = data.get(key, {})
    if required and key not in data:
        raise ProblemFileError(f"missing section [{key}]")
    if not isinstance(sec, dict):
        raise ProblemFileError(f"[{key}] must be a table")
    extra = set(sec) - _SECTION_KEYS.get(key, set(sec))
    if extra:
        raise ProblemFileError(f"unknown field(s) in [{key}]: {', '.join(sorted(extra))}; "
                               f"known: {', '.join(sorted(_SECTION_KEYS[key]))}")
    return sec


def _matrix(sec: dict, key: str, where: str) -> np.ndarray | None:
    if key not in sec:
        return None
    try:
        arr = np.array(sec[key], dtype=float)
    except (TypeError, ValueError):
        raise ProblemFileError(f"`{where}.{key}` must be a matrix of numbers (list of rows)") \
            from None
    if arr.ndim != 2:
        raise ProblemFileError(f"`{where}.{key}` must be a matrix (list of equal-length rows)")
    return arr


def _build_structure(sec: dict, params: dict[str, float]) -> Structure:
    kind = sec.get("kind", "matrices")
    known = {
        "matrices": {"kind", "M", "K", "D", "C", "K_V", "b", "dof_labels", "actuator_labels"},
        "chain": {"kind", "masses", "springs", "ground_springs", "pads", "b", "actuators",
                  "count"},
        "beam": {"kind", "elements", "length", "E", "I", "rho", "area", "root_translational",
                 "root_rotational", "tip_mass", "tip_inertia", "actuators", "clamped"},
    }
    if kind not in known:
        raise ProblemFileError(f"`structure.kind` must be one of {sorted(known)}; got {kind!r}")
    extra = set(sec) - known[kind]
    if extra:
        raise ProblemFileError(f"unknown field(s) in [structure] (kind {kind!r}): "
                               f"{', '.join(sorted(extra))}")

    def value(key: str, default: Any = None) -> Any:
        v = sec.get(key, default)
        return params[key] if v == CALIBRATE else v

    try:
        if kind == "matrices":
            for key in ("M", "K", "D"):
                if key not in sec:
                    raise ProblemFileError(f"missing field `structure.{key}`")
            return Structure(M=_matrix(sec, "M", "structure"), K=_matrix(sec, "K", "structure"),
                             D=_matrix(sec, "D", "structure"), C=_matrix(sec, "C", "structure"),
                             K_V=_matrix(sec, "K_V", "structure"), b=sec.get("b"),
                             dof_labels=tuple(sec.get("dof_labels", ())),
                             actuator_labels=tuple(sec.get("actuator_labels", ())))
        if kind == "chain":
            return spring_mass_chain(masses=value("masses"), springs=value("springs"),
                                     ground_springs=sec.get("ground_springs"),
                                     pads=sec.get("pads"), b=sec.get("b"),
                                     actuators=tuple(sec.get("actuators", ())),
                                     count=sec.get("count"))
        for key in ("elements", "length", "E", "I", "rho", "area"):
            if key not in sec:
                raise ProblemFileError(f"missing field `structure.{key}` (beam)")
        return euler_bernoulli_beam(
            elements=sec["elements"], length=value("length"),
            EI=float(value("E")) * float(value("I")),
            rhoA=float(value("rho")) * float(value("area")),
            root_translational=value("root_translational", 0.0),
            root_rotational=value("root_rotational", 0.0),
            tip_mass=value("tip_mass", 0.0), tip_inertia=value("tip_inertia", 0.0),
            actuators=tuple(sec.get("actuators", ())), clamped=bool(sec.get("clamped", False)))
    except (TypeError, ValueError) as exc:
        if isinstance(exc, FsfError):
            raise
        raise ProblemFileError(f"[structure]: {exc}") from None


def _weights(sec: dict, s: Structure) -> tuple[np.ndarray, np.ndarray]:
    N, m = s.n_dof, s.n_inputs
    q = sec.get("Q", "blkdiag(K, M)")
    if isinstance(q, str):
        if q.replace(" ", "") != "blkdiag(K,M)":
            raise ProblemFileError(f"`weights.Q` must be \"blkdiag(K, M)\" or a {2 * N}x{2 * N} "
                                   f"matrix; got {q!r}")
        Q = np.block([[s.K, np.zeros((N, N))], [np.zeros((N, N)), s.M]])
    else:
        Q = _matrix(sec, "Q", "weights")
        if Q.shape != (2 * N, 2 * N):
            raise InputError(f"`weights.Q` must be {2 * N}x{2 * N}; got {Q.shape}")
    r = sec.get("R", 1.0)
    if isinstance(r, int | float) and not isinstance(r, bool):
        if not np.isfinite(r) or r <= 0:
            raise InputError(f"`weights.R` must be positive; got {r!r}")
        R = float(r) * np.eye(m)
    else:
        R = _matrix(sec, "R", "weights")
        if R is None or R.shape != (m, m):
            raise InputError(f"`weights.R` must be a positive number or a {m}x{m} matrix")
    return Q, R


def _orders(values: Any, field_name: str) -> tuple[Fraction, ...]:
    if not isinstance(values, list):
        raise ProblemFileError(f"`{field_name}` must be a list of orders such as [\"1/2\", \"1\"]")
    return tuple(parse_order(v, name=field_name) for v in values)


def problem_from_dict(data: dict, *, name: str = "problem", path: str = "") -> Problem:
    """Build a :class:`Problem` from the parsed TOML (see module docstring)."""
    if not isinstance(data, dict):
        raise ProblemFileError("a problem must be a TOML table")
    known = {"name", "title", "source", "structure", "calibration", "fractional", "weights",
             "sensors", "baseline", "realisation", "family", "uncertainty"}
    extra = set(data) - known
    if extra:
        raise ProblemFileError(f"unknown top-level key(s) {', '.join(sorted(extra))}; known: "
                               f"{', '.join(sorted(known))}")
    ssec = _section(data, "structure", required=True)
    to_calibrate = [k for k, v in ssec.items() if v == CALIBRATE]
    # matrices and labels given as files (fsf_opt.model.matrix_files), relative to the problem file
    ssec = resolve_structure_files(ssec, Path(path).parent if path else Path.cwd())
    calib = None
    csec = _section(data, "calibration")
    if to_calibrate:
        if "targets" not in csec:
            raise ProblemFileError(f"fields {to_calibrate} say \"calibrate\" but "
                                   "`calibration.targets` is missing")
        calib = calibrate(lambda p: _build_structure(ssec, p), names=to_calibrate,
                          targets=csec["targets"], initial=csec.get("initial"),
                          rtol=float(csec.get("rtol", 1e-9)))
        structure = calib.structure
    else:
        if csec:
            raise ProblemFileError("[calibration] is given but no structure field says "
                                   "\"calibrate\"")
        structure = _build_structure(ssec, {})
    structure = _with_name(structure, str(data.get("name", name)))
    fsec = _section(data, "fractional")
    n = fsec.get("n", 2)
    if not isinstance(n, int) or isinstance(n, bool) or n < 1:
        raise InputError(f"`fractional.n` must be an integer >= 1; got {n!r}")
    wsec = _section(data, "weights")
    Q, R = _weights(wsec, structure)
    x0 = wsec.get("X0", "identity")
    _check_x0(x0, structure)
    zeta = float(wsec.get("damping_ratio", 0.0))
    if not 0 <= zeta < 1:
        raise InputError(f"`weights.damping_ratio` must lie in [0, 1); got {zeta}")
    if zeta > 0:
        structure = with_modal_damping(structure, zeta)
    sens = _section(data, "sensors")
    cand = _expand_labels(sens.get("candidates", list(structure.dof_labels)), structure,
                          "sensors.candidates")
    grid = tuple(Fraction(k, n) for k in range(2 * n))
    orders = _orders(sens["orders"], "sensors.orders") if "orders" in sens else grid
    budget = sens.get("budget", 1)
    if not isinstance(budget, int) or isinstance(budget, bool) or budget < 1:
        raise InputError(f"`sensors.budget` must be an integer >= 1; got {budget!r}")
    if budget > len(cand):
        raise InputError(f"`sensors.budget` = {budget} exceeds the {len(cand)} candidate DOFs")
    base = dict(_section(data, "baseline"))
    for key in ("sensors", "reduced_sensors"):
        for c in base.get(key, ()):
            structure.dof_index(c)
    if "orders" in base:
        base["orders"] = _orders(base["orders"], "baseline.orders")
    rsec = _section(data, "realisation")
    band = rsec.get("band", [0.1, 100.0])
    if (not isinstance(band, list) or len(band) != 2
            or not all(isinstance(b, int | float) for b in band) or not 0 < band[0] < band[1]):
        raise InputError(f"`realisation.band` must be [low, high] rad/s with 0 < low < high; "
                         f"got {band!r}")
    sections = rsec.get("sections", 9)
    if not isinstance(sections, int) or sections < 1:
        raise InputError(f"`realisation.sections` must be an integer >= 1; got {sections!r}")
    from fsf_opt.model.uncertainty import parse_uncertainty

    unc = parse_uncertainty(data.get("uncertainty"), kind=ssec.get("kind", "matrices"),
                            ssec=ssec, structure=structure, zeta0=zeta, data=data, path=path,
                            calibrated=dict(zip(calib.names, calib.parameters, strict=True))
                            if calib else {})
    return Problem(name=str(data.get("name", name)), title=str(data.get("title", name)),
                   structure=structure, n=n, Q=Q, R=R, X0_spec=x0, damping_ratio=zeta,
                   candidates=cand, orders=orders, budget=budget, baseline=base,
                   band=(float(band[0]), float(band[1])), sections=sections,
                   calibration=calib, source=str(data.get("source", "")), path=path,
                   uncertainty=unc)


def _expand_labels(values: Any, s: Structure, field_name: str) -> tuple[str, ...]:
    """DOF labels, with shell patterns such as ``"y*"`` expanded in DOF order."""
    import fnmatch

    if not isinstance(values, list):
        raise ProblemFileError(f"`{field_name}` must be a list of DOF labels")
    out: list[str] = []
    for v in values:
        if any(ch in str(v) for ch in "*?["):
            hits = [lab for lab in s.dof_labels if fnmatch.fnmatchcase(lab, str(v))]
            if not hits:
                raise InputError(f"`{field_name}` pattern {v!r} matches no DOF label")
            out += [h for h in hits if h not in out]
        else:
            s.dof_index(v)
            if v not in out:
                out.append(str(v))
    return tuple(out)


def _check_x0(x0: Any, s: Structure) -> None:
    if x0 in ("identity", "modal"):
        return
    if isinstance(x0, dict) and set(x0) == {"impulse"} and isinstance(x0["impulse"], list) \
            and x0["impulse"]:
        for d in x0["impulse"]:
            s.dof_index(d)
        return
    raise InputError(f"`weights.X0` must be \"identity\", \"modal\" or {{impulse = [DOFs]}}; "
                     f"got {x0!r}")


def with_modal_damping(s: Structure, zeta: float) -> Structure:
    """Add inherent modal damping ``C += M Phi diag(2 zeta omega) Phi^T M`` (mass-normalised
    modes ``Phi``), the optional ``weights.damping_ratio`` of a problem file."""
    from scipy.linalg import eigh

    lam, phi = eigh(s.K, s.M)
    om = np.sqrt(np.clip(lam, 0.0, None))
    Mphi = s.M @ phi
    C = s.C + (Mphi * (2 * zeta * om)) @ Mphi.T
    return Structure(M=s.M, K=s.K, D=s.D, C=0.5 * (C + C.T), K_V=s.K_V, b=s.b,
                     dof_labels=s.dof_labels, actuator_labels=s.actuator_labels, name=s.name)


def _with_name(s: Structure, name: str) -> Structure:
    return Structure(M=s.M, K=s.K, D=s.D, C=s.C, K_V=s.K_V, b=s.b, dof_labels=s.dof_labels,
                     actuator_labels=s.actuator_labels, name=name)


def initial_covariance(problem: Problem) -> np.ndarray:
    """``X0 = E[x(0) x(0)^T]`` for ``x = [w; w']`` (docs/conventions.md, performance index).

    ``identity``: ``I``; ``impulse``: unit force impulses at the listed DOFs, i.e.
    ``x(0) = (0, M^-1 e_i)`` summed as ``sum_i (0, M^-1 e_i)(0, M^-1 e_i)^T``;
    ``modal``: unit modal energy per mode, ``x(0) = (phi_k/omega_k, 0)`` and
    ``(0, phi_k)`` with mass-normalised ``phi_k`` (so each mode carries energy 1/2
    per component).
    """
    s = problem.structure
    N = s.n_dof
    spec = problem.X0_spec
    if spec == "identity":
        return np.eye(2 * N)
    if spec == "modal":
        from scipy.linalg import eigh

        lam, phi = eigh(s.K, s.M)
        om = np.sqrt(np.clip(lam, 1e-300, None))
        top = phi / om
        X0 = np.zeros((2 * N, 2 * N))
        X0[:N, :N] = top @ top.T
        X0[N:, N:] = phi @ phi.T
        return X0
    Minv = np.linalg.inv(s.M)
    V = np.zeros((2 * N, len(spec["impulse"])))
    for j, d in enumerate(spec["impulse"]):
        V[N:, j] = Minv[:, s.dof_index(d)]
    return V @ V.T
