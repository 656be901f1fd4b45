"""Reading and validation of the sections of a problem file (see :mod:`fsf_opt.model.problem`).

Every message names the field as it is written in the file (``structure.E``,
``sensors.orders``, ...).  The order rule (docs/cli.md, "Orders"): every derivative order
of a problem -- ``structure.b``, ``sensors.orders``, ``baseline.orders`` -- is a
multiple of the base order ``1/n`` (``fractional.n``) and lies in ``[0, 2)``;
nothing refines the base order silently.
"""

from __future__ import annotations

import math
import re
from fractions import Fraction
from typing import Any

import numpy as np

from fsf_opt._errors import InputError, ProblemFileError
from fsf_opt.model.builders import euler_bernoulli_beam, spring_mass_chain
from fsf_opt.model.limits import MAX_ENTRY, check_entries
from fsf_opt.model.orders import MAX_DENOMINATOR, format_order, parse_order
from fsf_opt.model.structure import Structure

CALIBRATE = "calibrate"
#: Largest ``realisation.sections`` (Oustaloup sections per channel): the realised
#: loop has ``sections`` states per fractional channel and its certificate is cubic.
MAX_SECTIONS = 200

_SECTION_KEYS = {
    "calibration": {"targets", "initial", "rtol"},
    "fractional": {"n"},
    "weights": {"Q", "R", "X0", "damping_ratio"},
    "sensors": {"candidates", "orders", "budget"},
    "baseline": {"sensors", "orders", "retained_modes", "reduced_sensors"},
    "realisation": {"band", "sections", "rolloff"},
}


def check_fields(sec: dict, known: set[str] | frozenset[str], name: str) -> None:
    """Refuse the fields of section ``[name]`` outside ``known``: one line naming them and
    the known ones."""
    extra = set(sec) - set(known)
    if extra:
        raise ProblemFileError(f"unknown field(s) in [{name}]: {', '.join(sorted(extra))}; "
                               f"known: {', '.join(sorted(known))}")


def section(data: dict, key: str, *, required: bool = False) -> dict:
    sec = data.get(key, {})
    if required and key not in data:
        raise ProblemFileError(f"missing section [{key}]")
    if not isinstance(sec, dict):
        raise ProblemFileError(f"[{key}] must be a table")
    check_fields(sec, _SECTION_KEYS.get(key, set(sec)), key)
    return sec


def matrix(sec: dict, key: str, where: str) -> np.ndarray | None:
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


_STRUCTURE_FIELDS = {
    "matrices": {"kind", "M", "K", "D", "C", "K_V", "b", "dof_labels", "actuator_labels"},
    "chain": {"kind", "masses", "springs", "ground_springs", "pads", "b", "actuators", "count"},
    "beam": {"kind", "elements", "length", "E", "I", "rho", "area", "root_translational",
             "root_rotational", "tip_mass", "tip_inertia", "actuators", "clamped"},
}


def build_structure(sec: dict, params: dict[str, float]) -> Structure:
    """The :class:`Structure` of a ``[structure]`` table, with the fields that say
    ``"calibrate"`` taken from ``params``."""
    kind = sec.get("kind", "matrices")
    if kind not in _STRUCTURE_FIELDS:
        raise ProblemFileError(f"`structure.kind` must be one of {sorted(_STRUCTURE_FIELDS)}; "
                               f"got {kind!r}")
    extra = set(sec) - _STRUCTURE_FIELDS[kind]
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
            return Structure(M=matrix(sec, "M", "structure"), K=matrix(sec, "K", "structure"),
                             D=matrix(sec, "D", "structure"), C=matrix(sec, "C", "structure"),
                             K_V=matrix(sec, "K_V", "structure"), b=sec.get("b"),
                             dof_labels=tuple(sec.get("dof_labels", ())),
                             actuator_labels=tuple(sec.get("actuator_labels", ())))
        actuators = _actuators(sec)
        if kind == "chain":
            return spring_mass_chain(masses=value("masses"), springs=value("springs"),
                                     ground_springs=sec.get("ground_springs"),
                                     pads=sec.get("pads"), b=sec.get("b"),
                                     actuators=actuators, count=sec.get("count"))
        return _beam(sec, value, actuators)
    except InputError as exc:
        raise type(exc)(_qualified(str(exc), _STRUCTURE_FIELDS[kind])) from None
    except (TypeError, ValueError) as exc:
        raise ProblemFileError(f"[structure]: {exc}") from None


def _qualified(msg: str, fields: set[str]) -> str:
    """Name the fields of a builder message as the file does: `E` -> `structure.E`."""
    return re.sub(r"`(\w+)`", lambda m: f"`structure.{m.group(1)}`" if m.group(1) in fields
                  else m.group(0), msg)


def _actuators(sec: dict) -> tuple[str, ...]:
    acts = sec.get("actuators")
    if not isinstance(acts, list) or not acts or not all(isinstance(a, str) for a in acts):
        raise ProblemFileError("`structure.actuators` must list at least one DOF label, "
                               "e.g. [\"y5\"]")
    dup = _first_duplicate(acts)
    if dup is not None:
        raise InputError(f"`structure.actuators` lists {dup!r} twice")
    return tuple(acts)


def _beam(sec: dict, value, actuators: tuple[str, ...]) -> Structure:
    from fsf_opt._validate import check_finite_scalar

    for key in ("elements", "length", "E", "I", "rho", "area"):
        if key not in sec:
            raise ProblemFileError(f"missing field `structure.{key}` (beam)")
    props = {key: check_finite_scalar(value(key), key, positive=True)
             for key in ("E", "I", "rho", "area")}
    return euler_bernoulli_beam(
        elements=sec["elements"], length=value("length"), EI=props["E"] * props["I"],
        rhoA=props["rho"] * props["area"],
        root_translational=value("root_translational", 0.0),
        root_rotational=value("root_rotational", 0.0),
        tip_mass=value("tip_mass", 0.0), tip_inertia=value("tip_inertia", 0.0),
        actuators=actuators, clamped=bool(sec.get("clamped", False)))


def _first_duplicate(values: list) -> Any:
    seen: set = set()
    for v in values:
        if v in seen:
            return v
        seen.add(v)
    return None


def base_order_n(sec: dict) -> int:
    """``fractional.n``: an integer in ``[1, MAX_DENOMINATOR]``."""
    n = sec.get("n", 2)
    if not isinstance(n, int) or isinstance(n, bool) or not 1 <= n <= MAX_DENOMINATOR:
        raise InputError(f"`fractional.n` must be an integer in [1, {MAX_DENOMINATOR}]; "
                         f"got {n!r}")
    return n


def check_on_grid(order: Fraction, n: int, field_name: str) -> None:
    """The order rule: ``order`` is a multiple of ``1/n`` in ``[0, 2)``."""
    if not order < 2:
        raise InputError(f"`{field_name}` {format_order(order)} must be below 2")
    if (order * n).denominator != 1:
        fix = math.lcm(n, order.denominator)
        raise InputError(f"`{field_name}` {format_order(order)} is not a multiple of the base "
                         f"order 1/{n} (`fractional.n` = {n}); set `fractional.n` = {fix} "
                         "to use it")


def orders(values: Any, field_name: str, n: int) -> tuple[Fraction, ...]:
    """A list of orders on the base grid ``1/n``, without repeats."""
    out = _order_list(values, field_name)
    for o in out:
        check_on_grid(o, n, field_name)
    dup = _first_duplicate(list(out))
    if dup is not None:
        raise InputError(f"`{field_name}` lists {format_order(dup)} twice")
    return out


def retained_modes(value: Any, s: Structure) -> int:
    """``baseline.retained_modes``: an integer in ``[1, number of DOFs]``."""
    N = s.n_dof
    if not isinstance(value, int) or isinstance(value, bool) or not 1 <= value <= N:
        raise InputError(f"`baseline.retained_modes` must be an integer in [1, {N}] (the "
                         f"structure has {N} modes); got {value!r}")
    return value


def covering_band(structure: Structure, decades: float = 1.0,
                  field: str = "realisation.band") -> tuple[float, float]:
    """``band = "auto"``: from ``decades`` below the first to ``decades`` above the highest
    natural frequency with ``omega > 0`` (rigid-body modes left out), rad/s."""
    try:
        omega = structure.natural_frequencies()
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise InputError(_no_modes(f"{field} = auto", exc)) from None
    if not np.all(np.isfinite(omega)):
        raise InputError(_no_modes(f"{field} = auto", "non-finite frequencies"))
    top = float(np.max(omega)) if omega.size else 0.0
    pos = omega[omega > 1e-9 * top] if top > 0 else omega[:0]
    if pos.size == 0:
        raise InputError(f"`{field}` = auto: the structure has no mode with a positive "
                         "frequency")
    return float(pos.min() / 10.0 ** decades), float(pos.max() * 10.0 ** decades)


def sections(value: Any) -> int:
    """``realisation.sections``: an integer in ``[1, MAX_SECTIONS]``."""
    if not isinstance(value, int) or isinstance(value, bool) or not 1 <= value <= MAX_SECTIONS:
        raise InputError(f"`realisation.sections` must be an integer in [1, {MAX_SECTIONS}]; "
                         f"got {value!r}")
    return value


def weights(sec: dict, s: Structure) -> tuple[np.ndarray, np.ndarray]:
    N, m = s.n_dof, s.n_inputs
    q = sec.get("Q", "blkdiag(K, M)")
    if isinstance(q, str):
        if q.replace(" ", "") != "blkdiag(K,M)":
            raise ProblemFileError(f"`weights.Q` must be \"blkdiag(K, M)\" or a {2 * N}x{2 * N} "
                                   f"matrix; got {q!r}")
        Q = np.block([[s.K, np.zeros((N, N))], [np.zeros((N, N)), s.M]])
    else:
        Q = matrix(sec, "Q", "weights")
        if Q.shape != (2 * N, 2 * N):
            raise InputError(f"`weights.Q` must be {2 * N}x{2 * N}; got {Q.shape}")
        check_entries(Q, "`weights.Q`", error=InputError)
    r = sec.get("R", 1.0)
    if isinstance(r, int | float) and not isinstance(r, bool):
        if not np.isfinite(r) or r <= 0:
            raise InputError(f"`weights.R` must be positive; got {r!r}")
        R = float(r) * np.eye(m)
    else:
        R = matrix(sec, "R", "weights")
        if R is None or R.shape != (m, m):
            raise InputError(f"`weights.R` must be a positive number or a {m}x{m} matrix")
        check_entries(R, "`weights.R`", error=InputError)
    _check_control_weight(R)
    return Q, R


def _check_control_weight(R: np.ndarray) -> None:
    """``R`` no smaller than ``1 / MAX_ENTRY``: ``R^-1`` then stays within ``MAX_ENTRY``
    (a CARE with ``B R^-1 B'`` of ``1e308`` overflows)."""
    if not np.all(np.isfinite(R)) or not R.size:
        return  # named by the plant's own check
    top = float(np.max(np.abs(R)))
    low = float(np.min(np.linalg.eigvalsh(0.5 * (R + R.T)))) if top <= MAX_ENTRY else top
    if 0 < low < 1 / MAX_ENTRY or top > MAX_ENTRY:
        raise InputError(f"`weights.R` must lie within [{1 / MAX_ENTRY:g}, {MAX_ENTRY:g}] "
                         f"(MAX_ENTRY); got {low if top <= MAX_ENTRY else top:g}; fix: rescale "
                         "`R` (and `Q` with it: the design depends on their ratio only)")


def _order_list(values: Any, field_name: str) -> tuple[Fraction, ...]:
    if not isinstance(values, list):
        raise ProblemFileError(f"`{field_name}` must be a list of orders such as [\"1/2\", \"1\"]")
    return tuple(parse_order(v, name=field_name) for v in values)


def expand_labels(values: Any, s: Structure, field_name: str) -> tuple[str, ...]:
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
            if v in out:
                raise InputError(f"`{field_name}` lists {v!r} twice")
            out.append(str(v))
    return tuple(out)


def check_x0(x0: Any, s: Structure) -> None:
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
    from fsf_opt._linalg import generalized_modes

    try:
        lam, phi = generalized_modes(s.K, s.M)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise InputError(_no_modes("weights.damping_ratio", exc)) from None
    with np.errstate(all="ignore"):
        om = np.sqrt(np.clip(lam, 0.0, None))
        Mphi = s.M @ phi
        C = s.C + (Mphi * (2 * zeta * om)) @ Mphi.T
    if not np.all(np.isfinite(C)):
        raise InputError(_no_modes("weights.damping_ratio", "the damping matrix overflows"))
    return s._evolve(C=0.5 * (C + C.T))  # symmetric PSD by construction


def _no_modes(field: str, why: object) -> str:
    """The message for a structure whose modes cannot be computed in float64."""
    why = " ".join(str(why).split())[:120]
    return (f"`{field}`: the modes of the structure cannot be computed ({why}); fix: check "
            "the units of `M` and `K` (their scales differ by too many orders of magnitude)")


def with_name(s: Structure, name: str) -> Structure:
    return s._evolve(name=str(name))


#: Fewest modes a ``[design_model]`` may keep.
MIN_DESIGN_MODES = 2


def parse_design_modes(sec: object, structure: Structure, x0: object,
                       uncertain: bool) -> int | None:
    """``[design_model] modes`` of a problem file, checked (``None`` without the section;
    :mod:`fsf_opt.model.design_model`).

    Raises
    ------
    ProblemFileError
        The section is not a table, has unknown fields, or ``modes`` is not an integer.
    InputError
        ``modes`` outside ``[2, N - 1]``; an ``X0`` other than ``"modal"``, a viscoelastic
        structure or an ``[uncertainty]`` box (the truncation keeps none of them exactly).
    """
    if sec is None:
        return None
    if not isinstance(sec, dict):
        raise ProblemFileError("[design_model] must be a table, e.g. `modes = 60`")
    check_fields(sec, {"modes"}, "design_model")
    r = sec.get("modes")
    if not isinstance(r, int) or isinstance(r, bool):
        raise ProblemFileError(f"`design_model.modes` must be an integer number of modes; "
                               f"got {r!r}")
    N = structure.n_dof
    if not MIN_DESIGN_MODES <= r < N:
        raise InputError(f"`design_model.modes` must lie in [{MIN_DESIGN_MODES}, {N - 1}] (the "
                         f"model has {N} modes; drop [design_model] to design on all); got {r}")
    if x0 != "modal":
        raise InputError("[design_model] needs `weights.X0 = \"modal\"` (unit energy per mode, "
                         f"which the truncation keeps exactly); got {x0!r}")
    if structure.is_viscoelastic or uncertain:
        raise InputError("[design_model] is for elastic models without [uncertainty]: drop "
                         "the section or the `K_V` term / the [uncertainty] box")
    return r
