"""Builders for the structure families of fsf-opt.

- :func:`euler_bernoulli_beam`: the beam of thesis Eq 163-164 (Example 2, the ABE),
  with a translational and a rotational spring to ground at the root node and a
  point mass with rotary inertia at the tip node.
- :func:`spring_mass_chain`: masses in a line joined by springs, optionally with
  viscoelastic pads ``k_v D^b`` to ground (thesis Example 1, Figure 5).
"""

from __future__ import annotations

from collections.abc import Sequence
from fractions import Fraction

import numpy as np

from fsf_opt._errors import InputError
from fsf_opt._validate import check_finite_scalar
from fsf_opt.model.limits import MAX_ENTRY, check_dofs
from fsf_opt.model.structure import Structure


def beam_element_matrices(EI: float, rhoA: float, le: float) -> tuple[np.ndarray, np.ndarray]:
    """Euler-Bernoulli element stiffness and consistent mass (thesis Eq 163-164).

    DOFs are ``[y_i, theta_i, y_{i+1}, theta_{i+1}]``.  (The OCR text of Eq 163
    prints ``-12L`` in row 1; the standard element, which the thesis cites from
    Craig 1981, has ``-12``.)
    """
    L = le
    k = EI / L**3 * np.array([
        [12, 6 * L, -12, 6 * L],
        [6 * L, 4 * L**2, -6 * L, 2 * L**2],
        [-12, -6 * L, 12, -6 * L],
        [6 * L, 2 * L**2, -6 * L, 4 * L**2],
    ])
    m = rhoA * L / 420 * np.array([
        [156, 22 * L, 54, -13 * L],
        [22 * L, 4 * L**2, 13 * L, -3 * L**2],
        [54, 13 * L, 156, -22 * L],
        [-13 * L, -3 * L**2, -22 * L, 4 * L**2],
    ])
    return k, m


def _element_matrices(EI: float, rhoA: float, le: float) -> tuple[np.ndarray, np.ndarray]:
    """:func:`beam_element_matrices`, refused (naming the beam's fields) unless every entry
    is finite and within :data:`~fsf_opt.model.limits.MAX_ENTRY`."""
    with np.errstate(all="ignore"):  # a tiny element length overflows EI / le^3 to inf
        ke, me = beam_element_matrices(np.float64(EI), np.float64(rhoA), np.float64(le))
    for mat, what in ((ke, "stiffness (`E`, `I`"), (me, "mass (`rho`, `area`")):
        top = float(np.max(np.abs(mat)))
        if not top <= MAX_ENTRY:
            size = f"of {top:.3g}" if np.isfinite(top) else "that overflow"
            raise InputError(f"the beam's element {what}, `length`, `elements`) has entries "
                             f"{size}, beyond the {MAX_ENTRY:g} fsf-opt takes (MAX_ENTRY); "
                             "fix: check the units")
    return ke, me


def euler_bernoulli_beam(
    *,
    elements: int,
    length: float,
    EI: float,
    rhoA: float,
    root_translational: float = 0.0,
    root_rotational: float = 0.0,
    tip_mass: float = 0.0,
    tip_inertia: float = 0.0,
    actuators: Sequence[str] = (),
    clamped: bool = False,
    name: str = "beam",
) -> Structure:
    """Assemble a uniform Euler-Bernoulli beam (thesis Eq 163-166).

    Nodes ``1..elements+1`` run from the root to the tip; DOFs are ordered
    ``[y1, th1, y2, th2, ...]`` (thesis Eq 166).  The root node is held by springs
    ``root_translational`` (on ``y1``) and ``root_rotational`` (on ``th1``); with
    ``clamped=True`` the root node is removed instead (a rigid cantilever).

    Parameters
    ----------
    elements
        Number of equal elements (>= 1; at most ``MAX_DOFS / 2 - 1``,
        :data:`~fsf_opt.model.limits.MAX_DOFS`).
    length, EI, rhoA
        Beam length, bending stiffness and mass per unit length.
    root_translational, root_rotational
        Root spring constants (>= 0).
    tip_mass, tip_inertia
        Point mass and rotary inertia added at the tip node.
    actuators
        DOF labels at which a unit force actuator acts (one column of ``D`` each).
    """
    if not isinstance(elements, int) or isinstance(elements, bool) or elements < 1:
        raise InputError(f"`elements` must be an integer >= 1; got {elements!r}")
    check_dofs(2 * elements + 2, f"`elements` = {elements} makes {2 * elements + 2} DOFs",
               error=InputError)
    length = check_finite_scalar(length, "length", positive=True)
    EI = check_finite_scalar(EI, "EI", positive=True)
    rhoA = check_finite_scalar(rhoA, "rhoA", positive=True)
    kt = check_finite_scalar(root_translational, "root_translational", nonnegative=True)
    kr = check_finite_scalar(root_rotational, "root_rotational", nonnegative=True)
    mt = check_finite_scalar(tip_mass, "tip_mass", nonnegative=True)
    jt = check_finite_scalar(tip_inertia, "tip_inertia", nonnegative=True)
    nn = elements + 1
    ndof = 2 * nn
    K = np.zeros((ndof, ndof))
    M = np.zeros((ndof, ndof))
    ke, me = _element_matrices(EI, rhoA, length / elements)
    for e in range(elements):
        sl = slice(2 * e, 2 * e + 4)
        K[sl, sl] += ke
        M[sl, sl] += me
    K[0, 0] += kt
    K[1, 1] += kr
    M[-2, -2] += mt
    M[-1, -1] += jt
    labels = [f"{kind}{i + 1}" for i in range(nn) for kind in ("y", "th")]
    if clamped:
        K, M, labels = K[2:, 2:], M[2:, 2:], labels[2:]
    return Structure(M=M, K=K, D=_actuator_map(labels, actuators), dof_labels=tuple(labels),
                     actuator_labels=tuple(actuators) or ("none",), name=name)


def spring_mass_chain(
    *,
    masses: Sequence[float] | float,
    springs: Sequence[float] | float,
    ground_springs: Sequence[float] | None = None,
    pads: Sequence[float] | float | None = None,
    b: Fraction | str | float | None = None,
    actuators: Sequence[str] = (),
    count: int | None = None,
    name: str = "chain",
) -> Structure:
    """Masses in a line: ``springs[0]`` ties mass 1 to ground, ``springs[i]`` ties mass
    ``i`` to mass ``i+1``; an optional spring ``ground_springs[i]`` and an optional
    viscoelastic pad ``pads[i] D^b`` tie mass ``i+1`` to ground.

    With ``springs=[4, 2, 4]`` (``len(masses)+1`` springs: the last ties the last
    mass to ground) and masses ``[0.5, 0.5]`` this is thesis Example 1,
    ``K = [[6, -2], [-2, 6]]``.

    Parameters
    ----------
    masses
        ``N`` positive masses; DOF labels ``m1..mN``.
    springs
        ``N - 1`` inter-mass springs plus optionally one spring to ground at each
        end: length ``N - 1``, ``N`` (left end grounded) or ``N + 1`` (both ends).
    pads, b
        Viscoelastic pad coefficients to ground (``K_V`` diagonal) and their order.
    count
        With scalar ``masses`` (and scalar ``springs``, ``pads``): a uniform chain of
        ``count`` masses with ``count + 1`` springs (both ends grounded).
    """
    if count is not None:
        if not isinstance(count, int) or isinstance(count, bool) or count < 1:
            raise InputError(f"`count` must be an integer >= 1; got {count!r}")
        check_dofs(count, f"`count` = {count} makes {count} DOFs", error=InputError)
        for key, val, size in (("masses", masses, count), ("pads", pads, count)):
            if val is not None and np.ndim(val) != 0 and np.size(val) != size:
                raise InputError(f"`{key}` must be one number or a list of `count` = {count} "
                                 f"numbers; got {np.size(val)}")
        if np.ndim(masses) == 0:
            masses = [float(masses)] * count
        if np.ndim(springs) == 0:
            springs = [float(springs)] * (count + 1)
        if pads is not None and np.ndim(pads) == 0:
            pads = [float(pads)] * count
    m = np.array(masses, dtype=float)
    if m.ndim != 1 or m.size < 1 or not np.all(np.isfinite(m)) or np.any(m <= 0):
        raise InputError("`masses` must be a non-empty list of positive numbers")
    N = m.size
    check_dofs(N, f"`masses` lists {N} masses (DOFs)", error=InputError)
    k = np.array(springs, dtype=float)
    if k.ndim != 1 or k.size not in (N - 1, N, N + 1) or not np.all(np.isfinite(k)) \
            or np.any(k < 0):
        raise InputError(f"`springs` must list N-1, N or N+1 = {N - 1}..{N + 1} "
                         f"non-negative numbers; got {k.size}")
    K = np.zeros((N, N))
    left = k.size >= N
    right = k.size == N + 1
    inner = k[1:] if left else k
    inner = inner[: N - 1]
    for i, ki in enumerate(inner):
        K[i, i] += ki
        K[i + 1, i + 1] += ki
        K[i, i + 1] -= ki
        K[i + 1, i] -= ki
    if left:
        K[0, 0] += k[0]
    if right:
        K[-1, -1] += k[-1]
    if ground_springs is not None:
        g = _per_mass(ground_springs, N, "ground_springs")
        K += np.diag(g)
    K_V = None
    if pads is not None:
        K_V = np.diag(_per_mass(pads, N, "pads"))
        if b is None:
            raise InputError("`b` (pad order) is required when `pads` is given")
    labels = tuple(f"m{i + 1}" for i in range(N))
    return Structure(M=np.diag(m), K=K, D=_actuator_map(labels, actuators),
                     K_V=K_V, b=b if K_V is not None else None, dof_labels=labels,
                     actuator_labels=tuple(actuators) or ("none",), name=name)


def _per_mass(values: Sequence[float], N: int, name: str) -> np.ndarray:
    arr = np.array(values, dtype=float)
    if arr.shape != (N,) or not np.all(np.isfinite(arr)) or np.any(arr < 0):
        raise InputError(f"`{name}` must list {N} non-negative numbers (one per mass)")
    return arr


def _actuator_map(labels: Sequence[str], actuators: Sequence[str]) -> np.ndarray:
    """Unit-force actuator columns at the named DOFs (a zero column if none)."""
    index = {lab: i for i, lab in enumerate(labels)}
    D = np.zeros((len(labels), max(1, len(actuators))))
    for j, a in enumerate(actuators):
        if a not in index:
            raise InputError(f"`actuators`: unknown DOF label {a!r}; the labels run "
                             f"{labels[0]}, {labels[1] if len(labels) > 1 else ''} ... "
                             f"{labels[-1]}")
        D[index[a], j] = 1.0
    return D
