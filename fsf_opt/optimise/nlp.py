"""Optimal static output feedback by CasADi + IPOPT on the closed-loop index.

``design_output_feedback`` minimises ``J(F) = trace(P(F) X0)`` (see
:mod:`fsf_opt.realised.performance`) over the free entries of ``F`` in ``u = -F y``,
``y = C x``, for any LTI plant; the structure-specific code builds the realised
plant (:func:`fsf_opt.realised.realisation.realise_channels`) and calls it.

Formulation
-----------
- **Decision variables**: the free entries ``F[mask]``, each scaled by a
  dimensionally consistent magnitude (``sqrt(J0 / (2 m R_ii (C L0 C')_jj))`` at
  the initial gain), so that channels of very different size (``D^0`` against
  ``D^(3/2)``) are equally easy for the quasi-Newton method.
- **Objective and exact gradient**: ``J / J0`` and the adjoint-Lyapunov gradient
  ``dJ/dF = 2 (R F C L C' - B' P L C')``, both from one real Schur form of
  ``A_cl``, wrapped as a ``casadi.Callback`` whose ``get_jacobian`` returns a
  second callback; IPOPT uses a limited-memory (L-BFGS) Hessian.
- **Stability is enforced by the domain, never by a free ``P``**: the callback
  returns ``J = +inf`` whenever ``max Re eig(A_cl) >= -min_decay - rtol ||A_cl||``.
  IPOPT treats a non-finite objective as an evaluation error and cuts the step
  back, so every accepted iterate is stabilising.  For ``min_decay = 0`` this is
  enough because ``J`` itself is a barrier: ``J -> inf`` at the stability boundary
  whenever every closed-loop mode is excited by ``X0`` and seen by ``Q`` (true for
  ``Q, X0 > 0`` on the plant states, also for a plant augmented with stable
  channel filters started at rest, whose own modes cannot become unstable).
  If a mode is invisible to ``J``, IPOPT stalls at the domain edge and the call
  fails (never a false success); a small ``min_decay > 0`` then adds the barrier.
- **Decay rate** ``min_decay > 0``: a log barrier on the shifted system.  With
  ``A_d = A_cl + min_decay I`` and ``A_d' Pi + Pi A_d + I = 0`` the objective is
  ``J/J0 + mu log(trace(Pi)/trace(Pi0))``, finite iff ``A_d`` is Hurwitz and
  ``-> inf`` at its boundary; ``mu = 1e-2, 1e-4, 1e-6`` (continuation, each
  solve warm-started and solved to ``tol = max(tol, mu)``), so the last solve
  differs from the constrained optimum by ``O(1e-6)`` relative in ``J``.  (A
  smaller ``mu`` makes the barrier problem too ill-conditioned for L-BFGS when
  several modes sit on the decay line.)  ``Pi`` and its adjoint reuse the Schur
  form of ``A_cl``.  After every solve the closed-loop eigenvalues are
  recomputed and checked.
- **Initialisation**: ``F0`` if given and stabilising (with the decay); otherwise
  the best of ``F = 0`` and the least-squares projections of the LQR gains of
  ``A`` and (for a decay) of ``A + min_decay I`` on the measured outputs,
  weighted by the LQR closed-loop Gramian ``Sigma`` (``min ||(F C - K)
  Sigma^(1/2)||_F`` over the free entries), among those that stabilise; if none
  does, a shift homotopy: minimise ``J`` for the artificially damped plant
  ``A + min_decay I - theta I`` (prescribed degree of stability, Anderson and
  Moore), ``theta`` just large enough for the current gain, then lower
  ``theta`` halfway towards the smallest value the new gain allows and re-solve,
  until the gain stabilises ``A + min_decay I`` (at most ``max_homotopy_steps``
  steps; otherwise a failure with status ``No_Stabilising_Start``).  Static
  output-feedback stabilisation is NP-hard in general [4]_, so this is a
  heuristic, and a failure says so (:mod:`fsf_opt.optimise._nlp_start`).
- **Hooks** (used by :mod:`fsf_opt.optimise.design_search`): ``penalty(F) -> (value, dvalue/dF)``
  is added to ``J`` in the objective (e.g. a group-sparsity term; ``result.J``
  stays the bare index), and ``constraint`` adds smooth inequality constraints
  ``g(F) >= constraint.lower`` with exact Jacobian (``constraint(F) -> (g,
  dg/dF)``, shapes ``(size,)`` and ``(size, m, p)``), e.g. an ideal-loop stability
  margin.  Both act on the main solve only (not on the start homotopy); with a
  constraint only feasible iterates count as "best", and success also requires
  ``g(F) >= lower - constraint.tol`` at the returned gain.
- **Success** means IPOPT returned ``Solve_Succeeded`` or
  ``Solved_To_Acceptable_Level`` *and* the final gain passes the eigenvalue check
  with a finite ``J``.  Anything else is a failure: by default a
  :class:`SolverError` is raised whose ``result`` attribute holds the
  ``success=False`` result (best stabilising iterate, status, statistics); with
  ``raise_on_failure=False`` that result is returned instead.  A result with
  ``success=False`` is never a design.

References
----------
.. [1] W. S. Levine, M. Athans, IEEE TAC 15(1), 44-48, 1970 (optimal output feedback).
.. [2] A. Waechter, L. T. Biegler, "On the implementation of an interior-point
   filter line-search algorithm for large-scale nonlinear programming", Math.
   Program. 106, 25-57, 2006 (IPOPT; evaluation errors cut the step back).
.. [3] J. A. E. Andersson, J. Gillis, G. Horn, J. B. Rawlings, M. Diehl, "CasADi: a
   software framework for nonlinear optimization and optimal control", Math.
   Program. Comput. 11, 1-36, 2019.
.. [4] V. L. Syrmos, C. T. Abdallah, P. Dorato, K. Grigoriadis, "Static output
   feedback - a survey", Automatica 33(2), 125-137, 1997.
.. [5] B. D. O. Anderson, J. B. Moore, *Linear Optimal Control*, Prentice-Hall,
   1971, Sec. 5.4 (regulators with a prescribed degree of stability).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

from fsf_opt._errors import InputError, SolverError
from fsf_opt._validate import validate_plant
from fsf_opt.optimise._nlp_checks import (
    _check_hooks,
    _check_lqr,
    _check_mask,
    _check_start,
    _ipopt_options,
)
from fsf_opt.optimise._nlp_problem import NlpProblem
from fsf_opt.optimise._nlp_runner import SUCCESS_STATUSES, IpoptRunner
from fsf_opt.optimise._nlp_start import closed_loop_alpha, initial_gain
from fsf_opt.realised.lqr_cost import LqrCost, lqr_cost
from fsf_opt.realised.performance import STABILITY_RTOL, evaluate_loop

__all__ = ["SUCCESS_STATUSES", "OutputFeedbackResult", "design_output_feedback"]

_BARRIER_MUS = (1e-2, 1e-4, 1e-6)


@dataclass(frozen=True, kw_only=True)
class OutputFeedbackResult:
    """Outcome of :func:`design_output_feedback`.

    Attributes
    ----------
    F : ndarray, shape (m, p)
        The gain (``u = -F y``).  When ``success`` is False: the best stabilising
        iterate seen (or the initial gain), for diagnosis only, not a design.
    J, J_lqr, ratio : float
        Index of ``F``, full-state LQR bound, ``J / J_lqr``.
    status : str
        IPOPT ``return_status`` of the last solve (or ``"No_Stabilising_Start"``).
    success : bool
        Converged status and a stabilising ``F`` with finite ``J`` (module docstring).
    iterations : int
        IPOPT iterations over all solves (homotopy, barrier stages, restarts).
    wall_s : float
        Wall time of the whole call, seconds.
    n_restarts : int
        IPOPT re-solves after a restartable failure.
    message : str
        One-line human summary.
    max_real_eig : float
        ``max Re eig(A - B F C)``.
    min_decay : float
        Required decay rate (``max_real_eig <= -min_decay`` when ``success``).
    mask : ndarray of bool, shape (m, p)
        Free entries of ``F``.
    initialisation : str
        ``"F0"``, ``"zero"``, ``"lqr-projection"`` or ``"homotopy"``.
    J_init : float
        Index of the initial gain.
    """

    F: np.ndarray
    J: float
    J_lqr: float
    ratio: float
    status: str
    success: bool
    iterations: int
    wall_s: float
    n_restarts: int
    message: str
    max_real_eig: float
    min_decay: float
    mask: np.ndarray
    initialisation: str
    J_init: float

    def __post_init__(self) -> None:
        for name in ("F", "mask"):
            arr = np.array(getattr(self, name))
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        if self.success and (self.status not in SUCCESS_STATUSES or not np.isfinite(self.J)
                             or not self.max_real_eig < -self.min_decay):
            raise InputError(
                f"inconsistent OutputFeedbackResult: success with status {self.status!r}, "
                f"J = {self.J!r}, max_real_eig = {self.max_real_eig!r}")


def design_output_feedback(
    A: object, B: object, C: object, *, Q: object, R: object, X0: object,
    mask: object | None = None, F0: object | None = None, min_decay: float = 0.0,
    solver_options: Mapping[str, object] | None = None, max_restarts: int = 2,
    progress: Callable[[int, float], None] | None = None, raise_on_failure: bool = True,
    stability_rtol: float = STABILITY_RTOL, max_homotopy_steps: int = 40,
    penalty: Callable[[np.ndarray], tuple[float, np.ndarray]] | None = None,
    constraint: object | None = None, lqr: LqrCost | None = None,
) -> OutputFeedbackResult:
    """Minimise ``J(F) = trace(P X0)`` over stabilising ``F`` (``u = -F y``, ``y = C x``).

    Parameters
    ----------
    A : (n, n) array_like
    B : (n, m) array_like
    C : (p, n) array_like
    Q : (n, n) array_like
        State weight, symmetric PSD.
    R : (m, m) array_like or float
        Input weight, symmetric PD (a scalar means ``R * I``).
    X0 : (n, n) array_like
        Initial-state covariance, symmetric PSD.
    mask : (m, p) array_like of bool, optional
        True where ``F`` is free; the other entries are held at exactly 0
        (e.g. decentralised control).  Default: all free.
    F0 : (m, p) array_like, optional
        Initial gain (zero where ``mask`` is False); used if it stabilises with
        the required decay, otherwise the default initialisation is used and the
        message says so.
    min_decay : float
        Required decay rate, ``max Re eig(A - B F C) <= -min_decay`` (enforced by
        the log barrier of the module docstring).
    solver_options : mapping, optional
        IPOPT options (without the ``ipopt.`` prefix) overriding the defaults
        ``tol=1e-8, acceptable_tol=1e-6, max_iter=2000,
        hessian_approximation="limited-memory", print_level=0``.
    max_restarts : int
        Re-solves (from the best iterate, fresh L-BFGS memory) after IPOPT stops with
        ``Restoration_Failed``, ``Search_Direction_Becomes_Too_Small`` and the like.
        Iteration/time limits are not restarted.
    progress : callable, optional
        Called as ``progress(iteration, J)`` at every IPOPT iteration.  Default silent.
    raise_on_failure : bool
        Raise :class:`SolverError` on failure (default) or return the
        ``success=False`` result.
    stability_rtol : float
        Relative stability margin (:mod:`fsf_opt.realised.performance`).
    max_homotopy_steps : int
        Limit of the shift homotopy used when no stabilising start is at hand.
    penalty : callable, optional
        ``penalty(F) -> (value, dvalue/dF)``, added to ``J`` in the objective of the
        main solve (module docstring, "Hooks").
    constraint : object, optional
        Inequality constraints ``g(F) >= constraint.lower`` of the main solve:
        attributes ``size``, ``lower`` (and optionally ``tol``, default 1e-6),
        called as ``constraint(F) -> (g, dg/dF)`` (module docstring, "Hooks").
    lqr : LqrCost, optional
        The full-state LQR solution of this very ``(A, B, Q, R, X0)``
        (:func:`fsf_opt.realised.performance.lqr_cost`), when the caller has it: the
        CARE is then not solved again (for a realised loop see
        :func:`fsf_opt.realised.evaluate.loop_lqr`).  Only its shapes are checked.

    Returns
    -------
    OutputFeedbackResult

    Raises
    ------
    InputError
        Bad shapes, weights, mask (no free entry), ``F0`` violating the mask, or a
        negative ``min_decay``.
    SolverError
        No stabilising initial gain found, IPOPT did not converge, or the final gain
        fails the eigenvalue check (``exc.result`` holds the failed result), and when
        the LQR bound cannot be computed (``NotStabilisableError``).
    """
    t_start = time.perf_counter()
    A, B, C, Q, R, X0 = validate_plant(A, B, C, Q, R, X0)
    m, p = B.shape[1], C.shape[0]
    mask_arr = _check_mask(mask, m, p)
    min_decay = _check_hooks(min_decay, max_restarts, stability_rtol, progress, penalty,
                             constraint)
    ipopt_opts = _ipopt_options(solver_options)
    F0_arr = None if F0 is None else _check_start(F0, mask_arr)

    if lqr is None:
        lqr = lqr_cost(A, B, Q, R, X0, stability_rtol=stability_rtol)
    else:
        _check_lqr(lqr, A.shape[0], m)
    if not lqr.J > 0:
        raise InputError(f"the LQR bound is J_lqr = {lqr.J:.3e}: `Q` or `X0` is zero, so "
                         "there is nothing to optimise")
    runner = IpoptRunner(ipopt_opts, progress, int(max_restarts))

    def stabilising(F):
        a, nrm = closed_loop_alpha(A, B, C, F)
        return a < -min_decay - stability_rtol * nrm

    notes: list[str] = []
    F_init, init, F_ls = initial_gain(A, B, C, Q, R, X0, lqr, mask_arr, F0_arr, min_decay,
                                      stability_rtol, stabilising, runner,
                                      max_homotopy_steps, notes)
    common = {"J_lqr": lqr.J, "min_decay": min_decay, "mask": mask_arr}
    if F_init is None:
        result = _no_start_result(A, B, C, F_ls, notes, runner, time.perf_counter() - t_start,
                                  **common)
        return _fail(result, raise_on_failure)

    # ---- main solve
    rows, cols = np.nonzero(mask_arr)
    problem = NlpProblem(A, B, C, Q, R, X0, rows, cols, decay=min_decay, rtol=stability_rtol,
                         F_ref=F_init, penalty=penalty, constraint=constraint)
    if constraint is not None:  # the hook's constraints are scaled to O(1) by the caller
        for key, val in (("constr_viol_tol", 1e-8), ("acceptable_constr_viol_tol", 1e-6)):
            runner.ipopt_opts.setdefault(key, val)
    mus = (0.0,) if min_decay == 0 else _BARRIER_MUS
    z, status = runner.solve(problem, problem.z_of(F_init), mus)
    result = _final_result(problem, problem.gain(z), status, runner, init, notes,
                           time.perf_counter() - t_start, **common)
    return result if result.success else _fail(result, raise_on_failure)


def _no_start_result(A, B, C, F_ls, notes, runner, wall, *, J_lqr, min_decay,
                     mask) -> OutputFeedbackResult:
    goal = ("stabilise the plant" if min_decay == 0
            else f"reach max Re eig <= -{min_decay:g}")
    a = closed_loop_alpha(A, B, C, F_ls)[0]
    msg = ("no stabilising initial gain found (LQR projection max Re eig "
           f"{a:.3e}; shift homotopy failed: {'; '.join(notes)}); static output feedback "
           f"from these outputs may not be able to {goal}")
    return OutputFeedbackResult(
        F=F_ls, J=np.inf, J_lqr=J_lqr, ratio=np.inf, status="No_Stabilising_Start",
        success=False, iterations=runner.iterations, wall_s=wall,
        n_restarts=runner.n_restarts, message=msg, max_real_eig=a, min_decay=min_decay,
        mask=mask, initialisation="none", J_init=np.inf)


def _final_result(problem: NlpProblem, F, status, runner, init, notes, wall, *, J_lqr,
                  min_decay, mask) -> OutputFeedbackResult:
    """The result of the main solve: success only with a converged status, a gain that
    passes the eigenvalue check with finite ``J``, and a satisfied constraint hook."""
    A, B, C, Q, R, X0 = problem.A, problem.B, problem.C, problem.Q, problem.R, problem.X0
    rtol = problem.rtol
    ev = evaluate_loop(A, B, C, F, Q, R, X0, gradient=False, rtol=rtol, decay=min_decay)
    a = ev.alpha
    ok_status = status in SUCCESS_STATUSES
    ok_loop = ev.stable and np.isfinite(ev.J)
    ok_con = problem.feasible(problem.z_of(F))
    J = ev.J if ok_loop else evaluate_loop(A, B, C, F, Q, R, X0, gradient=False, rtol=rtol).J
    success = ok_status and ok_loop and ok_con
    ratio = J / J_lqr if J_lqr > 0 else np.inf
    head = f"IPOPT {status} after {runner.iterations} iterations from {init}"
    if notes:
        head += f" ({'; '.join(notes)})"
    if success:
        msg = f"{head}: J = {J:.10g}, J/J_lqr = {ratio:.8f}, max Re eig = {a:.3e}"
    elif not ok_loop:
        msg = (f"{head}: final gain fails the eigenvalue check (max Re eig {a:.3e}, required "
               f"< -{min_decay:g}); not a design")
    elif not ok_con:
        msg = f"{head}: final gain violates the constraint hook; not a design"
    else:
        msg = (f"{head}: not converged, not a design (best stabilising iterate J = {J:.6g}, "
               f"J/J_lqr = {ratio:.6g})")
    return OutputFeedbackResult(
        F=F, J=J, J_lqr=J_lqr, ratio=ratio, status=status, success=success,
        iterations=runner.iterations, wall_s=wall, n_restarts=runner.n_restarts, message=msg,
        max_real_eig=a, min_decay=min_decay, mask=mask, initialisation=init,
        J_init=problem.J0)


def _fail(result: OutputFeedbackResult, raise_on_failure: bool) -> OutputFeedbackResult:
    if not raise_on_failure:
        return result
    err = SolverError(f"output-feedback design failed: {result.message}")
    err.result = result  # type: ignore[attr-defined]
    raise err
