"""Time responses as data: the state of a loop and the motion of a structure, plus the
validated time grids every simulator shares (:mod:`fsf_opt.fractional.simulate`,
:mod:`fsf_opt.fractional.structure_response`, :mod:`fsf_opt.realised.simulate`)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fsf_opt._errors import InputError

HISTORIES = ("released", "relaxed", "rest")
"""What a structure did before ``t = 0`` (:mod:`fsf_opt.fractional.structure_response`)."""


@dataclass(frozen=True, kw_only=True)
class TimeResponse:
    """Solution of ``D^order z = A z`` (or ``x' = A x``) on a time grid.

    Attributes
    ----------
    t : ndarray, shape (nt,)
    z : ndarray, shape (nt, n)
        State at each time (time along the first axis).
    order : float
    method : str
        ``"eigen"``, ``"reduction"`` or ``"expm"`` (ordinary LTI solution).
    cond_V : float
        Condition number of the eigenvector matrix of the balanced ``A`` (``nan`` if the
        eigen-decomposition was not attempted).
    imag_residual : float
        ``max |Im z| / max |z|`` before taking the real part (eigen method; 0 otherwise).
    substeps : int
        Internal steps per grid step (reduction, expm); 1 for the eigen method.
    reason : str
        Why this method was used.
    """

    t: np.ndarray
    z: np.ndarray
    order: float
    method: str
    cond_V: float = math.nan
    imag_residual: float = 0.0
    substeps: int = 1
    reason: str = ""

    def __post_init__(self) -> None:
        t = np.array(self.t, dtype=float)
        z = np.array(self.z, dtype=float)
        if t.ndim != 1 or z.ndim != 2 or z.shape[0] != t.size:
            raise InputError(f"`z` must have shape (len(t), n) = ({t.size}, n); got {z.shape}")
        if self.method not in ("eigen", "reduction", "expm"):
            raise InputError(f"`method` must be 'eigen', 'reduction' or 'expm'; got "
                             f"{self.method!r}")
        for arr in (t, z):
            arr.setflags(write=False)
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "z", z)


@dataclass(frozen=True, kw_only=True)
class StructureResponse:
    """Displacements, velocities and control effort of a closed loop.

    Attributes
    ----------
    t : ndarray, shape (nt,)
    w, v : ndarray, shape (nt, N)
        Displacements and velocities of every DOF.
    u : ndarray, shape (nt, n_inputs)
        Control effort ``u = -G* y``; ``+-inf`` at ``t = 0`` where a channel sees a jump.
    loop : str
        ``"ideal"``, ``"realised"`` or ``"sampled"`` (sampled-data loop).
    history : str
        One of :data:`HISTORIES` (module docstring).
    design_method : str
        The design's method (``"lqr"``, ``"transform"``, ...).
    dof_labels, actuator_labels : tuple of str
    state : TimeResponse
        The underlying solution: ``E_q(A t^q) z(0)`` of the ideal loop (without the
        ``t^-a`` terms of the history) or ``[x; filter states]`` of the realised loop.
    singular : bool
        Whether ``u`` has a ``t^-a`` singularity at ``t = 0``.
    """

    t: np.ndarray
    w: np.ndarray
    v: np.ndarray
    u: np.ndarray
    loop: str
    history: str
    design_method: str
    dof_labels: tuple[str, ...]
    actuator_labels: tuple[str, ...]
    state: TimeResponse
    singular: bool = False

    def __post_init__(self) -> None:
        t = np.array(self.t, dtype=float)
        t.setflags(write=False)
        object.__setattr__(self, "t", t)
        nt = t.size
        for name, width in (("w", len(self.dof_labels)), ("v", len(self.dof_labels)),
                            ("u", len(self.actuator_labels))):
            arr = np.array(getattr(self, name), dtype=float)
            if arr.shape != (nt, width):
                raise InputError(f"`{name}` must have shape ({nt}, {width}); got {arr.shape}")
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        if self.loop not in ("ideal", "realised", "sampled"):
            raise InputError(f"`loop` must be 'ideal', 'realised' or 'sampled'; got "
                             f"{self.loop!r}")
        if self.history not in HISTORIES:
            raise InputError(f"`history` must be one of {HISTORIES}; got {self.history!r}")

    def dof(self, label: str) -> int:
        """Column of a DOF in ``w`` and ``v``."""
        try:
            return self.dof_labels.index(label)
        except ValueError:
            raise InputError(f"unknown DOF label {label!r}") from None


def check_times(t: object) -> np.ndarray:
    try:
        arr = np.array(t, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"`t` must be a 1-D array of times; got {type(t).__name__}") from None
    if arr.ndim != 1 or arr.size == 0:
        raise InputError(f"`t` must be a non-empty 1-D array; got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InputError("`t` must be finite (found NaN or inf)")
    if arr[0] < 0:
        raise InputError(f"`t` must start at t >= 0; got t[0] = {arr[0]!r}")
    if arr.size > 1 and not np.all(np.diff(arr) > 0):
        k = int(np.argmin(np.diff(arr)))
        raise InputError(f"`t` must be strictly increasing; t[{k}] = {arr[k]!r} >= "
                         f"t[{k + 1}] = {arr[k + 1]!r}")
    return arr


def check_vector(value: object, n: int, name: str) -> np.ndarray:
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"`{name}` must be a real vector of length {n}") from None
    if arr.shape != (n,):
        raise InputError(f"`{name}` must have shape ({n},); got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"`{name}` must be finite; got {arr.tolist()}")
    return arr


@dataclass(frozen=True)
class TimeGrid:
    h: float
    index: np.ndarray  # t = index * h
    uniform: bool


def time_grid(t: np.ndarray) -> TimeGrid:
    """The uniform step of ``t`` and its indices (``uniform`` False if not a k*h grid)."""
    if t.size == 1:
        return TimeGrid(h=float(t[0]), index=np.array([1 if t[0] > 0 else 0]), uniform=True)
    h = float(t[-1] - t[0]) / (t.size - 1)
    k0 = t[0] / h
    ok = np.max(np.abs(np.diff(t) - h)) <= 1e-9 * h and abs(k0 - round(k0)) <= 1e-6
    return TimeGrid(h=h, index=np.arange(t.size) + int(round(k0)), uniform=bool(ok))
