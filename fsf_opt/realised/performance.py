"""Closed-loop performance index, its gradient, and the full-state LQR bound.

For the LTI plant ``x' = A x + B u``, ``y = C x`` under static output feedback
``u = -F y`` the closed loop is ``A_cl = A - B F C`` and the index of DESIGN.md
("performance index")::

    J(F) = E int_0^inf (x'Qx + u'Ru) dt,   x(0) ~ (0, X0),
         = trace(P X0),   A_cl' P + P A_cl + Q + C'F'RFC = 0,

finite only for a Hurwitz ``A_cl``.  The full-state LQR gives
``J_lqr = trace(S X0) <= J(F)`` for every ``F`` (``S`` the stabilising CARE
solution), so ``J / J_lqr >= 1`` is the figure of merit.

Gradient (adjoint Lyapunov equation).  With ``L`` the closed-loop Gramian,
``A_cl L + L A_cl' + X0 = 0``, perturbing the Lyapunov equation for ``P`` and
using ``trace(dP X0) = -trace((A_cl' dP + dP A_cl) L)`` gives::

    dJ = trace((dA_cl' P + P dA_cl + dW) L),   dA_cl = -B dF C,
    dJ/dF = 2 (R F C L C' - B' P L C')

(Levine and Athans 1970 [1]_; Moerder and Calise 1985 [2]_).  Both Lyapunov
equations share one real Schur form of ``A_cl`` (Bartels-Stewart [3]_): one
``O(n^3)`` decomposition, then two quasi-triangular Sylvester solves.

Stability is judged with a scale-aware margin: ``A_cl`` counts as Hurwitz only if
``max Re eig(A_cl) < -stability_rtol * rho(A_cl)`` with ``rho`` the spectral radius
(default ``1e-10``; :func:`spectral_radius_from_schur` says why not ``||A_cl||_F``).  A loop
with ``max Re = -1e-12`` on a structure with ``rho ~ 1e4`` is reported unstable,
with ``J = inf``; the ABE LQR loop (``max Re = -0.74``, ``rho = 8e4``, minimum
damping ratio 9e-6) passes.

References
----------
.. [1] W. S. Levine, M. Athans, "On the determination of the optimal constant
   output feedback gains for linear multivariable systems", IEEE TAC 15(1), 44-48,
   1970.
.. [2] D. D. Moerder, A. J. Calise, "Convergence of a numerical algorithm for
   calculating optimal output feedback gains", IEEE TAC 30(9), 900-903, 1985.
.. [3] R. H. Bartels, G. W. Stewart, "Solution of the matrix equation AX + XB = C",
   Comm. ACM 15(9), 820-826, 1972.
.. [4] G. Hewer, C. Kenney, "The sensitivity of the stable Lyapunov equation",
   SIAM J. Control Optim. 26(2), 321-344, 1988.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from fsf_opt._errors import InputError, NotStabilisableError, SolverError
from fsf_opt._validate import (
    as_matrix,
    check_positive_definite,
    check_positive_semidefinite,
    check_square,
    check_symmetric,
)

__all__ = [
    "STABILITY_RTOL",
    "ClosedLoopCost",
    "LqrCost",
    "closed_loop_cost",
    "lqr_cost",
    "max_real_eig",
]

STABILITY_RTOL = 1e-10
"""Default relative stability margin: Hurwitz iff ``max Re eig < -rtol * rho(A)``."""


# --------------------------------------------------------------------------- validation
def _weight(value: object, name: str, size: int, *, definite: bool) -> np.ndarray:
    if np.ndim(value) == 0:
        try:
            value = float(value) * np.eye(size)  # type: ignore[arg-type]
        except (TypeError, ValueError):
            raise InputError(f"`{name}` must be a number or a matrix; got {value!r}") from None
    arr = as_matrix(value, name, shape=(size, size))
    arr = check_symmetric(arr, name, rtol=1e-8)
    if definite:
        check_positive_definite(arr, name)
    else:
        check_positive_semidefinite(arr, name)
    return arr


def validate_plant(A: object, B: object, C: object | None, Q: object, R: object,
                   X0: object) -> tuple[np.ndarray, ...]:
    """Validated float64 ``(A, B, C, Q, R, X0)``; ``C = None`` means ``C = I``.

    ``R`` may be a scalar (meaning ``R * I``).  Shape messages follow
    python-control: "expected (n, n) but found (k, l)".

    Raises
    ------
    InputError
        Non-finite entries, wrong shapes, ``Q`` or ``X0`` not symmetric PSD, ``R``
        not symmetric PD.
    """
    A = as_matrix(A, "A")
    n = check_square(A, "A")
    if n == 0:
        raise InputError("`A` must have at least one state; got shape (0, 0)")
    B = as_matrix(B, "B")
    if B.shape[0] != n or B.shape[1] == 0:
        raise InputError(f"Incompatible dimensions of `B`; expected ({n}, m) with m >= 1 but "
                         f"found {B.shape}")
    m = B.shape[1]
    C = np.eye(n) if C is None else as_matrix(C, "C")
    if C.shape[1] != n or C.shape[0] == 0:
        raise InputError(f"Incompatible dimensions of `C`; expected (p, {n}) with p >= 1 but "
                         f"found {C.shape}")
    Q = _weight(Q, "Q", n, definite=False)
    R = _weight(R, "R", m, definite=True)
    X0 = _weight(X0, "X0", n, definite=False)
    return A, B, C, Q, R, X0


def _gain(F: object, m: int, p: int, name: str = "F") -> np.ndarray:
    if np.ndim(F) == 0 and m == p == 1:
        F = [[F]]
    return as_matrix(F, name, shape=(m, p))


# --------------------------------------------------------------------------- kernels
def _schur(A: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Real Schur form ``A = U T U'`` (standardised: the eigenvalues' real parts are
    exactly ``diag(T)``, LAPACK dgees)."""
    T, U = sla.schur(A, output="real")
    return T, U


def _lyap(T: np.ndarray, U: np.ndarray, W: np.ndarray, *, adjoint: bool) -> np.ndarray:
    """Solve ``A' X + X A + W = 0`` (``adjoint``) or ``A X + X A' + W = 0`` from the
    Schur form of ``A``; returns the symmetrised solution."""
    from fsf_opt.realised._trsyl import trsyl  # drop-in for dtrsyl, blocked (level-3 BLAS)

    Wt = U.T @ W @ U
    if adjoint:
        Xt, scale, info = trsyl(T, T, -Wt, trana="T", tranb="N")
    else:
        Xt, scale, info = trsyl(T, T, -Wt, trana="N", tranb="T")
    if info < 0:  # pragma: no cover - argument error inside LAPACK
        raise SolverError(f"dtrsyl failed with info = {info}")
    X = U @ (Xt / scale) @ U.T
    return 0.5 * (X + X.T)


def spectral_radius_from_schur(T: np.ndarray) -> float:
    """``max |eig|`` read off a real Schur form (a 2x2 block holds a complex pair with
    ``|lambda|^2 = det(block)``): the scale of the stability margin.

    Similarity-invariant, unlike ``||A||_F``: for an FE model in ``x = [w; w']``
    ``||A||_F ~ omega_max^2`` whereas the eigenvalues are of size ``omega_max``, so a
    Frobenius-scaled margin would call the lightly damped high modes of a perfectly
    good LQR loop unstable.
    """
    mags = np.abs(np.diag(T)).astype(float)
    for i in np.flatnonzero(np.diag(T, -1) != 0):
        det = T[i, i] * T[i + 1, i + 1] - T[i, i + 1] * T[i + 1, i]
        mags[i] = mags[i + 1] = np.sqrt(abs(det))
    return float(mags.max()) if mags.size else 0.0


def max_real_eig(A: object) -> float:
    """Spectral abscissa ``max Re eig(A)`` (from the real Schur form)."""
    A = as_matrix(A, "A")
    check_square(A, "A")
    return float(np.max(np.diag(_schur(A)[0])))


@dataclass(frozen=True)
class _Evaluation:
    J: float
    alpha: float
    stable: bool
    gradient: np.ndarray | None = None
    P: np.ndarray | None = None
    L: np.ndarray | None = None
    barrier: float | None = None
    barrier_gradient: np.ndarray | None = None
    A_cl: np.ndarray | None = None
    T: np.ndarray | None = None
    U: np.ndarray | None = None


def _evaluate(A: np.ndarray, B: np.ndarray, C: np.ndarray, F: np.ndarray, Q: np.ndarray,
              R: np.ndarray, X0: np.ndarray, *, gradient: bool,
              rtol: float = STABILITY_RTOL, decay: float = 0.0,
              barrier: bool = False) -> _Evaluation:
    """Unvalidated core shared with :mod:`fsf_opt.optimise.nlp`.

    ``decay`` tightens the stability test to ``max Re eig(A_cl) < -decay - rtol *
    rho(A_cl)``.  With ``barrier`` it also returns ``b = trace(Pi)`` where
    ``(A_cl + decay I)' Pi + Pi (A_cl + decay I) + I = 0`` (finite iff
    ``A_cl + decay I`` is Hurwitz, ``-> inf`` at its boundary) and ``db/dF =
    -2 B' Pi Lam C'`` with ``(A_cl + decay I) Lam + Lam (A_cl + decay I)' + I = 0``.
    """
    BF = B @ F
    Acl = A - BF @ C
    T, U = _schur(Acl)
    alpha = float(np.max(np.diag(T)))
    if not alpha < -decay - rtol * spectral_radius_from_schur(T):
        return _Evaluation(J=np.inf, alpha=alpha, stable=False, A_cl=Acl, T=T, U=U)
    FC = F @ C
    W = Q + FC.T @ R @ FC
    P = _lyap(T, U, W, adjoint=True)
    J = float(np.sum(P * X0))
    G = L = None
    if gradient:
        L = _lyap(T, U, X0, adjoint=False)
        LCt = L @ C.T
        G = 2.0 * (R @ FC @ LCt - B.T @ (P @ LCt))
    b = Gb = None
    if barrier:
        n = A.shape[0]
        Ts = T + decay * np.eye(n)
        Pi = _lyap(Ts, U, np.eye(n), adjoint=True)
        b = float(np.trace(Pi))
        if gradient:
            Lam = _lyap(Ts, U, np.eye(n), adjoint=False)
            Gb = -2.0 * B.T @ (Pi @ Lam @ C.T)
    return _Evaluation(J=J, alpha=alpha, stable=True, gradient=G, P=P, L=L, barrier=b,
                       barrier_gradient=Gb, A_cl=Acl, T=T, U=U)


# --------------------------------------------------------------------------- results
@dataclass(frozen=True, kw_only=True)
class ClosedLoopCost:
    """Performance index of one closed loop ``A_cl = A - B F C``.

    Attributes
    ----------
    J : float
        ``trace(P X0)``; ``inf`` when the loop is not stable by the margin.
    P : ndarray or None
        Cost matrix (``None`` when unstable).
    A_cl : ndarray
        Closed-loop matrix.
    max_real_eig : float
        ``max Re eig(A_cl)``.
    stable : bool
        ``max_real_eig < -stability_rtol * rho(A_cl)`` (spectral radius).
    margin : float
        ``-max_real_eig / rho(A_cl)`` (scale-free; compare with ``stability_rtol``).
    residual : float
        Relative Lyapunov residual ``||A_cl'P + PA_cl + W||_F / (2||A_cl||_F ||P||_F +
        ||W||_F)`` (``nan`` when unstable).
    lyap_cond : float
        Hewer-Kenney condition estimate ``2 ||A_cl||_F ||H||_2`` of the Lyapunov
        equation, ``A_cl'H + HA_cl + I = 0`` ([4]_); ``inf`` when unstable.  Roughly,
        ``J`` carries ``lyap_cond * eps`` relative error.
    gradient : ndarray or None
        ``dJ/dF`` (shape of ``F``) if requested and stable.
    """

    J: float
    P: np.ndarray | None
    A_cl: np.ndarray
    max_real_eig: float
    stable: bool
    margin: float
    residual: float
    lyap_cond: float
    gradient: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.stable and not np.isfinite(self.J):
            raise InputError(f"a stable ClosedLoopCost needs a finite `J`; got {self.J!r}")
        if not self.stable and self.J != np.inf:
            raise InputError(f"an unstable ClosedLoopCost must have `J = inf`; got {self.J!r}")


@dataclass(frozen=True, kw_only=True)
class LqrCost:
    """Full-state LQR bound ``J_lqr = trace(S X0)``.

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
    """

    J: float
    S: np.ndarray
    K: np.ndarray
    max_real_eig: float
    residual: float


# --------------------------------------------------------------------------- public API
def closed_loop_cost(A: object, B: object, C: object, F: object, Q: object, R: object,
                     X0: object, *, gradient: bool = False,
                     stability_rtol: float = STABILITY_RTOL) -> ClosedLoopCost:
    """Index ``J = trace(P X0)`` of ``u = -F y``, ``y = C x``, and optionally ``dJ/dF``.

    Parameters
    ----------
    A : (n, n) array_like
    B : (n, m) array_like
    C : (p, n) array_like or None
        ``None`` means full state, ``C = I``.
    F : (m, p) array_like
        Output-feedback gain, ``u = -F y``.
    Q : (n, n) array_like
        State weight, symmetric PSD.
    R : (m, m) array_like or float
        Input weight, symmetric PD (a scalar means ``R * I``).
    X0 : (n, n) array_like
        Covariance of ``x(0)``, symmetric PSD.
    gradient : bool
        Also return ``dJ/dF = 2 (R F C L C' - B' P L C')`` (module docstring).
    stability_rtol : float
        Relative stability margin (module docstring).

    Returns
    -------
    ClosedLoopCost
        With ``J = inf``, ``stable = False`` when ``A_cl`` is not Hurwitz by the margin
        (flagged, not raised: an unstable loop is a valid thing to evaluate).

    Raises
    ------
    InputError
        Bad shapes or weights (see :func:`validate_plant`).
    """
    A, B, C, Q, R, X0 = validate_plant(A, B, C, Q, R, X0)
    F = _gain(F, B.shape[1], C.shape[0])
    if not (np.isfinite(stability_rtol) and stability_rtol >= 0):
        raise InputError(f"`stability_rtol` must be finite and >= 0; got {stability_rtol!r}")
    ev = _evaluate(A, B, C, F, Q, R, X0, gradient=gradient, rtol=stability_rtol)
    norm = float(np.linalg.norm(ev.A_cl))
    radius = spectral_radius_from_schur(ev.T)
    margin = -ev.alpha / radius if radius > 0 else np.inf
    if not ev.stable:
        return ClosedLoopCost(J=np.inf, P=None, A_cl=ev.A_cl, max_real_eig=ev.alpha,
                              stable=False, margin=margin, residual=np.nan,
                              lyap_cond=np.inf)
    FC = F @ C
    W = Q + FC.T @ R @ FC
    res = ev.A_cl.T @ ev.P + ev.P @ ev.A_cl + W
    denom = 2 * norm * np.linalg.norm(ev.P) + np.linalg.norm(W)
    residual = float(np.linalg.norm(res) / denom) if denom > 0 else 0.0
    H = _lyap(ev.T, ev.U, np.eye(A.shape[0]), adjoint=True)
    lyap_cond = float(2 * norm * np.linalg.norm(H, 2))
    return ClosedLoopCost(J=ev.J, P=ev.P, A_cl=ev.A_cl, max_real_eig=ev.alpha, stable=True,
                          margin=margin, residual=residual, lyap_cond=lyap_cond,
                          gradient=ev.gradient)


def lqr_cost(A: object, B: object, Q: object, R: object, X0: object, *,
             stability_rtol: float = STABILITY_RTOL, G0: object | None = None) -> LqrCost:
    """Full-state LQR bound ``J_lqr = trace(S X0)`` (DESIGN.md, "performance index").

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

    References
    ----------
    scipy.linalg.solve_continuous_are (Arnold and Laub 1984).
    """
    A, B, _, Q, R, X0 = validate_plant(A, B, None, Q, R, X0)
    from fsf_opt.thesis.lqr import solve_care

    S = solve_care(A, B, Q, R, None if G0 is None else _gain(G0, B.shape[1], A.shape[0]))
    if not np.all(np.isfinite(S)):
        raise NotStabilisableError("LQR failed: the CARE solution is not finite")
    K = np.linalg.solve(R, B.T @ S)
    Acl = A - B @ K
    ev = np.linalg.eigvals(Acl)
    alpha = float(np.max(ev.real))
    if not alpha < -stability_rtol * float(np.max(np.abs(ev))):
        raise NotStabilisableError(
            f"LQR failed: closed-loop max Re eig = {alpha:.3e} is not below "
            f"-{stability_rtol:g} * rho(A - B K); (A, B) is not stabilisable or (Q, A) not "
            "detectable"
        )
    res = A.T @ S + S @ A - S @ B @ K + Q
    denom = 2 * np.linalg.norm(A) * np.linalg.norm(S) + np.linalg.norm(S @ B @ K) + \
        np.linalg.norm(Q)
    return LqrCost(J=float(np.sum(S * X0)), S=S, K=K, max_real_eig=alpha,
                   residual=float(np.linalg.norm(res) / denom) if denom > 0 else 0.0)
