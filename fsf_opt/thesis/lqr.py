"""Second-order state space and the linear quadratic regulator (thesis Eq 1-8, 51-54).

``x = [w; w']``, ``x' = A x + B u`` with
``A = [[0, I], [-M^-1 K, -M^-1 C]]`` and ``B = [[0], [M^-1 D]]`` (thesis Eq 53-54,
82-83).  The LQR gain ``G = R^-1 B^T S`` solves the CARE (thesis Eq 5-6).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fsf_opt._errors import InputError, NotStabilisableError
from fsf_opt._validate import (
    as_matrix,
    check_positive_definite,
    check_positive_semidefinite,
    check_square,
    check_symmetric,
)


def state_space(M: np.ndarray, K: np.ndarray, D: np.ndarray,
                C: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``(A, B)`` of ``M w'' + C w' + K w = D u`` with ``x = [w; w']`` (thesis Eq 53-54)."""
    M = as_matrix(M, "M")
    N = check_square(M, "M")
    K = as_matrix(K, "K", shape=(N, N))
    D = as_matrix(D, "D")
    if D.shape[0] != N:
        raise InputError(f"`D` must have {N} rows; got shape {D.shape}")
    C = np.zeros((N, N)) if C is None else as_matrix(C, "C", shape=(N, N))
    Minv = np.linalg.solve(M, np.eye(N))
    A = np.block([[np.zeros((N, N)), np.eye(N)], [-Minv @ K, -Minv @ C]])
    B = np.vstack([np.zeros((N, D.shape[1])), Minv @ D])
    return A, B


@dataclass(frozen=True, kw_only=True)
class LqrResult:
    """LQR solution: gain ``G`` (``u = -G x``), Riccati solution ``S``, closed-loop poles."""

    G: np.ndarray
    S: np.ndarray
    poles: np.ndarray


#: Relative CARE residual at which :func:`care_newton` stops (converged to rounding).
RESIDUAL_TOL = 1e-14


def care_newton(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray, G0: np.ndarray,
                *, tol: float = 1e-12, max_iter: int = 60) -> np.ndarray:
    """Stabilising CARE solution by Newton-Kleinman iteration from a stabilising ``G0``.

    ``(A - B G_k)' S_k + S_k (A - B G_k) + Q + G_k' R G_k = 0``,
    ``G_{k+1} = R^-1 B' S_k`` (Kleinman 1968): monotone, quadratically convergent,
    one Lyapunov solve per step (a real Schur form and the blocked Bartels-Stewart
    solver of :mod:`fsf_opt.realised.performance`, ``O(n^3)`` with level-3 BLAS).
    Used when the Schur-method CARE solver cannot reorder the Hamiltonian pencil, as
    for FE models whose frequencies span five decades (a 50-element beam: 12 to 1.8e6
    rad/s), and first for large plants (:data:`LARGE_CARE`), where the ``2n x 2n``
    QZ of the Schur method costs some 30 Lyapunov solves (700 states: 22 s).

    The iteration stops when the step ``||S_k - S_k-1||`` is below ``tol`` relative, or
    when the relative CARE residual (:func:`care_residual`) is below
    :data:`RESIDUAL_TOL`: on FE models with modes to 1e7 rad/s the step stagnates at
    rounding noise (1e-10 relative) after two steps from the modal start
    (:func:`modal_start`) while the residual is already 1e-16.

    Raises
    ------
    NotStabilisableError
        If ``A - B G0`` is not Hurwitz or the iteration does not converge.
    """
    from fsf_opt._linalg import lyap_from_schur as _lyap
    from fsf_opt._linalg import real_schur as _schur

    G = np.asarray(G0, dtype=float)
    S_old = None
    for k in range(max_iter):
        T, U = _schur(A - B @ G)
        if k == 0 and np.max(np.diag(T)) >= 0:
            raise NotStabilisableError("Newton-Kleinman CARE needs a stabilising initial gain")
        S = _lyap(T, U, Q + G.T @ R @ G, adjoint=True)
        G = np.linalg.solve(R, B.T @ S)
        if S_old is not None and np.linalg.norm(S - S_old) <= tol * np.linalg.norm(S):
            return S
        if k >= 1 and care_residual(A, B, Q, R, 0.5 * (S + S.T)) <= RESIDUAL_TOL:
            return S  # converged to rounding: the step size is noise from here on
        S_old = S
    raise NotStabilisableError("Newton-Kleinman CARE iteration did not converge in "
                               f"{max_iter} steps")


#: From this many states on, :func:`solve_care` tries Newton-Kleinman before the Schur
#: method (when a stabilising start is given).
LARGE_CARE = 200


def care_residual(A, B, Q, R, S) -> float:
    """Relative CARE residual ``||A'S + SA - SBR^-1B'S + Q|| / (2||A|| ||S|| + ||Q|| +
    ||SBR^-1B'S||)`` (Frobenius norms)."""
    SB = S @ B
    quad = SB @ np.linalg.solve(R, SB.T)
    res = A.T @ S + S @ A - quad + Q
    den = 2 * np.linalg.norm(A) * np.linalg.norm(S) + np.linalg.norm(Q) + np.linalg.norm(quad)
    return float(np.linalg.norm(res) / den) if den > 0 else 0.0


_CARE_CACHE: dict[bytes, np.ndarray] = {}
#: CARE solutions kept (:func:`solve_care`); only up to :data:`CARE_CACHE_STATES` states.
_CARE_CACHE_SIZE = 4
CARE_CACHE_STATES = 2000


def solve_care(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray,
               G0: np.ndarray | None = None) -> np.ndarray:
    """Stabilising CARE solution (symmetrised): Schur method, then Newton-Kleinman from
    ``G0`` if the Schur method fails and ``G0`` is given (:func:`care_newton`).  From
    :data:`LARGE_CARE` states on, with ``G0``, Newton-Kleinman is tried first and kept
    if its relative residual (:func:`care_residual`) is at most ``1e-12``.

    A solution is remembered by a digest of ``(A, B, Q, R)`` (:func:`fsf_opt._linalg.digest`; up to
    :data:`CARE_CACHE_STATES` states), so that the same CARE posed twice (the thesis
    LQR and the realised plant's ``J_lqr`` of an elastic structure) is solved once.

    Raises
    ------
    NotStabilisableError
        When neither succeeds.
    """
    from fsf_opt._linalg import digest

    key = digest(A, B, Q, R) if A.shape[0] <= CARE_CACHE_STATES else None
    if key is not None and key in _CARE_CACHE:
        return _CARE_CACHE[key].copy()
    S = _solve_care(A, B, Q, R, G0)
    if key is not None:
        if len(_CARE_CACHE) >= _CARE_CACHE_SIZE:
            _CARE_CACHE.clear()
        _CARE_CACHE[key] = S.copy()
    return S


def _solve_care(A, B, Q, R, G0) -> np.ndarray:
    """:func:`solve_care` without the cache."""
    from scipy.linalg import solve_continuous_are

    S_nk = None
    if G0 is not None and A.shape[0] >= LARGE_CARE:
        try:
            S_nk = care_newton(A, B, Q, R, G0)
        except NotStabilisableError:
            pass
        else:
            S_nk = 0.5 * (S_nk + S_nk.T)
            if care_residual(A, B, Q, R, S_nk) <= 1e-12:
                return S_nk
    try:
        S = solve_continuous_are(A, B, Q, R)
    except (np.linalg.LinAlgError, ValueError) as exc:
        if G0 is None:
            raise NotStabilisableError(
                f"LQR failed: the CARE has no stabilising solution ({exc}); check that every "
                "unstable or undamped mode is reached by an actuator and weighted in Q"
            ) from None
        S = care_newton(A, B, Q, R, G0) if S_nk is None else S_nk  # not twice
    return 0.5 * (S + S.T)


def lqr(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray, *,
        G0: np.ndarray | None = None) -> LqrResult:
    """Solve the CARE ``A^T S + S A - S B R^-1 B^T S + Q = 0`` and ``G = R^-1 B^T S``.

    ``G0``, a stabilising gain, enables the Newton-Kleinman fallback
    (:func:`care_newton`) when the Schur-method solver fails.

    Raises
    ------
    InputError
        Wrong shapes, ``Q`` not symmetric PSD or ``R`` not symmetric PD.
    NotStabilisableError
        When the CARE has no stabilising solution (``(A, B)`` not stabilisable or
        ``(Q, A)`` not detectable on the imaginary axis).
    """

    A = as_matrix(A, "A")
    n = check_square(A, "A")
    B = as_matrix(B, "B")
    if B.shape[0] != n:
        raise InputError(f"Incompatible dimensions of B matrix; expected ({n}, m) but found "
                         f"{B.shape}")
    m = B.shape[1]
    Q = check_symmetric(as_matrix(Q, "Q", shape=(n, n)), "Q", rtol=1e-8)
    check_positive_semidefinite(Q, "Q")
    R = check_symmetric(as_matrix(R, "R", shape=(m, m)), "R", rtol=1e-8)
    check_positive_definite(R, "R")
    S = solve_care(A, B, Q, R, G0)
    G = np.linalg.solve(R, B.T @ S)
    poles = np.linalg.eigvals(A - B @ G)
    scale = max(1.0, float(np.linalg.norm(A, 2)))
    if not np.all(np.isfinite(S)) or np.max(poles.real) >= -1e-13 * scale:
        raise NotStabilisableError(
            f"LQR failed: closed-loop pole with Re = {np.max(poles.real):.3e} >= 0; the pair "
            "(A, B) is not stabilisable or (Q, A) not detectable"
        )
    return LqrResult(G=G, S=S, poles=poles)


def collocated_rate_gain(B_xi: np.ndarray, N: int) -> np.ndarray:
    """Collocated rate feedback ``u = -c B_v' q'`` in modal coordinates: stabilising for a
    structure whose every mode the actuators reach (the Newton-Kleinman start)."""
    Bv = B_xi[N:2 * N]
    G0 = np.zeros((B_xi.shape[1], B_xi.shape[0]))
    G0[:, N:2 * N] = Bv.T / max(float(np.linalg.norm(Bv, 2)) ** 2, 1e-300)
    return G0


#: Modes of the modal warm start of Newton-Kleinman (:func:`modal_start`).
START_MODES = 64


def modal_start(A_xi: np.ndarray, B_xi: np.ndarray, Q: np.ndarray, R: np.ndarray, N: int,
                modes: int = START_MODES) -> np.ndarray | None:
    """A near-optimal Newton-Kleinman start for a large modal plant: the LQR gain of the
    ``modes`` lowest-frequency modes alone (Schur-method CARE on ``2 modes`` states) and
    zero on every other state, or ``None`` when the plant is too small for it or that
    CARE fails.  For a block-diagonal damped modal plant ``A - B G0`` is block
    triangular with the retained LQR loop and the open-loop remaining modes on its
    diagonal, hence stabilising; :func:`care_newton` checks that in any case.  Started
    there, Newton-Kleinman needs a few steps instead of dozens from ``G0 = 0`` (a
    200-element beam: ordqz 90 s)."""
    from scipy.linalg import solve_continuous_are

    if N <= modes or A_xi.shape[0] < LARGE_CARE:
        return None
    freqs = np.abs(np.diag(A_xi[:N, N:2 * N]))
    keep = np.sort(np.argsort(freqs, kind="stable")[:modes])
    keep = np.concatenate([keep, N + keep])
    ix = np.ix_(keep, keep)
    try:
        S_r = solve_continuous_are(A_xi[ix], B_xi[keep], Q[ix], R)
    except (np.linalg.LinAlgError, ValueError):
        return None
    G0 = np.zeros((B_xi.shape[1], A_xi.shape[0]))
    G0[:, keep] = np.linalg.solve(R, B_xi[keep].T @ S_r)
    return G0 if np.all(np.isfinite(G0)) else None


def newton_start(A_xi: np.ndarray, B_xi: np.ndarray, N: int, *, Q: np.ndarray | None = None,
                 R: np.ndarray | None = None) -> np.ndarray | None:
    """A stabilising start for Newton-Kleinman: with ``Q``, ``R`` the modal warm start
    (:func:`modal_start`) when it stabilises, else zero if the plant is already stable
    (inherent damping), else collocated rate feedback; ``None`` if none is."""
    starts = [np.zeros((B_xi.shape[1], A_xi.shape[0])), collocated_rate_gain(B_xi, N)]
    if Q is not None and R is not None:
        G_m = modal_start(A_xi, B_xi, Q, np.atleast_2d(R), N)
        if G_m is not None:
            starts.insert(0, G_m)
    for G0 in starts:
        if np.max(np.linalg.eigvals(A_xi - B_xi @ G0).real) < 0:
            return G0
    return None
