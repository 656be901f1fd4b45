"""The full-state LQR bound ``J_lqr = trace(S X0)`` with a computed error bound.

``J_lqr`` is a lower bound for the index of every causal controller of the same plant,
so ``J / J_lqr >= 1`` is the figure of merit (docs/conventions.md).  It is evaluated as
the index of the computed LQR gain on the balanced closed loop
(:mod:`fsf_opt.realised.lyapunov`), with the second-order gap to the true ``trace(S X0)``
estimated from the CARE residual.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fsf_opt._errors import InputError, NotStabilisableError
from fsf_opt._validate import check_gain as _gain
from fsf_opt._validate import validate_plant
from fsf_opt.realised.lyapunov import SchurFactor, residual, schur_factor, trace_index
from fsf_opt.realised.performance import INDEX_RTOL, STABILITY_RTOL, _check_index, _spectrum_test

__all__ = ["LqrCost", "lqr_cost", "lqr_from_solution"]


@dataclass(frozen=True, kw_only=True)
class LqrCost:
    """Full-state LQR bound ``J_lqr = trace(S X0)`` (evaluated as the index of the
    computed gain on the balanced LQR loop, with an error bound).

    Attributes
    ----------
    J : float
    S : ndarray
        Stabilising solution of ``A'S + SA - SBR^-1B'S + Q = 0``.
    K : ndarray
        LQR gain ``R^-1 B' S`` (``u = -K x``).
    max_real_eig : float
        ``max Re eig(A - B K)``.
    residual : float
        Relative CARE residual.
    J_error : float
        Computed bound on ``|J_lqr,true - J|`` (:func:`_lqr_index`).
    bracket : dict, optional
        For a large modal plant (:mod:`fsf_opt.realised.lqr_modal`): the rigorous bracket
        ``J_low <= J_lqr <= J_up`` (``J = J_low``, ``J_error = J_up - J_low``), its
        retained modes and rounds; ``None`` when ``S`` is the full CARE solution.
    """

    J: float
    S: np.ndarray
    K: np.ndarray
    max_real_eig: float
    residual: float
    J_error: float = np.nan
    bracket: dict | None = None


def lqr_cost(A: object, B: object, Q: object, R: object, X0: object, *,
             stability_rtol: float = STABILITY_RTOL, G0: object | None = None) -> LqrCost:
    """Full-state LQR bound ``J_lqr = trace(S X0)`` (docs/conventions.md, "performance index").

    Parameters
    ----------
    A, B, Q, R, X0
        As in :func:`closed_loop_cost`.
    stability_rtol : float
        Margin the LQR loop ``A - B K`` must pass.
    G0 : (m, n) array_like, optional
        A stabilising gain: enables the Newton-Kleinman fallback
        (:func:`fsf_opt.thesis.lqr.care_newton`) when the Schur-method CARE solver fails.

    Returns
    -------
    LqrCost

    Raises
    ------
    InputError
        Bad shapes or weights.
    NotStabilisableError
        (a :class:`SolverError`) when the CARE has no stabilising solution, e.g.
        ``(A, B)`` not stabilisable or an undamped mode not weighted by ``Q``, or when
        the LQR loop fails the stability margin.
    SolverError
        ``J_lqr`` could not be computed to :data:`INDEX_RTOL` (its bound).

    References
    ----------
    scipy.linalg.solve_continuous_are (Arnold and Laub 1984).
    """
    A, B, _, Q, R, X0 = validate_plant(A, B, None, Q, R, X0)
    from fsf_opt.thesis.lqr import solve_care

    S = solve_care(A, B, Q, R, None if G0 is None else _gain(G0, B.shape[1], A.shape[0]))
    return _from_solution(A, B, Q, R, X0, S, stability_rtol)


def lqr_from_solution(A: object, B: object, Q: object, R: object, X0: object, S: object, *,
                      stability_rtol: float = STABILITY_RTOL) -> LqrCost:
    """:func:`lqr_cost` from a given candidate CARE solution ``S`` (no CARE is solved).

    Everything :func:`lqr_cost` does after its CARE solve is done with ``S``: the gain,
    the stability margin of its loop, the index of the gain and the error bound from the
    CARE residual of ``S``, and the tolerance :data:`INDEX_RTOL` on that bound.  So the
    result is the same as :func:`lqr_cost`'s when ``S`` is the solution it computes, and
    any other ``S`` either gives ``J_lqr`` within its computed bound or raises: this is how
    a stored ``S`` is checked (:mod:`fsf_opt.realised.lqr_store`).  The cost is one real
    Schur form of ``A - B K`` and a few Lyapunov and matrix products (no Riccati solve).

    Raises
    ------
    InputError
        Bad shapes or weights, or ``S`` not a finite symmetric ``n x n`` array.
    NotStabilisableError, SolverError
        As :func:`lqr_cost`: ``S`` does not give a stabilising gain, or its residual is
        too large for ``J_lqr`` to meet :data:`INDEX_RTOL`.
    """
    A, B, _, Q, R, X0 = validate_plant(A, B, None, Q, R, X0)
    S = np.asarray(S)
    if S.dtype != np.float64 or S.shape != A.shape or not np.all(np.isfinite(S)) \
            or not np.array_equal(S, S.T):
        raise InputError("`S` must be a finite symmetric float64 array of the shape of `A`")
    return _from_solution(A, B, Q, R, X0, S, stability_rtol)


def _from_solution(A, B, Q, R, X0, S, stability_rtol) -> LqrCost:
    """:func:`lqr_cost` after the CARE solve (validated arguments)."""
    if not np.all(np.isfinite(S)):
        raise NotStabilisableError("LQR failed: the CARE solution is not finite")
    K = np.linalg.solve(R, B.T @ S)
    fac = schur_factor(A - B @ K)
    stable, alpha, _ = _spectrum_test(fac, stability_rtol, 0.0)
    if not stable:
        raise NotStabilisableError(
            f"LQR failed: closed-loop max Re eig = {alpha:.3e} does not pass the stability "
            f"margin ({stability_rtol:g} relative); (A, B) is not stabilisable or (Q, A) not "
            "detectable"
        )
    res = A.T @ S + S @ A - S @ B @ K + Q
    denom = 2 * np.linalg.norm(A) * np.linalg.norm(S) + np.linalg.norm(S @ B @ K) + \
        np.linalg.norm(Q)
    J, J_error = _lqr_index(fac, B, S, K, Q, R, X0)
    _check_index(J, J_error, INDEX_RTOL, "J_lqr")
    return LqrCost(J=J, S=S, K=K, max_real_eig=alpha,
                   residual=float(np.linalg.norm(res) / denom) if denom > 0 else 0.0,
                   J_error=J_error)


def _lqr_index(fac: SchurFactor, B: np.ndarray, S: np.ndarray, K: np.ndarray, Q: np.ndarray,
               R: np.ndarray, X0: np.ndarray) -> tuple[float, float]:
    """``J_lqr`` and a bound on its error from the computed CARE solution ``S``.

    The cost of the computed gain, ``J(K) = trace(P_K X0)`` on the loop ``A - B K``, is
    an upper bound on ``J_lqr`` and is evaluated with its own bound
    (:func:`fsf_opt.realised.lyapunov.trace_index`).  The gap is second order in the CARE error
    ``E = S_true - S``: ``J(K) - J_lqr = trace(E G E Y)`` with ``G = B R^-1 B'`` and
    ``||E||_2 <= 2 h ||R_S||_2`` (``R_S`` the CARE residual, ``h`` the Lyapunov operator
    bound of the LQR loop; the factor 2 covers the quadratic term for a small residual).
    Everything is formed on the balanced loop.
    """
    d = fac.d
    Kb, Bb = K * d[None, :], B / d[:, None]
    Wb = fac.to_balanced(Q, weight=True) + Kb.T @ R @ Kb
    X0b = fac.to_balanced(X0, weight=False)
    idx = trace_index(fac, Wb, X0b, rtol=INDEX_RTOL)
    Sb = fac.to_balanced(S, weight=True)
    Qb = fac.to_balanced(Q, weight=True)
    G = Bb @ np.linalg.solve(R, Bb.T)
    # CARE residual in closed-loop form, A_K'S + S A_K + S G S + Q (A_K = A - G S)
    R_S, dR = residual(fac.A, Sb, Qb + Sb @ G @ Sb, adjoint=True)
    n = fac.A.shape[0]
    dR = dR + 1.01 * (n + 2) * np.finfo(float).eps * (np.abs(Sb) @ np.abs(G) @ np.abs(Sb))
    e = 2.0 * idx.h * float(np.linalg.norm(R_S) + np.linalg.norm(dR))
    gap = e * e * float(np.linalg.norm(G, 2)) * abs(float(np.trace(idx.Y)))
    return idx.J - 0.5 * gap, idx.error + 0.5 * gap
