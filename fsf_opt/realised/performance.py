"""Closed-loop performance index, its gradient, and the full-state LQR bound.

For the LTI plant ``x' = A x + B u``, ``y = C x`` under static output feedback
``u = -F y`` the closed loop is ``A_cl = A - B F C`` and the index of docs/conventions.md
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

Accuracy.  Every solve runs on the balanced loop ``A_b = D^-1 A_cl D``
(``D`` powers of two, exact) from one real Schur form, and the public index is
residual-corrected with a computed error bound ``J_error`` (:mod:`fsf_opt.realised.lyapunov`):
``J + trace(R_P Y)`` with the residual ``R_P`` formed in float64 or, when the bound
needs it, in extended precision, then refined.  A result whose bound exceeds
``index_rtol |J|`` (default ``1e-6``), or a negative ``J``, raises :class:`SolverError`
instead of being returned.  On the ABE NLP design realised over ``[1e-3, 1e7]`` rad/s
with 60 sections (284 states) the old unbalanced solve gave ``J = -12620``; the
balanced, corrected one gives ``1306.3488`` with ``J_error = 5e-4``.

Stability is judged per eigenvalue: ``A_cl`` counts as Hurwitz only if every
eigenvalue satisfies ``Re l_i < -stability_rtol * |l_i| - r_i`` (default ``1e-10``),
``r_i = kappa_i * n eps ||A_b||_F`` its error radius (``kappa_i`` from LAPACK
``dtrsen`` for the eigenvalues near the boundary).  The test does not depend on the
largest eigenvalue, so fast filter poles (``1e8`` rad/s) do not make a stable slow
mode "unstable".  A loop with ``Re = -1e-12`` at ``|l| ~ 1e4`` is reported unstable,
with ``J = inf``; the ABE LQR loop (``max Re = -0.74``, minimum damping ratio 9e-6)
passes.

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

from fsf_opt._errors import InputError, SolverError
from fsf_opt._linalg import real_schur as _schur
from fsf_opt._validate import (
    as_matrix,
    check_gain,
    check_square,
    validate_plant,
)
from fsf_opt.realised.lyapunov import (
    _KAPPA_CHECK,
    IndexResult,
    SchurFactor,
    eigen_radii,
    residual,
    schur_factor,
    solve,
    trace_index,
)

__all__ = [
    "STABILITY_RTOL",
    "ClosedLoopCost",
    "closed_loop_cost",
    "max_real_eig",
]

STABILITY_RTOL = 1e-10
"""Default relative stability margin: Hurwitz iff ``Re l_i < -rtol |l_i|`` (minus the
eigenvalue's error radius) for every eigenvalue."""

INDEX_RTOL = 1e-6
"""Default bound on the relative error of ``J`` (larger: :class:`SolverError`)."""


# --------------------------------------------------------------------------- validation
# --------------------------------------------------------------------------- kernels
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
    margin: float = np.nan
    J_error: float = np.nan
    index: IndexResult | None = None
    factor: SchurFactor | None = None


def _spectrum_test(fac: SchurFactor, rtol: float, decay: float) -> tuple[bool, float, float]:
    """Scale-aware stability: ``Re l_i < -decay - rtol |l_i| - r_i`` for every eigenvalue,
    ``r_i`` its error radius (:func:`fsf_opt.realised.lyapunov.eigen_radii`); returns
    ``(stable, max Re l, min_i -Re l_i / |l_i|)``."""
    lam = fac.eigenvalues()
    mag = np.abs(lam)
    slack = -lam.real - decay - rtol * mag
    r0 = eigen_radii(fac, lam, np.zeros(lam.size, dtype=bool))
    need = slack < _KAPPA_CHECK * r0
    radii = eigen_radii(fac, lam, need) if np.any(need) else r0
    with np.errstate(divide="ignore", invalid="ignore"):
        damping = np.where(mag > 0, -lam.real / np.where(mag > 0, mag, 1.0), -np.sign(lam.real))
    margin = float(np.min(damping)) if lam.size else np.inf
    return bool(np.all(slack > radii)), float(np.max(lam.real)), margin


def _barrier(fac: SchurFactor, Bb: np.ndarray, Cb: np.ndarray, decay: float,
             gradient: bool) -> tuple[float, np.ndarray | None]:
    """``b = trace(Pi)`` of the decay-shifted loop and ``db/dF`` (balanced coordinates:
    the identity weight becomes ``D^2``, the identity covariance ``D^-2``)."""
    d2 = fac.d**2
    Pi = solve(fac, np.diag(d2), adjoint=True, shift=decay)
    b = float(np.sum(np.diag(Pi) / d2))
    if not gradient:
        return b, None
    Lam = solve(fac, np.diag(1.0 / d2), adjoint=False, shift=decay)
    return b, -2.0 * Bb.T @ (Pi @ Lam @ Cb.T)


def evaluate_loop(A: np.ndarray, B: np.ndarray, C: np.ndarray, F: np.ndarray, Q: np.ndarray,
                  R: np.ndarray, X0: np.ndarray, *, gradient: bool,
                  rtol: float = STABILITY_RTOL, decay: float = 0.0,
                  barrier: bool = False, accurate: bool = False,
                  index_rtol: float = INDEX_RTOL) -> _Evaluation:
    """Unvalidated core shared with :mod:`fsf_opt.optimise.nlp`.

    Everything is solved on the balanced closed loop (:mod:`fsf_opt.realised.lyapunov`).  With
    ``accurate`` the index is residual-corrected and carries an error bound
    (``J_error``; refined until ``J_error <= index_rtol |J|`` where possible).

    ``decay`` tightens the stability test to ``Re l_i < -decay - rtol |l_i| - r_i``.
    With ``barrier`` it also returns ``b = trace(Pi)`` where
    ``(A_cl + decay I)' Pi + Pi (A_cl + decay I) + I = 0`` (finite iff
    ``A_cl + decay I`` is Hurwitz, ``-> inf`` at its boundary) and ``db/dF =
    -2 B' Pi Lam C'`` with ``(A_cl + decay I) Lam + Lam (A_cl + decay I)' + I = 0``.
    """
    BF = B @ F
    Acl = A - BF @ C
    fac = schur_factor(Acl)
    stable, alpha, margin = _spectrum_test(fac, rtol, decay)
    if not stable:
        return _Evaluation(J=np.inf, alpha=alpha, stable=False, A_cl=Acl,
                           margin=margin, factor=fac)
    Bb, Cb = B / fac.d[:, None], C * fac.d[None, :]
    FC = F @ Cb
    Wb = fac.to_balanced(Q, weight=True) + FC.T @ R @ FC
    X0b = fac.to_balanced(X0, weight=False)
    Pb = solve(fac, Wb, adjoint=True)
    Yb = solve(fac, X0b, adjoint=False) if (gradient or accurate) else None
    index = None
    if accurate:
        index = trace_index(fac, Wb, X0b, rtol=index_rtol, P=Pb, Y=Yb)
        Pb, Yb, J, J_error = index.P, index.Y, index.J, index.error
    else:
        J, J_error = float(np.sum(Pb * X0b)), np.nan
    G = _gradient(R, FC, Pb, Yb, Bb, Cb) if gradient else None
    b = Gb = None
    if barrier:
        b, Gb = _barrier(fac, Bb, Cb, decay, gradient)
    P = fac.from_balanced(Pb, weight=True)
    L = None if Yb is None else fac.from_balanced(Yb, weight=False)
    return _Evaluation(J=J, alpha=alpha, stable=True, gradient=G, P=P, L=L, barrier=b,
                       barrier_gradient=Gb, A_cl=Acl, margin=margin,
                       J_error=J_error, index=index, factor=fac)


def _gradient(R, FC, Pb, Yb, Bb, Cb) -> np.ndarray:
    """``dJ/dF = 2 (R F C Y C' - B' P Y C')`` from the balanced ``P`` and dual ``Y``
    (``F`` is the same in every state coordinate)."""
    YCt = Yb @ Cb.T
    return 2.0 * (R @ FC @ YCt - Bb.T @ (Pb @ YCt))


def deferred_gradient(ev: _Evaluation, B: np.ndarray, C: np.ndarray, F: np.ndarray,
                      R: np.ndarray, X0: np.ndarray) -> np.ndarray:
    """``dJ/dF`` of an evaluation made with ``gradient=False``: the dual Lyapunov solve on
    its kept Schur form (IPOPT asks for the gradient at one of several trial points)."""
    fac = ev.factor
    Bb, Cb = B / fac.d[:, None], C * fac.d[None, :]
    Pb = fac.to_balanced(ev.P, weight=True)
    Yb = solve(fac, fac.to_balanced(X0, weight=False), adjoint=False)
    return _gradient(R, F @ Cb, Pb, Yb, Bb, Cb)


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
        ``Re l_i < -stability_rtol * |l_i| - r_i`` for every eigenvalue ``l_i``, ``r_i``
        its error radius (module docstring).
    margin : float
        ``min_i -Re l_i / |l_i|``, the smallest damping ratio (scale-free; compare with
        ``stability_rtol``).
    residual : float
        Relative Lyapunov residual ``||A_b'P_b + P_bA_b + W_b||_F / (2||A_b||_F ||P_b||_F +
        ||W_b||_F)`` on the balanced loop ``A_b = D^-1 A_cl D`` that is solved (``nan``
        when unstable).
    lyap_cond : float
        Hewer-Kenney condition estimate ``2 ||A_b||_F ||H||_2`` of the balanced Lyapunov
        equation, ``A_b'H + HA_b + I = 0`` ([4]_); ``inf`` when unstable.  Without the
        residual correction ``J`` would carry about ``lyap_cond * eps`` relative error;
        ``J_error`` is the bound that applies.
    gradient : ndarray or None
        ``dJ/dF`` (shape of ``F``) if requested and stable.
    J_error : float
        Computed bound on ``|J_true - J|`` (:mod:`fsf_opt.realised.lyapunov`; ``nan`` when
        unstable).  ``J_error <= index_rtol * J`` for every returned stable result.
    refinements : int
        Iterative-refinement steps the index needed (0 on the common path).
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
    J_error: float = np.nan
    refinements: int = 0

    def __post_init__(self) -> None:
        if self.stable and not np.isfinite(self.J):
            raise InputError(f"a stable ClosedLoopCost needs a finite `J`; got {self.J!r}")
        if not self.stable and self.J != np.inf:
            raise InputError(f"an unstable ClosedLoopCost must have `J = inf`; got {self.J!r}")


# --------------------------------------------------------------------------- public API
def closed_loop_cost(A: object, B: object, C: object, F: object, Q: object, R: object,
                     X0: object, *, gradient: bool = False,
                     stability_rtol: float = STABILITY_RTOL,
                     index_rtol: float = INDEX_RTOL) -> ClosedLoopCost:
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
    index_rtol : float
        Largest accepted relative error bound of ``J`` (module docstring).
    Returns
    -------
    ClosedLoopCost
        With ``J = inf``, ``stable = False`` when ``A_cl`` is not Hurwitz by the margin
        (flagged, not raised: an unstable loop is a valid thing to evaluate).

    Raises
    ------
    InputError
        Bad shapes or weights (see :func:`fsf_opt._validate.validate_plant`).
    SolverError
        The index could not be computed to ``index_rtol`` (its bound), or came out
        negative: such a ``J`` is never returned as a number.
    """
    A, B, C, Q, R, X0 = validate_plant(A, B, C, Q, R, X0)
    F = check_gain(F, B.shape[1], C.shape[0])
    if not (np.isfinite(stability_rtol) and stability_rtol >= 0):
        raise InputError(f"`stability_rtol` must be finite and >= 0; got {stability_rtol!r}")
    if not index_rtol > 0:
        raise InputError(f"`index_rtol` must be positive; got {index_rtol!r}")
    return _cost(A, B, C, F, Q, R, X0, gradient, stability_rtol, index_rtol)


def _cost(A, B, C, F, Q, R, X0, gradient, stability_rtol, index_rtol) -> ClosedLoopCost:
    """The body of :func:`closed_loop_cost` on validated inputs."""
    ev = evaluate_loop(A, B, C, F, Q, R, X0, gradient=gradient, rtol=stability_rtol,
                   accurate=True, index_rtol=index_rtol)
    if not ev.stable:
        return ClosedLoopCost(J=np.inf, P=None, A_cl=ev.A_cl, max_real_eig=ev.alpha,
                              stable=False, margin=ev.margin, residual=np.nan,
                              lyap_cond=np.inf)
    _check_index(ev.J, ev.J_error, index_rtol, "J")
    fac, idx = ev.factor, ev.index
    FC = F @ (C * fac.d[None, :])
    Wb = fac.to_balanced(Q, weight=True) + FC.T @ R @ FC
    res = np.asarray(residual(fac.A, idx.P, Wb, adjoint=True)[0], dtype=np.float64)
    norm = float(np.linalg.norm(fac.A))
    denom = 2 * norm * np.linalg.norm(idx.P) + np.linalg.norm(Wb)
    rel_res = float(np.linalg.norm(res) / denom) if denom > 0 else 0.0
    return ClosedLoopCost(J=ev.J, P=ev.P, A_cl=ev.A_cl, max_real_eig=ev.alpha, stable=True,
                          margin=ev.margin, residual=rel_res, lyap_cond=float(2 * norm * idx.h),
                          gradient=ev.gradient, J_error=ev.J_error,
                          refinements=idx.refinements)


def _check_index(J: float, error: float, rtol: float, name: str) -> None:
    """Raise :class:`SolverError` unless ``J`` is a valid index within its bound."""
    if not (np.isfinite(J) and np.isfinite(error)):
        raise SolverError(f"the index {name} could not be computed with an error bound "
                          f"({name} = {J!r}, bound {error!r})")
    if J + error < 0:
        raise SolverError(f"the index {name} = {J:.6e} +- {error:.1e} is negative for a stable "
                          "loop: the Lyapunov solve failed")
    if error > rtol * abs(J):
        raise SolverError(f"the index {name} = {J:.10g} is accurate only to +- {error:.1e} "
                          f"(relative {error / max(abs(J), 1e-300):.1e} > {rtol:g}) after "
                          "iterative refinement")
