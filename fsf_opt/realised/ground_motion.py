"""Load records and the time-history response of a realised loop to them.

A synthetic record is drawn from the load's spectrum by the spectral representation
method (Shinozuka and Deodatis 1991 [1]_): with the two-sided PSD ``S(omega)``
(:func:`load_psd`), frequencies ``omega_k = (k - 1/2) d_omega`` up to ``omega_max`` and
independent uniform phases ``phi_k`` (a fixed seed),
``a(t) = e(t) sum_k sqrt(4 S(omega_k) d_omega) cos(omega_k t + phi_k)``, whose variance is
``int S`` over ``|omega| < omega_max`` and whose period ``2 pi / d_omega`` is the record
length (so a stationary record, ``e = 1``, has exactly that variance).  The envelope
``e(t)`` is the trapezoid-exponential of Jennings, Housner and Tsai: ``(t / t1)^2``
up to ``t1``, 1 up to ``t2``, then ``exp(-c (t - t2))``.

References
----------
.. [1] M. Shinozuka, G. Deodatis, "Simulation of stochastic processes by spectral
   representation", Appl. Mech. Rev. 44(4), 191-204, 1991.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from fsf_opt._errors import InputError
from fsf_opt.model.loads import Disturbance, shaping_filter

__all__ = ["IDEAL_MAX_STATES", "load_psd", "read_record", "simulate_record",
           "simulate_record_ideal", "synthetic_record"]


def load_psd(d: Disturbance, omega: np.ndarray) -> np.ndarray:
    """Two-sided PSD of the load ``a`` (ground acceleration, or each force input) at
    ``omega``: ``S0 |Cs (j omega - As)^-1 Bs|^2`` of the shaping filter, ``S0`` if white."""
    omega = np.asarray(omega, dtype=float)
    filt = shaping_filter(d)
    if filt is None:
        return np.full(omega.shape, d.S0)
    As, Bs, Cs = filt
    w = omega.ravel()[:, None, None]
    H = Cs @ np.linalg.solve(1j * w * np.eye(As.shape[0]) - As, np.broadcast_to(
        Bs, (w.shape[0],) + Bs.shape))
    return d.S0 * np.abs(H[:, 0, 0].reshape(omega.shape)) ** 2


def synthetic_record(d: Disturbance, *, duration: float, dt: float, seed: int = 0,
                     omega_max: float | None = None,
                     envelope: tuple[float, float, float] | None = None
                     ) -> tuple[np.ndarray, np.ndarray]:
    """``(t, a)``: a record of the load's spectrum (module docstring).

    Parameters
    ----------
    d : Disturbance
    duration, dt : float
        Record length and sample step, s (``omega_max`` defaults to ``pi / (2 dt)``,
        half the Nyquist frequency).
    seed : int
        Seed of the phases.
    envelope : (t1, t2, c), optional
        Trapezoid-exponential envelope; ``None``: stationary.
    """
    if not (math.isfinite(duration) and math.isfinite(dt) and 0 < 10 * dt <= duration):
        raise InputError(f"`duration` and `dt` must be positive with duration >= 10 dt; got "
                         f"{duration!r}, {dt!r}")
    wmax = math.pi / (2 * dt) if omega_max is None else float(omega_max)
    t = np.arange(0.0, duration + 0.5 * dt, dt)
    dw = 2 * math.pi / duration
    w = (np.arange(max(1, int(wmax / dw))) + 0.5) * dw
    amp = np.sqrt(4.0 * load_psd(d, w) * dw)
    phase = np.random.default_rng(seed).uniform(0.0, 2 * math.pi, w.size)
    a = np.zeros_like(t)
    for k0 in range(0, w.size, 256):            # blocks: memory t.size x 256
        sl = slice(k0, k0 + 256)
        a += np.cos(np.outer(t, w[sl]) + phase[sl]) @ amp[sl]
    if envelope is not None:
        t1, t2, c = envelope
        if not (0 < t1 <= t2 and c >= 0):
            raise InputError(f"`envelope` must be (t1, t2, c) with 0 < t1 <= t2, c >= 0; got "
                             f"{envelope!r}")
        a *= np.where(t < t1, (t / t1) ** 2, np.where(t <= t2, 1.0, np.exp(-c * (t - t2))))
    return t, a


def read_record(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """``(t, a)`` from a text file of two columns, time (s) and the load (comma or
    whitespace separated, ``#`` comments).

    Raises
    ------
    InputError
        Unreadable, not two columns, fewer than 2 rows, NaN/inf, or time not increasing.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read the record file {str(p)!r}: {exc}") from None
    rows = []
    for k, line in enumerate(text.splitlines(), 1):
        line = line.split("#", 1)[0].replace(",", " ").split()
        if not line:
            continue
        try:
            vals = [float(v) for v in line]
        except ValueError:
            raise InputError(f"record file {p.name!r} line {k}: not numbers; give two columns, "
                             "time and acceleration") from None
        if len(vals) != 2:
            raise InputError(f"record file {p.name!r} line {k}: {len(vals)} columns; give two, "
                             "time and acceleration")
        rows.append(vals)
    arr = np.array(rows, dtype=float).reshape(-1, 2)
    if arr.shape[0] < 2:
        raise InputError(f"record file {p.name!r} needs at least 2 rows (time, acceleration)")
    if not np.all(np.isfinite(arr)):
        k = int(np.flatnonzero(~np.all(np.isfinite(arr), axis=1))[0])
        raise InputError(f"record file {p.name!r} row {k + 1}: NaN or infinite value; remove "
                         "or fill it")
    bad = np.flatnonzero(np.diff(arr[:, 0]) <= 0)
    if bad.size:
        raise InputError(f"record file {p.name!r}: time is not increasing at row {bad[0] + 2} "
                         f"({arr[bad[0], 0]:g} then {arr[bad[0] + 1, 0]:g}); sort the rows")
    return arr[:, 0].copy(), arr[:, 1].copy()


def simulate_record(problem, design, t: np.ndarray, a: np.ndarray) -> dict:
    """Response of ``design``'s realised loop (``None``: the uncontrolled structure) to
    the load record ``(t, a)`` from rest (linear interpolation between samples); the
    record is the ground acceleration, or the force of every pattern column at once.

    Returns
    -------
    dict
        ``{"t", "outputs": {name: y(t)}, "acceleration": {label: a(t)}, "force":
        {actuator: u(t)}}`` (absolute accelerations; none for a force load).
    """
    from scipy.signal import lsim

    from fsf_opt.fractional.expanded import Channel
    from fsf_opt.realised.evaluate import realised_loop
    from fsf_opt.realised.h2_index import output_maps
    from fsf_opt.realised.plant import realised_plant

    plant = realised_plant(problem)               # no shaping filter: the record is the load
    if design is None:
        channels = (Channel(problem.structure.dof_labels[0], 0),)
        gain = np.zeros((plant.B.shape[1], 1))
    else:
        channels, gain = design.channels, np.asarray(design.gain)
    loop = realised_loop(problem, channels)
    n = loop.A.shape[0]
    N = plant.N
    phi = plant.T[N:, N:]
    Bw = np.zeros((n, 1))
    Bw[N:2 * N, 0] = (phi.T @ problem.loads.disturbance.E).sum(axis=1)
    K = gain @ loop.C
    maps = output_maps(problem, plant)

    def ext(M: np.ndarray) -> np.ndarray:
        return np.hstack([M, np.zeros((M.shape[0], n - plant.n))])

    rows = [ext(maps["Cx"]), -K]
    if maps["Ax"] is not None and maps["acc_names"]:
        rows.append(ext(maps["Ax"]) - maps["Au"] @ K)
    C = np.vstack(rows)
    _, y, _ = lsim((loop.closed(gain), Bw, C, np.zeros((C.shape[0], 1))), a, t, interp=True)
    y = np.atleast_2d(y.T if y.ndim > 1 else y[None, :])
    ny, nu = len(maps["names"]), len(maps["actuators"])
    out = {"t": t, "outputs": dict(zip(maps["names"], y[:ny], strict=True)),
           "force": dict(zip(maps["actuators"], y[ny:ny + nu], strict=True)),
           "acceleration": {}}
    if len(rows) == 3:
        out["acceleration"] = dict(zip(maps["acc_names"], y[ny + nu:], strict=True))
    return out


IDEAL_MAX_STATES = 800
"""Largest expanded ideal loop (states) :func:`simulate_record_ideal` diagonalises."""


def simulate_record_ideal(problem, design, t: np.ndarray, a: np.ndarray) -> dict:
    """Response of ``design``'s exact fractional (ideal) loop on the full model to the load
    record ``(t, a)`` from rest, the record linear between samples
    (:func:`fsf_opt.fractional.forced.simulate_ideal_forced`); same layout as
    :func:`simulate_record`.

    Raises
    ------
    SolverError
        The expanded loop has more than :data:`IDEAL_MAX_STATES` states or is not
        diagonalisable within the condition limit; the record is not a uniform grid
        from 0 (as :class:`SolverError`, so a caller can report the loop as not
        simulated).
    """
    from fsf_opt._errors import SolverError
    from fsf_opt.fractional.expanded import expand
    from fsf_opt.fractional.forced import simulate_ideal_forced

    s, loads = problem.structure, problem.loads
    fs = expand(s, problem.n, extra_orders=[c.order for c in design.channels])
    if fs.size > IDEAL_MAX_STATES:
        raise SolverError(f"the ideal loop has {fs.size} states (more than "
                          f"{IDEAL_MAX_STATES}); not simulated")
    G = np.asarray(design.gain)
    A = fs.closed(G, design.channels)
    N = fs.N
    b = np.zeros(fs.size)
    b[:N] = np.linalg.solve(s.M, loads.disturbance.E.sum(axis=1))
    try:
        state = simulate_ideal_forced(A, fs.g, b, t, a)
    except InputError as exc:
        raise SolverError(str(exc)) from None
    w = state.z[:, fs.block(0) * N:(fs.block(0) + 1) * N]
    u = -(state.z @ fs.output_matrix(design.channels).T) @ G.T
    out = {"t": t, "outputs": dict(zip(loads.outputs.names, (w @ loads.outputs.Cw.T).T,
                                       strict=True)),
           "force": dict(zip(s.actuator_labels, u.T, strict=True)), "acceleration": {}}
    if loads.disturbance.kind == "ground" and loads.outputs.acceleration:
        # D^g z_0 = w'' = (A z + b a)_top and b_top a = -r a_g: absolute = (A z)_top
        idx = [s.dof_index(lab) for lab in loads.outputs.acceleration]
        acc = state.z @ A[idx].T
        out["acceleration"] = dict(zip(loads.outputs.acceleration, acc.T, strict=True))
    return out
