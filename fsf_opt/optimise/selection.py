"""Sensor-DOF selection for the NLP design: group-sparsity continuation (private).

Each candidate DOF is a *group*: the channels of every requested order at that DOF.
The continuation minimises, on the realised loop of *all* candidates,

    J(F) + lambda J_lqr sum_g sqrt(||W_g o F_g||_F^2 + eps^2)

(a smoothed group lasso, Yuan and Lin 2006 [1]_, on the dimensionally scaled gain
``W o F``; ``W_ij = sqrt(2 m R_ii (C L C')_jj / J_ref)`` from the Gramian ``L`` of
the starting loop, so that every group has norm O(1) at the start whatever the
units of its channels) and raises ``lambda`` geometrically (continuation, each
solve warm-started).  After each solve the groups whose scaled norm has fallen
below ``PRUNE_RTOL`` times the largest are removed from the model (their channels
and filter states), provided the remaining gain still stabilises the realised
loop; the model therefore shrinks as ``lambda`` grows.  If no group falls below
the threshold for ``STALL_LEVELS`` levels the weakest one is dropped (the
group-lasso ranking decides).  The continuation runs on a *screening* realisation
(same band, ``SCREEN_SECTIONS`` Oustaloup sections: 110 instead of 374 states on
the ABE beam; plant modes above ``SCREEN_MODE_CUTOFF`` times the band's upper edge
truncated, none on the ABE beam, 50 of 102 on ``cantilever_beam:50``: 410 instead
of 510 states, same short list and design as without the cut, whereas a cut at 10x
(368 states) changed the short list and ended 0.8 % worse) and stops at a short list
of ``budget + 2`` groups;
:mod:`fsf_opt.optimise.design_search` then polishes (unpenalised NLP on the problem's own
realisation, ideal-loop check included) every ``budget``-subset of the short list
and keeps the best.  Far along the path (large ``lambda``, ``J`` several times
``J_lqr``) the group lasso favours the DOFs that stabilise most cheaply rather
than those that perform best, which is why the last, small choice is made by
exact comparison.

Every matrix handed to IPOPT is first balanced (an exact power-of-two diagonal
similarity, LAPACK ``dgebal``): ``J``, its gradient with respect to ``F`` and all
eigenvalues are unchanged, but on the ABE beam (modes to 8e4 rad/s, filters to
1e4 rad/s) the Hewer-Kenney condition number of the Lyapunov equation drops from
3e13 to 3e8, which is what lets IPOPT converge instead of stalling on noise.

References
----------
.. [1] M. Yuan, Y. Lin, "Model selection and estimation in regression with grouped
   variables", J. R. Statist. Soc. B 68(1), 49-67, 2006.
.. [2] F. Lin, M. Fardad, M. R. Jovanovic, "Design of optimal sparse feedback gains
   via the alternating direction method of multipliers", IEEE TAC 58(9),
   2426-2431, 2013 (sparsity-promoting feedback, continuation on the weight).
"""

from __future__ import annotations

import contextlib
import dataclasses
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla

from fsf_opt._errors import SolverError
from fsf_opt.fractional.expanded import Channel

#: Groups below this fraction of the largest scaled group norm are pruned.
PRUNE_RTOL = 0.05
#: Smoothing of the group norm (scaled gain units).
EPS = 1e-3
#: Continuation: first weight (relative to J_lqr), growth factor, number of levels.
LAMBDA0, LAMBDA_GROWTH, MAX_LEVELS = 1e-3, 2.5, 14

#: Oustaloup sections of the screening realisation used by the continuation (same band).
SCREEN_SECTIONS = 3
#: Screening truncation: plant modes above this multiple of the band's upper edge are
#: left out of the screening model (module docstring).
SCREEN_MODE_CUTOFF = 30.0
#: Levels without a pruned group after which the weakest group is dropped.
STALL_LEVELS = 2

SELECT_IPOPT = {"tol": 1e-5, "acceptable_tol": 1e-3, "acceptable_iter": 2,
                "acceptable_obj_change_tol": 1e-6, "max_iter": 60}


# --------------------------------------------------------------------------- BLAS threads
@contextlib.contextmanager
def blas_threads(n: int = 1) -> Iterator[None]:
    """Limit BLAS to ``n`` threads inside the block (restored afterwards, threadpoolctl).

    The NLP works on matrices of 10-400 states; on a 2-core machine a multithreaded
    OpenBLAS makes each Schur/Lyapunov solve 5-20 times slower (measured: 171 ms
    against 9 ms for the 104-state ABE loop), and single-threaded BLAS leaves the
    cores to the parallel subset enumeration.
    """
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=n, user_api="blas"):
        yield


@dataclass(frozen=True, kw_only=True)
class BalancedLoop:
    """Realised loop of a channel set, balanced (``J`` and eigenvalues unchanged)."""

    channels: tuple[Channel, ...]
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    X0: np.ndarray
    mask: np.ndarray = field(repr=False)
    lqr: object = field(default=None, repr=False)
    """LQR solution of the loop (from the problem's, :func:`fsf_opt.realised.evaluate.loop_lqr`)."""

    def kwargs(self) -> dict:
        """Arguments of :func:`fsf_opt.optimise.nlp.design_output_feedback`."""
        return {"Q": self.Q, "R": self.R, "X0": self.X0, "mask": self.mask, "lqr": self.lqr}


def balanced_loop(problem, channels: Sequence[Channel], *,
                  max_frequency: float | None = None) -> BalancedLoop:
    """:func:`fsf_opt.realised.evaluate.realised_loop`, balanced, with the mask of usable
    actuators (a column of ``B`` that is identically zero gets a zero gain row), and the
    loop's LQR solution from the problem's cached one (no CARE per loop).

    With ``max_frequency`` the plant modes above it are truncated (their two modal
    states removed, a Galerkin projection; screening only, module docstring) and the
    LQR solution is that of the truncated plant (cached as well).
    """
    from fsf_opt.realised.evaluate import loop_lqr, lqr_plant, realised_loop

    loop = realised_loop(problem, tuple(channels))
    A, B, C, Q, X0 = loop.A, loop.B, loop.C, loop.Q, loop.X0
    keep = _kept_states(loop.plant, A.shape[0], max_frequency)
    if keep is not None:
        ix = np.ix_(keep, keep)
        A, B, C, Q, X0 = A[ix], B[keep], C[:, keep], Q[ix], X0[ix]
    _, (sc, _) = sla.matrix_balance(A, permute=False, separate=True)
    A = A * sc[None, :] / sc[:, None]
    B = B / sc[:, None]
    C = C * sc[None, :]
    Q = Q * sc[:, None] * sc[None, :]
    X0 = X0 / sc[:, None] / sc[None, :]
    used = np.any(B != 0, axis=0)
    mask = np.repeat(used[:, None], len(channels), axis=1)
    plant_lqr = lqr_plant(problem) if keep is None else _truncated_lqr(problem, loop, keep)
    lqr = loop_lqr(plant_lqr, A.shape[0], sc)
    return BalancedLoop(channels=tuple(channels), A=A, B=B, C=C, Q=Q, R=np.array(loop.R),
                        X0=X0, mask=mask, lqr=lqr)


def _kept_states(plant, n: int, max_frequency: float | None) -> np.ndarray | None:
    """Loop states kept by the modal truncation, or ``None`` when nothing is cut."""
    if max_frequency is None:
        return None
    N = plant.N
    high = np.flatnonzero(np.diag(plant.A[:N, N:2 * N]) > max_frequency)
    if high.size == 0:
        return None
    keep = np.ones(n, dtype=bool)
    keep[high] = keep[N + high] = False
    return np.flatnonzero(keep)


def _truncated_lqr(problem, loop, keep: np.ndarray):
    """LQR of the truncated plant (kept by the problem's design context, per cut)."""
    from fsf_opt.realised.context import context
    from fsf_opt.realised.lqr_cost import lqr_cost
    from fsf_opt.thesis.lqr import newton_start

    n_p = loop.plant.n
    kp = keep[keep < n_p]

    def solve():
        ix = np.ix_(kp, kp)
        A, B = loop.A[ix], loop.B[kp]
        n_modes = int(np.sum(kp < loop.plant.N))
        Q = loop.Q[ix]
        return lqr_cost(A, B, Q, loop.R, loop.X0[ix],
                        G0=newton_start(A, B, n_modes, Q=Q, R=loop.R))
    return context(problem).remember(("truncated lqr", kp.tobytes()), solve)


def screening_problem(problem):
    """``problem`` with :data:`~fsf_opt.optimise.selection.SCREEN_SECTIONS` sections (the
    problem itself when it has no more), one object per problem so that its LQR (cached
    per problem object) is solved once for the selection and every polish; the object is
    kept by the problem's design context."""
    from fsf_opt.realised.context import context, derive

    if problem.sections <= SCREEN_SECTIONS:
        return problem
    return context(problem).remember("screening", lambda: derive(
        problem, dataclasses.replace(problem, sections=SCREEN_SECTIONS)))


def group_channels(dofs: Sequence[str], orders: Sequence) -> tuple[Channel, ...]:
    """Channels of the groups ``dofs``, DOF-major (``(d1, o1), (d1, o2), ...``)."""
    return tuple(Channel(d, o) for d in dofs for o in orders)


# --------------------------------------------------------------------------- selection
@dataclass(frozen=True, kw_only=True)
class Selection:
    """Outcome of :func:`select_dofs`."""

    dofs: tuple[str, ...]
    """The short list (at most ``budget + shortlist_extra`` DOFs)."""
    levels: list = field(default_factory=list)
    iterations: int = 0
    wall_s: float = 0.0
    note: str = ""


class GroupPenalty:
    """``lambda J_ref sum_g sqrt(||W_g o F_g||^2 + eps^2)`` and its gradient."""

    def __init__(self, W: np.ndarray, groups: list[np.ndarray], weight: float,
                 J_ref: float, eps: float = EPS):
        self.W, self.groups, self.weight, self.J_ref, self.eps = W, groups, weight, J_ref, eps

    def norms(self, F: np.ndarray) -> np.ndarray:
        WF = self.W * F
        return np.array([np.linalg.norm(WF[:, g]) for g in self.groups])

    def __call__(self, F: np.ndarray) -> tuple[float, np.ndarray]:
        WF = self.W * F
        c = self.weight * self.J_ref
        val = 0.0
        grad = np.zeros_like(F)
        for g in self.groups:
            r = np.sqrt(np.sum(WF[:, g] ** 2) + self.eps ** 2)
            val += r
            grad[:, g] = self.W[:, g] * WF[:, g] / r
        return c * val, c * grad


def _scale_weights(loop: BalancedLoop, F: np.ndarray, J_ref: float) -> np.ndarray:
    """``W_ij = sqrt(2 m R_ii (C L C')_jj / J_ref)`` at the gain ``F`` (1/scale of nlp)."""
    from fsf_opt.realised.performance import evaluate_loop

    ev = evaluate_loop(loop.A, loop.B, loop.C, F, loop.Q, loop.R, loop.X0, gradient=True)
    if not ev.stable:  # pragma: no cover - callers pass a stabilising gain
        raise SolverError("internal error: selection start is not stabilising")
    m = loop.B.shape[1]
    y2 = np.einsum("ij,jk,ik->i", loop.C, ev.L, loop.C)
    u2 = J_ref / (2.0 * m * np.diag(loop.R))
    W = np.sqrt(np.clip(y2[None, :], 0, None) / u2[:, None])
    W[~np.isfinite(W) | (W <= 0)] = 1.0
    return W


def select_dofs(problem, candidates: Sequence[str], orders: Sequence, budget: int, *,
                min_decay: float, stages: list, say: Callable[[str], None],
                shortlist_extra: int = 2) -> Selection:
    """Group-sparsity continuation over ``candidates`` down to a short list of at most
    ``budget + shortlist_extra`` DOFs (module docstring).

    Raises
    ------
    SolverError
        No stabilising start on all candidates, or the continuation did not bring the
        support down to ``budget`` groups.
    """
    from fsf_opt.optimise.nlp import design_output_feedback

    t0 = time.perf_counter()
    k = len(orders)
    screen = screening_problem(problem)
    active = list(candidates)
    cut = SCREEN_MODE_CUTOFF * float(problem.band[1])
    loop = balanced_loop(screen, group_channels(active, orders), max_frequency=cut)
    res = design_output_feedback(loop.A, loop.B, loop.C, **loop.kwargs(),
                                 solver_options=SELECT_IPOPT, min_decay=min_decay,
                                 raise_on_failure=False, max_homotopy_steps=10)
    stages.append(_stage("selection start (unpenalised, all candidates)", res))
    if not np.isfinite(res.J):
        raise SolverError(f"channel selection: no stabilising gain on all {len(active)} "
                          f"candidates ({res.status}: {res.message})")
    J_ref = res.J_lqr  # of the screening realisation
    F = np.array(res.F)
    say(f"nlp selection: start on {len(active)} DOFs ({loop.A.shape[0]} states, "
        f"{screen.sections} sections), J/J_lqr = {res.J / J_ref:.6f}")
    W_all = _scale_weights(loop, F, J_ref)
    W_of = {d: W_all[:, i * k:(i + 1) * k] for i, d in enumerate(active)}
    levels: list = []
    iterations = res.iterations
    weight = LAMBDA0
    goal = budget + shortlist_extra
    stall = 0
    for level in range(MAX_LEVELS):
        W = np.hstack([W_of[d] for d in active])
        groups = [np.arange(i * k, (i + 1) * k) for i in range(len(active))]
        pen = GroupPenalty(W, groups, weight, J_ref)
        res = design_output_feedback(loop.A, loop.B, loop.C, **loop.kwargs(), F0=F,
                                     penalty=pen, solver_options=SELECT_IPOPT,
                                     min_decay=min_decay, raise_on_failure=False,
                                     max_restarts=1)
        iterations += res.iterations
        stages.append(_stage(f"selection level {level} (lambda = {weight:.3g})", res))
        if np.isfinite(res.J):
            F = np.array(res.F)
        norms = pen.norms(F)
        rel = norms / max(norms.max(), 1e-300)
        entry = {"lambda": weight, "J_ratio": float(res.J / J_ref), "status": res.status,
                 "iterations": int(res.iterations), "wall_s": float(res.wall_s),
                 "norms": {d: float(v) for d, v in zip(active, norms, strict=True)}}
        # prune the groups below PRUNE_RTOL, or after a stall the weakest one
        order = [int(i) for i in np.argsort(rel)]
        drop = [i for i in order if rel[i] < PRUNE_RTOL]
        forced = False
        if not drop and stall + 1 >= STALL_LEVELS:
            drop, forced = order[:1], True
        pruned, active, loop, F = _prune(drop[:len(active) - goal], active, groups, loop, F,
                                         screen, orders, min_decay, cut)
        entry["pruned"] = pruned
        if forced and pruned:
            entry["note"] = "no group below the threshold for several levels: weakest dropped"
        stall = 0 if pruned else stall + 1
        levels.append(entry)
        say(f"nlp selection: level {level}, lambda = {weight:.3g}, {res.iterations} it, "
            f"J/J_lqr = {res.J / J_ref:.6f}, {len(active)} DOFs left ({', '.join(active)})")
        if len(active) <= goal:
            return Selection(dofs=tuple(active), levels=levels, iterations=iterations,
                             wall_s=time.perf_counter() - t0)
        weight *= LAMBDA_GROWTH
    raise SolverError(f"channel selection: {len(active)} DOFs still active after "
                      f"{MAX_LEVELS} continuation levels (short list {goal}); last lambda "
                      f"{weight / LAMBDA_GROWTH:.3g}")


def _prune(drop, active, groups, loop, F, screen, orders, min_decay, cut):
    """Drop the groups ``drop`` (weakest first) if the gain on the rest still stabilises
    the screening loop (modes above ``cut`` rad/s truncated); otherwise keep the strongest
    of them and try again.  Returns ``(pruned DOFs, active, loop, F)``."""
    from fsf_opt.realised.performance import evaluate_loop

    while drop:
        keep = [i for i in range(len(active)) if i not in drop]
        cols = np.concatenate([groups[i] for i in keep])
        new_active = [active[i] for i in keep]
        new_loop = balanced_loop(screen, group_channels(new_active, orders),
                                 max_frequency=cut)
        ev = evaluate_loop(new_loop.A, new_loop.B, new_loop.C, F[:, cols], new_loop.Q,
                       new_loop.R, new_loop.X0, gradient=False, decay=min_decay)
        if ev.stable:
            return [active[i] for i in drop], new_active, new_loop, F[:, cols]
        drop = drop[:-1]
    return [], active, loop, F


def _stage(name: str, res) -> dict:
    return {"stage": name, "status": res.status, "iterations": int(res.iterations),
            "wall_s": float(res.wall_s), "J": float(res.J), "ratio": float(res.ratio),
            "initialisation": res.initialisation}
