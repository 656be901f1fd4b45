"""Problem files: TOML descriptions of a structure, its weights and its sensors.

A problem file has the sections (all documented in docs/problem-files.md and in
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
    ``band`` (rad/s within ``[1e-6, 1e10]`` and at most 12 decades,
    :func:`fsf_opt._validate.check_band`; or ``"auto"``: a decade below the first to a
    decade above the highest FE mode) and ``sections`` (1 to 200) of the Oustaloup
    filters; optional
    ``rolloff`` (a low-pass after every channel filter: ``W`` rad/s, ``"W,ORDER"`` or
    ``{frequency, order}``; :mod:`fsf_opt.model.rolloff`).
``[family]``
    ``parameter``, ``default``, ``min``, ``max`` (at most 1000) of a parametrised
    problem, selected as ``NAME:N``.
``[disturbance]``, ``[outputs]``
    A stochastic load and the responses of the disturbance index ``J_d``
    (:mod:`fsf_opt.model.loads`, docs/loads.md).

Sizes are bounded before anything is allocated (:mod:`fsf_opt.model.limits`): the
file, the DOFs, matrix entries, labels and the ``[uncertainty]`` box.

Orders: every order of a problem (``structure.b``, ``sensors.orders``,
``baseline.orders``) must be a multiple of the base order ``1/n`` (``fractional.n``,
1 to 24) below 2; the base order is never refined silently.  The sections are read
and validated by :mod:`fsf_opt.model.problem_sections`.
"""

from __future__ import annotations

import re
import string
import sys
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path
from typing import Any

import numpy as np

from fsf_opt._errors import FsfError, InputError, ProblemFileError
from fsf_opt._validate import check_band
from fsf_opt.model import problem_sections as ps
from fsf_opt.model.calibration import Calibration, calibrate_cached
from fsf_opt.model.limits import MAX_PROBLEM_FILE_BYTES, check_file_size
from fsf_opt.model.loads import disturbance_covariance, parse_loads
from fsf_opt.model.matrix_files import resolve_structure_files
from fsf_opt.model.problem_sections import CALIBRATE, with_modal_damping
from fsf_opt.model.rolloff import parse_rolloff
from fsf_opt.model.structure import Structure
from fsf_opt.model.uncertainty import parse_uncertainty

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = ["CALIBRATE", "Problem", "family_bounds", "find_problem", "initial_covariance",
           "load_problem", "problem_from_dict", "with_modal_damping"]

#: Largest ``family.max`` a problem file may declare (a family size above it makes
#: models whose design and certificate take hours).
MAX_FAMILY_SIZE = 1000
#: The placeholders of a family's label templates.
PLACEHOLDERS = ("N", "mid", "tip")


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
    rolloff: Any = None  # fsf_opt.model.rolloff.RollOff or None ([realisation] rolloff)
    calibration: Calibration | None = None
    source: str = ""
    path: str = ""
    uncertainty: Any = None  # fsf_opt.model.uncertainty.Uncertainty ([uncertainty])
    design_modes: int | None = None  # [design_model] modes (fsf_opt.model.design_model)
    loads: Any = None  # fsf_opt.model.loads.Loads ([disturbance] and [outputs]) or None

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
    shipped = shipped_problems()
    # a directory such as ./frame beside a shipped name is no problem file
    if p.suffix == ".toml" or p.is_file() or p.is_symlink() or (
            p.exists() and name_or_path not in shipped):
        try:
            p.stat()
        except FileNotFoundError:
            raise ProblemFileError(f"problem file {str(p)!r} does not exist") from None
        except OSError as exc:
            raise ProblemFileError(f"problem file {str(p)!r}: {exc.strerror or exc}") from None
        if p.is_dir():
            raise ProblemFileError(f"problem file {str(p)!r} is a directory, not a .toml file")
        if not p.is_file():
            raise ProblemFileError(f"problem file {str(p)!r} is not a regular file")
        return p
    if name_or_path in shipped:
        return shipped[name_or_path]
    raise ProblemFileError(f"unknown problem {name_or_path!r}; shipped problems: "
                           f"{', '.join(shipped)} (or give a path to a .toml file)")


def read_toml(path: Path) -> dict:
    """Parse a TOML file (a UTF-8 byte-order mark is allowed) of at most
    :data:`~fsf_opt.model.limits.MAX_PROBLEM_FILE_BYTES` bytes, a regular file."""
    check_file_size(path, MAX_PROBLEM_FILE_BYTES, f"problem file {path.name!r}")
    try:
        return tomllib.loads(path.read_bytes().decode("utf-8-sig"))
    except OSError as exc:
        raise ProblemFileError(f"cannot read problem file {str(path)!r}: "
                               f"{exc.strerror or exc}") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ProblemFileError(f"{path.name}: malformed TOML ({exc})") from None
    except RecursionError:
        raise ProblemFileError(f"{path.name}: malformed TOML (arrays or tables nested too "
                               "deeply); fix: a problem file nests a few levels") from None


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
    data = read_toml(path)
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
    lo, hi = _family_range(fam)
    N = int(fam["default"]) if size is None else size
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
            out[sec][key] = [_fill(v, fmt, f"{sec}.{key}") if isinstance(v, str) else v
                             for v in vals]
    name = f"{out.get('name', stem)}:{N}"
    out["name"] = name
    return out, name


def _family_range(fam: Any) -> tuple[int, int]:
    """``(family.min, family.max)``, checked: integers, ``1 <= min <= max <=``
    :data:`MAX_FAMILY_SIZE`."""
    if not isinstance(fam, dict) or not {"parameter", "default"} <= set(fam):
        raise ProblemFileError("[family] needs `parameter` and `default`")
    extra = set(fam) - {"parameter", "default", "min", "max"}
    if extra:
        raise ProblemFileError(f"unknown field(s) in [family]: {', '.join(sorted(extra))}")
    lo, hi = fam.get("min", 1), fam.get("max", MAX_FAMILY_SIZE)
    for key, v in (("min", lo), ("max", hi), ("default", fam["default"])):
        if not isinstance(v, int) or isinstance(v, bool):
            raise ProblemFileError(f"`family.{key}` must be an integer; got {v!r}")
    if not 1 <= lo <= hi <= MAX_FAMILY_SIZE:
        raise InputError(f"`family.min`, `family.max` must satisfy 1 <= min <= max <= "
                         f"{MAX_FAMILY_SIZE}; got {lo}, {hi}")
    return lo, hi


def _fill(template: str, fmt: dict, field_name: str) -> str:
    """A label template such as ``"y{mid}"`` with the placeholders filled in."""
    for _, key, spec, conv in string.Formatter().parse(template):
        if key is not None and (key not in fmt or spec or conv):
            known = ", ".join("{" + k + "}" for k in PLACEHOLDERS)
            raise ProblemFileError(f"`{field_name}` entry {template!r} uses the unknown "
                                   f"placeholder {{{key}}}; known: {known}")
    try:
        return template.format(**fmt)
    except (ValueError, IndexError, KeyError):
        raise ProblemFileError(f"`{field_name}` entry {template!r} is not a valid label "
                               "template (write braces as {{ and }})") from None


def family_bounds(name_or_path: str) -> tuple[int, int]:
    """``(family.min, family.max)`` of a parametrised problem, without building it."""
    path = find_problem(split_size(name_or_path)[0])
    fam = read_toml(path).get("family")
    if fam is None:
        raise ProblemFileError(f"problem {path.stem!r} has no [family] section")
    return _family_range(fam)


def problem_from_dict(data: dict, *, name: str = "problem", path: str = "") -> Problem:
    """Build a :class:`Problem` from the parsed TOML (see module docstring)."""
    if not isinstance(data, dict):
        raise ProblemFileError("a problem must be a TOML table")
    known = {"name", "title", "source", "structure", "calibration", "fractional", "weights",
             "sensors", "baseline", "realisation", "family", "uncertainty", "design_model",
             "disturbance", "outputs"}
    extra = set(data) - known
    if extra:
        raise ProblemFileError(f"unknown top-level key(s) {', '.join(sorted(extra))}; known: "
                               f"{', '.join(sorted(known))}")
    n = ps.base_order_n(ps.section(data, "fractional"))
    structure, calib = _structure(data, Path(path).parent if path else Path.cwd())
    structure = ps.with_name(structure, str(data.get("name", name)))
    if structure.b is not None:
        ps.check_on_grid(structure.b, n, "structure.b")
    wsec = ps.section(data, "weights")
    Q, R = ps.weights(wsec, structure)
    x0 = wsec.get("X0", "identity")
    ps.check_x0(x0, structure)
    zeta = float(wsec.get("damping_ratio", 0.0))
    if not 0 <= zeta < 1:
        raise InputError(f"`weights.damping_ratio` must lie in [0, 1); got {zeta}")
    if zeta > 0:
        structure = with_modal_damping(structure, zeta)
    cand, orders, budget = _sensors(ps.section(data, "sensors"), structure, n)
    base = _baseline(ps.section(data, "baseline"), structure, n)
    rsec = ps.section(data, "realisation")
    band = rsec.get("band", [0.1, 100.0])
    where = "realisation.band"
    if band == "auto":  # a decade below the first to a decade above the highest FE mode
        band, where = list(ps.covering_band(structure)), 'realisation.band = "auto"'
    if (not isinstance(band, list) or len(band) != 2
            or not all(isinstance(b, int | float) and not isinstance(b, bool) for b in band)):
        raise InputError(f"`realisation.band` must be [low, high] rad/s with 0 < low < high, "
                         f"or \"auto\"; got {band!r}")
    band = check_band(band, where)
    ssec = ps.section(data, "structure", required=True)
    unc = parse_uncertainty(data.get("uncertainty"), kind=ssec.get("kind", "matrices"),
                            ssec=ssec, structure=structure, zeta0=zeta, data=data, path=path,
                            calibrated=dict(zip(calib.names, calib.parameters, strict=True))
                            if calib else {})
    design_modes = ps.parse_design_modes(data.get("design_model"), structure, x0,
                                         unc is not None)
    return Problem(name=str(data.get("name", name)), title=str(data.get("title", name)),
                   structure=structure, n=n, Q=Q, R=R, X0_spec=x0, damping_ratio=zeta,
                   candidates=cand, orders=orders, budget=budget, baseline=base,
                   band=band,
                   sections=ps.sections(rsec.get("sections", 9)),
                   rolloff=parse_rolloff(rsec.get("rolloff")),
                   calibration=calib, source=str(data.get("source", "")), path=path,
                   uncertainty=unc, design_modes=design_modes,
                   loads=parse_loads(data.get("disturbance"), data.get("outputs"), structure))


def _structure(data: dict, base_dir: Path) -> tuple[Structure, Calibration | None]:
    """The structure, calibrated if some of its fields say ``"calibrate"``; matrices and
    labels given as files (:mod:`fsf_opt.model.matrix_files`) are read relative to
    ``base_dir``, the problem file's folder."""
    ssec = ps.section(data, "structure", required=True)
    to_calibrate = [k for k, v in ssec.items() if v == CALIBRATE]
    ssec = resolve_structure_files(ssec, base_dir)
    csec = ps.section(data, "calibration")
    if not to_calibrate:
        if csec:
            raise ProblemFileError("[calibration] is given but no structure field says "
                                   "\"calibrate\"")
        return ps.build_structure(ssec, {}), None
    if "targets" not in csec:
        raise ProblemFileError(f"fields {to_calibrate} say \"calibrate\" but "
                               "`calibration.targets` is missing")
    # every other field is checked (and named) before the solver runs
    ps.build_structure(ssec, dict.fromkeys(to_calibrate, 1.0))
    try:
        calib = calibrate_cached(ssec, lambda p: ps.build_structure(ssec, p),
                                 names=to_calibrate, targets=csec["targets"],
                                 initial=csec.get("initial"), rtol=float(csec.get("rtol", 1e-9)))
    except InputError as exc:  # name the fields as the file does
        raise type(exc)(re.sub(r"`(targets|initial)`", r"`calibration.\1`", str(exc))) from None
    return calib.structure, calib


def _sensors(sens: dict, structure: Structure, n: int) -> tuple[tuple, tuple, int]:
    """``(candidates, orders, budget)`` of ``[sensors]``."""
    cand = ps.expand_labels(sens.get("candidates", list(structure.dof_labels)), structure,
                            "sensors.candidates")
    grid = tuple(Fraction(k, n) for k in range(2 * n))
    orders = ps.orders(sens["orders"], "sensors.orders", n) if "orders" in sens else grid
    budget = sens.get("budget", 1)
    if not isinstance(budget, int) or isinstance(budget, bool) or budget < 1:
        raise InputError(f"`sensors.budget` must be an integer >= 1; got {budget!r}")
    if budget > len(cand):
        raise InputError(f"`sensors.budget` = {budget} exceeds the {len(cand)} candidate DOFs")
    return cand, orders, budget


def _baseline(sec: dict, structure: Structure, n: int) -> dict:
    """``[baseline]`` with its labels, orders and ``retained_modes`` checked."""
    base = dict(sec)
    for key in ("sensors", "reduced_sensors"):
        if key in base:
            ps.expand_labels(base[key], structure, f"baseline.{key}")
    if "orders" in base:
        base["orders"] = ps.orders(base["orders"], "baseline.orders", n)
    if "retained_modes" in base:
        k = ps.retained_modes(base["retained_modes"], structure)
        orders = base.get("orders") or range(2 * n)
        if "sensors" in base and 2 * int(k) != len(base["sensors"]) * len(orders):
            got = len(base["sensors"]) * len(orders)
            raise InputError(f"`baseline.retained_modes` = {k} needs 2 x {k} transform channels "
                             f"(baseline.sensors x baseline.orders, thesis Eq 49); got {got}: "
                             f"set retained_modes = {got / 2:g} or change the sensors or orders")
    return base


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
    if spec == "disturbance":  # the load's equivalent X0 (fsf_opt.model.loads.with_index)
        return disturbance_covariance(problem)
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
