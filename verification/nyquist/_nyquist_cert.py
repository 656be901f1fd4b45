"""The modal Nyquist certificate of a design's loop (structures with an exact modal plant).

For a structure with no viscoelastic term and damping diagonal in the mass-normalised
modal basis (``Phi' C Phi`` diagonal to rounding, e.g. ``[weights] damping_ratio``), the
closed-loop poles are, by Sylvester's determinant identity ``det(sI - A + B G* C) =
det(sI - A) det(I_m + G* C (sI - A)^-1 B)``, the zeros of the return difference
``f(s) = det(I_m + G* P(s))`` (:mod:`verification.nyquist._nyquist_bounds`) away from the
open-loop poles:

* **realised loop**: ``P`` is the plant's displacement transfer at the channel DOFs times
  each channel's Oustaloup filter (and roll-off), the closed-loop poles are the LTI
  eigenvalues;
* **ideal loop**: ``P`` has ``s^alpha_k`` (principal branch); the expanded system's
  eigenvalues ``lambda`` on the principal sheet (``|arg lambda| < pi/n``) map to
  ``s = lambda^n`` with ``|arg s| < pi``, and ``det(lambda^(2n) M + lambda^n C + K +
  D G* Y(lambda))`` factors the same way, so they are the zeros of ``f`` in the cut plane;
  the others (``|arg lambda| >= pi/n``) are stable by Matignon's test.

Every open-loop pole (plant modes with damping ``z_j``, filter poles on the negative real
axis) lies outside ``Omega_delta = {|arg s| < pi/2 + delta}`` for ``sin delta < min z_j``,
so :func:`verification.nyquist._nyquist.winding` counts exactly the closed-loop poles with damping
ratio below ``sin delta`` (``delta = 0``: the right half plane; zeros counted with
multiplicity, both poles of a conjugate pair).  A loop is

* ``unstable`` when the count at ``delta = 0`` is positive (the count is the number of
  unstable poles, rigorous);
* ``certified`` when it is 0 there and the count at the damping floor was proved (the
  design is then *marginal* if that count is positive,
  :func:`verification.design._damping.damping_report`);
* ``inconclusive`` when a count could not be proved within its budget.

The least damping ratio is bracketed by a few bisection steps on ``delta``: no zero below
``lo`` is proved, a positive count below ``hi`` is proved (``hi`` is ``None`` when no count
up to ``0.9 min z_j`` is positive; modes that the feedback cannot reach stay at ``z_j``).
The mass-normalised modes ``Phi`` from ``eigh`` are taken as exact; the residual
``||K Phi - M Phi W^2||_F / ||K||_F`` and the relative off-diagonal size of ``Phi' C Phi``
are recorded in the certificate (``checks``).
"""

from __future__ import annotations

import math
import time

import numpy as np

from fsf_opt._errors import InputError
from fsf_opt.fractional.design import Design
from fsf_opt.model.problem import Problem

from .._certificate import Certificate
from ._nyquist import Winding, winding
from ._nyquist_bounds import ModalLoop

METHOD = "argument principle (modal Nyquist)"
#: The realised loop is certified by the modal Nyquist count above this many states.
NYQUIST_REALISED_STATES = 2500
#: The ideal loop is certified by the modal Nyquist count above this many states.
NYQUIST_IDEAL_STATES = 3000
#: ``Phi' C Phi`` counts as diagonal when its off-diagonal part is this small relative to
#: its largest diagonal entry.
DIAGONAL_RTOL = 1e-10
#: Bisection steps of the least-damping bracket.
BISECTION_STEPS = 5
#: The bracket's top is at most this fraction of the least open-loop damping ratio.
TOP_FRACTION = 0.9
#: Wall-time budget of one loop's counts (s).
LOOP_BUDGET_S = 300.0


def modal_data(problem: Problem) -> dict:
    """``w``, ``c``, ``phi`` and the residuals of the modal basis."""
    from fsf_opt.model.normal_modes import modal_basis

    s = problem.structure
    phi, _ = modal_basis(problem)
    k = np.diag(phi.T @ s.K @ phi).copy()
    Cm = phi.T @ s.C @ phi
    c = np.diag(Cm).copy()
    off = Cm - np.diag(c)
    scale = max(float(np.max(np.abs(c))), 1e-300)
    res = float(np.linalg.norm(s.K @ phi - (s.M @ phi) * k) / np.linalg.norm(s.K))
    return {"phi": phi, "k": k, "c": c, "offdiag": float(np.max(np.abs(off))) / scale,
            "phi_residual": res}


def not_applicable(problem: Problem, floor: float = 0.0, data: dict | None = None
                   ) -> str | None:
    """Why the modal Nyquist certificate does not apply to ``problem`` (``None``: it does)."""
    s = problem.structure
    if s.is_viscoelastic:
        return "the structure is viscoelastic"
    d = data or modal_data(problem)
    if d["offdiag"] > DIAGONAL_RTOL:
        return f"Phi' C Phi is not diagonal (off-diagonal {d['offdiag']:.2g} relative)"
    if not np.all(d["k"] > 0):
        return "a mode has zero frequency (rigid body)"
    z = d["c"] / (2 * np.sqrt(d["k"]))
    if not (np.all(z > 0) and np.all(z < 1)):
        return "a mode is undamped or not underdamped (needs 0 < z_j < 1)"
    if not floor < float(np.min(z)) * TOP_FRACTION:
        return (f"the damping floor {floor:g} is not below {TOP_FRACTION} x the least modal "
                f"damping {float(np.min(z)):.3g}")
    return None


def modal_loop(problem: Problem, design: Design, kind: str, n_states: int,
               data: dict | None = None) -> ModalLoop:
    """The :class:`~verification.nyquist._nyquist_bounds.ModalLoop` of one loop of ``design``."""
    s = problem.structure
    d = data or modal_data(problem)
    phi, k, c = d["phi"], d["k"], d["c"]
    B = phi.T @ s.D
    rows, gain, alpha, grouped = channel_rows(problem, design, phi)
    W = (rows.T[:, :, None] * B[:, None, :]).reshape(k.size, -1)
    poles = -c / 2 + 1j * np.sqrt(k - c * c / 4)
    factors = () if kind == "ideal" else tuple(_factors(problem, a) for a in alpha)
    return ModalLoop(kind=kind, w=np.sqrt(k), c=c, poles=poles, weights=W, gain=gain,
                     alpha=alpha, factors=factors, n_states=n_states,
                     info={"channels": len(design.channels), "grouped": grouped})


def channel_rows(problem: Problem, design: Design, phi: np.ndarray) -> tuple:
    """``(rows, gain, alpha, grouped)``: the channels' mode-shape rows ``Phi[d_k, :]``,
    ``G*`` and the orders, grouped by order when that gives fewer channels
    (:func:`_group_by_order`)."""
    s = problem.structure
    rows = phi[[s.dof_index(ch.dof) for ch in design.channels]]
    gain = np.asarray(design.gain, float)
    alpha = np.array([float(ch.order) for ch in design.channels])
    grouped = _group_by_order(rows, gain, alpha)
    if grouped is not None:
        rows, gain, alpha = grouped
    return rows, gain, alpha, grouped is not None


def _group_by_order(rows: np.ndarray, gain: np.ndarray, alpha: np.ndarray):
    """Channels of one order share their filter ``h``, so ``G* P(s) = sum over orders of
    h_alpha(s) sum_j (G*_alpha Phi[d_alpha, j]) (Phi' D)[j, :] g_j(s)``: one virtual channel
    per order and input, with rows ``G*_alpha Phi[d_alpha, :]`` and gain ``[I I ...]``.
    ``(rows, gain, alpha)`` of that loop, or ``None`` when it has no fewer channels (a
    full-state LQR design has ``2N`` channels and two orders).  Like ``Phi' D``, the
    combined rows are formed in floating point and taken as the model's data."""
    m = gain.shape[0]
    orders = np.unique(alpha)
    if m * orders.size >= alpha.size:
        return None
    vrows = np.vstack([gain[:, alpha == a] @ rows[alpha == a] for a in orders])
    vgain = np.tile(np.eye(m), orders.size)
    return vrows, vgain, np.repeat(orders, m)


def _factors(problem: Problem, order: float) -> tuple:
    """``(e, gain, kappa, rho, pi)`` of the realised filter of one channel."""
    from fsf_opt.realised.realisation import VELOCITY, channel_filter

    f = channel_filter(order, band=problem.band, sections=problem.sections,
                       rolloff=getattr(problem, "rolloff", None))
    kap, rho, pi, g = [], [], [], 1.0
    if f.rational is not None:
        q = f.rational
        kap, rho, pi, g = [np.ones(q.sections)], [q.poles - q.zeros], [q.poles], q.gain
    if f.rolloff is not None:
        wk = f.rolloff.corners()
        kap, rho, pi = kap + [np.zeros(wk.size)], rho + [wk], pi + [-wk]
    return (int(f.input == VELOCITY), float(g), _cat(kap), _cat(rho), _cat(pi))


def _cat(xs: list) -> np.ndarray:
    return np.concatenate(xs) if xs else np.zeros(0)


def _count(loop, zeta, deadline, runs) -> Winding:
    w = winding(loop, math.asin(zeta), budget_s=max(1.0, deadline - time.perf_counter()))
    runs.append(w)
    return w


def _bracket(loop, floor, ztop, deadline, runs):
    """``(floor count, lo, hi)`` after the count at 0 proved stability (module docstring)."""
    lo, hi = 0.0, None
    cf = 0
    if floor > 0:
        wf = _count(loop, floor, deadline, runs)
        if wf.count is None:
            return None, lo, hi
        cf = wf.count
        lo, hi = (0.0, floor) if cf else (floor, None)
    if hi is None:
        wt = _count(loop, ztop, deadline, runs)
        if wt.count == 0:
            return cf, ztop, None
        if wt.count is not None:
            hi = ztop
    for _ in range(BISECTION_STEPS if hi is not None else 0):
        mid = math.sqrt(lo * hi) if lo > 0 else hi / 8
        w = _count(loop, mid, deadline, runs)
        if w.count is None:
            break
        lo, hi = (lo, mid) if w.count else (mid, hi)
    return cf, lo, hi


def nyquist_certificate(problem: Problem, design: Design, kind: str, *, n_states: int,
                        m: int, floor: float = 0.0, budget_s: float = LOOP_BUDGET_S,
                        data: dict | None = None) -> Certificate:
    """The modal Nyquist :class:`~verification._certificate.Certificate` of one loop.

    Parameters
    ----------
    kind
        ``"ideal"`` (base order ``1/m``) or ``"realised"``.
    n_states
        State dimension of the loop (reported only).
    floor
        The damping floor; the count below it decides *marginal*.
    data
        :func:`modal_data` of ``problem``, if already computed.

    Raises
    ------
    InputError
        The structure does not qualify (:func:`not_applicable`).
    """
    t0 = time.perf_counter()
    data = data or modal_data(problem)
    why = not_applicable(problem, floor, data)
    if why:
        raise InputError(f"the modal Nyquist certificate does not apply: {why}")
    loop = modal_loop(problem, design, kind, n_states, data)
    zmin = float(np.min(loop.c / (2 * loop.w)))
    runs: list[Winding] = []
    deadline = t0 + budget_s
    w0 = _count(loop, 0.0, deadline, runs)
    cf, lo, hi = None, None, None
    if w0.count == 0:
        cf, lo, hi = _bracket(loop, floor, TOP_FRACTION * zmin, deadline, runs)
    return _assemble(kind, m, w0, cf, lo, hi, floor, runs, data, loop, zmin,
                     time.perf_counter() - t0)


def _assemble(kind, m, w0, cf, lo, hi, floor, runs, data, loop, zmin, wall) -> Certificate:
    order = 1.0 / m if kind == "ideal" else 1.0
    stable = w0.count == 0
    decided = w0.count is not None
    certified = stable and cf is not None
    if not decided:
        reason = f"the right-half-plane count was not proved: {w0.reason}"
    elif not stable:
        reason = (f"the argument principle counts {w0.count} closed-loop pole(s) in the "
                  "right half plane")
    elif cf is None:
        reason = ("no pole in the right half plane (proved), but the count below the damping "
                  f"floor {floor:g} was not proved: {runs[-1].reason}")
    else:
        least = (f"least damping ratio in [{lo:.3g}, {hi:.3g}]" if hi is not None else
                 f"least damping ratio at least {lo:.3g} (the search stops at {TOP_FRACTION} "
                 f"x the least open-loop damping {zmin:.3g})")
        reason = (f"no pole in the closed right half plane (proved winding count 0); "
                  f"{cf} pole(s) below the floor {floor:g}; {least}")
    verdict = "inconclusive" if not decided or (stable and not certified) else (
        "certified" if certified else "unstable")
    margin = math.asin(lo) / (m if kind == "ideal" else 1) if lo is not None else float("nan")
    proved = [w for w in runs if w.count is not None]
    checks = {
        "winding_count_rhp": w0.count,
        "winding_count_floor": cf,
        "segments": sum(w.segments for w in runs),
        "worst_ratio": max((w.worst_ratio for w in proved), default=float("nan")),
        "min_abs_f": min((w.min_abs_f for w in proved), default=float("nan")),
        "R": w0.R,
        "tail_norm": w0.tail,
        "phi_residual": data["phi_residual"],
        "damping_offdiag": data["offdiag"],
    }
    curve = {}
    if w0.curve:
        r, f = w0.curve
        curve = {"r": r, "f_re": f.real, "f_im": f.imag}
    details = {"nyquist": {"counts": [w.to_dict() for w in runs], "floor": floor,
                           "damping_bracket": None if lo is None else [lo, hi],
                           "floor_count": cf, "least_open_loop_damping": zmin,
                           "n_states": loop.n_states, "curve": curve}}
    return Certificate(order=order, verdict=verdict, stable=stable, certified=certified,
                       margin_rad=margin, distance_margin=float("nan"), method=METHOD,
                       reason=reason, checks=checks, wall_s=wall, loop=kind, details=details,
                       eigen_decided=decided)
