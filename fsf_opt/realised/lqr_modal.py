"""A rigorous bracket on ``J_lqr`` of a large modal plant without the full CARE.

In modal coordinates the plant is (nearly) block-diagonal, one 2x2 block per mode, with
a low-rank ``B``.  :func:`modal_lqr_bracket` solves the CARE on the ``r`` lowest modes
only, takes each remaining mode's open-loop Gramian (a 2x2 Lyapunov equation) for the
rest, ``S = blkdiag(S_r, P_1, P_2, ...)``, and then *proves* how far ``S`` is from the
stabilising solution ``S*`` through the Riccati residual
``Res(S) = A'S + SA + Q - S G S`` (``G = B R^-1 B'``), with ``Q`` positive definite
(``q = lambda_min(Q)``):

* **lower bound**: if ``Res(S) >= -mu_lo q I`` then ``Res(t S) >= 0`` for
  ``t = 1 / (1 + mu_lo)``, and any ``X`` with ``Res(X) >= 0`` satisfies
  ``trace(X X0) <= J`` for every stabilising controller (completion of squares along
  the closed loop), so ``J_low = trace(S X0) / (1 + mu_lo) <= J_lqr``;
* **upper bound**: if ``Res(S) <= mu_hi q I`` with ``mu_hi < 1`` and ``S > 0``, then
  ``Res(s S) <= 0`` for ``s = 1 / (1 - mu_hi)``; ``s S`` is a Lyapunov function of
  ``A - G s S`` (so that gain stabilises) and its cost is at most ``trace(s S X0)``,
  so ``J_lqr <= J_up = trace(S X0) / (1 - mu_hi)``.

The extreme eigenvalues of ``Res(S)`` are computed by ``eigvalsh`` and widened by a
bound on the rounding of ``Res(S)`` and of the eigensolver.  ``r`` is doubled until the
bracket is within :data:`BRACKET_RTOL` (or all modes are retained).  ``J_lqr`` is then
reported as ``J_low`` (a valid lower bound: ``J / J_lqr >= 1`` stays a guarantee) with
``J_error = J_up - J_low``.  Cost: a few dense ``n x n`` products and one symmetric
eigenvalue problem per round, against a Newton-Kleinman CARE of some 15 Schur forms.
"""

from __future__ import annotations

import numpy as np

__all__ = ["BRACKET_RTOL", "MODAL_LQR_STATES", "BracketStalled", "bracket_of", "modal_lqr_bracket"]

#: Target relative width of the bracket ``(J_up - J_low) / J_low``.
BRACKET_RTOL = 1e-6
#: :func:`fsf_opt.realised.evaluate.lqr_plant` uses the bracket from this many plant
#: states on (plants without viscoelastic filter states, ``Q`` positive definite).
MODAL_LQR_STATES = 1500
#: Modes retained in the first round.
FIRST_MODES = 64
#: A doubling of the retained modes must cut ``mu_lo`` at least by this factor, or the
#: bracket gives up (:class:`BracketStalled`) before its rounds cost more than the full
#: CARE: on the cheap-control ``frame`` ``mu_lo`` went 8.5, 5.5, 3.5 at 64, 128, 256 modes,
#: and the rounds up to 1024 modes took longer than the full CARE that followed.
STALL_RATIO = 0.5


class BracketStalled(ValueError):
    """The bracket is not closing as modes are added (the caller solves the full CARE)."""


def _mode_gramians(A: np.ndarray, Q: np.ndarray, N: int, modes: np.ndarray) -> np.ndarray:
    """Per-mode 2x2 solutions of ``A_j' P + P A_j + Q_j = 0`` (shape ``(k, 2, 2)``)."""
    ix = np.stack([modes, N + modes], axis=1)
    Aj = A[ix[:, :, None], ix[:, None, :]]
    Qj = Q[ix[:, :, None], ix[:, None, :]]
    eye = np.eye(2)
    At = np.swapaxes(Aj, 1, 2)
    L = np.einsum("kij,ab->kiajb", At, eye) + np.einsum("ab,kij->kaibj", eye, At)
    L = L.reshape(-1, 4, 4)
    try:
        P = np.linalg.solve(L, -Qj.reshape(-1, 4, 1)).reshape(-1, 2, 2)
    except np.linalg.LinAlgError:
        raise ValueError("modal_lqr_bracket needs damped modes (a truncated mode has no "
                         "open-loop Gramian)") from None
    return 0.5 * (P + np.swapaxes(P, 1, 2))


def _assemble(A, B, Q, R, N, retained: np.ndarray) -> np.ndarray:
    """``S = blkdiag(CARE on the retained modes, open-loop Gramians of the others)``."""
    from fsf_opt.thesis.lqr import solve_care

    n = A.shape[0]
    keep = np.concatenate([retained, N + retained])
    ix = np.ix_(keep, keep)
    S = np.zeros((n, n))
    S[ix] = solve_care(A[ix], B[keep], Q[ix], R, G0=np.zeros((B.shape[1], keep.size)))
    rest = np.setdiff1d(np.arange(N), retained)
    if rest.size:
        P = _mode_gramians(A, Q, N, rest)
        for a in range(2):
            for b in range(2):
                S[(a * N + rest), (b * N + rest)] = P[:, a, b]
    return 0.5 * (S + S.T)


def _residual_range(A, B, Q, R, S) -> tuple[float, float, float]:
    """``(lambda_min, lambda_max)`` of ``Res(S)`` and a bound on their rounding error."""
    n = A.shape[0]
    SB = S @ B
    AtS = A.T @ S
    Res = AtS + AtS.T + Q - SB @ np.linalg.solve(R, SB.T)
    Res = 0.5 * (Res + Res.T)
    ev = np.linalg.eigvalsh(Res)
    eps = np.finfo(float).eps
    gamma = (n + 4) * eps / (1 - (n + 4) * eps)
    Rinv = np.linalg.inv(R)
    terms = (2 * np.linalg.norm(A) * np.linalg.norm(S) + np.linalg.norm(Q)
             + np.linalg.norm(np.abs(SB)) ** 2 * np.linalg.norm(np.abs(Rinv)))
    err = gamma * terms + 4 * n * eps * float(np.max(np.abs(ev)))
    return float(ev[0]), float(ev[-1]), err


def _positive_definite(S: np.ndarray) -> bool:
    try:
        np.linalg.cholesky(S)
    except np.linalg.LinAlgError:
        return False
    return True


def _q_min(Q: np.ndarray) -> float:
    """A rigorous lower bound ``q`` of ``lambda_min(Q)`` (``ValueError`` unless ``q > 0``)."""
    qev = np.linalg.eigvalsh(0.5 * (Q + Q.T))
    q = float(qev[0]) - 4 * Q.shape[0] * np.finfo(float).eps * float(qev[-1])
    if not q > 0:
        raise ValueError("modal_lqr_bracket needs a positive definite Q")
    return q


def _bracket(A, B, Q, R, X0, S, q: float) -> dict:
    """``{"J_low", "J_up", "mu_lo", "mu_hi", "trace_S_X0"}`` of a symmetric ``S``."""
    lo, hi, err = _residual_range(A, B, Q, R, S)
    mu_lo, mu_hi = (max(0.0, -lo) + err) / q, (max(0.0, hi) + err) / q
    trace = float(np.sum(S * X0))
    J_low = trace / (1 + mu_lo)
    positive = _positive_definite(S)
    J_up = trace / (1 - mu_hi) if (mu_hi < 1 and positive) else np.inf
    return {"J_low": J_low, "J_up": J_up, "mu_lo": mu_lo, "mu_hi": mu_hi,
            "trace_S_X0": trace}


def bracket_of(A, B, Q, R, X0, S) -> dict:
    """The rigorous bracket ``J_low <= J_lqr <= J_up`` proved by any symmetric ``S``.

    The bounds of the module docstring hold for every symmetric ``S`` (not only the one
    :func:`modal_lqr_bracket` assembles), so a stored ``S`` is checked by this one round:
    a wrong ``S`` gives a wide bracket, never a wrong one.  Cost: a few dense ``n x n``
    products, one Cholesky and one symmetric eigenvalue problem.

    Returns
    -------
    dict
        ``{"J_low", "J_up", "mu_lo", "mu_hi", "trace_S_X0"}``.

    Raises
    ------
    ValueError
        ``Q`` not positive definite.
    """
    return _bracket(A, B, Q, R, X0, S, _q_min(Q))


def modal_lqr_bracket(A, B, Q, R, X0, N: int, *, rtol: float = BRACKET_RTOL,
                      first_modes: int = FIRST_MODES) -> dict:
    """``{"J_low", "J_up", "S", "modes", "rounds", ...}`` (module docstring).

    Parameters
    ----------
    A, B, Q, R, X0
        Plant in modal coordinates (states ``[a; b]``, mode ``j`` at ``j`` and ``N + j``,
        no other states), weights and initial covariance; ``Q`` positive definite.
    N : int
        Number of modes.

    Raises
    ------
    ValueError
        ``Q`` not positive definite, ``A`` not of ``2N`` states, or an undamped mode.
    BracketStalled
        ``mu_lo`` fell by less than :data:`STALL_RATIO` when the modes were doubled.
    """
    if A.shape[0] != 2 * N:
        raise ValueError("modal_lqr_bracket needs a plant of 2N modal states")
    q = _q_min(Q)
    freqs = np.abs(np.diag(A[:N, N:]))
    order = np.argsort(freqs, kind="stable")
    r = min(N, first_modes)
    rounds = []
    while True:
        S = _assemble(A, B, Q, R, N, np.sort(order[:r]))
        b = _bracket(A, B, Q, R, X0, S, q)
        J_low, J_up, trace, mu_lo = b["J_low"], b["J_up"], b["trace_S_X0"], b["mu_lo"]
        rounds.append({"modes": r, "mu_lo": mu_lo, "mu_hi": b["mu_hi"], "J_low": J_low,
                       "J_up": J_up})
        if (J_up - J_low) <= rtol * J_low or r == N:
            break
        if len(rounds) >= 2 and mu_lo > STALL_RATIO * rounds[-2]["mu_lo"]:
            raise BracketStalled(f"the modal LQR bracket does not close: mu_lo = "
                                 f"{rounds[-2]['mu_lo']:.3g}, {mu_lo:.3g} with "
                                 f"{rounds[-2]['modes']}, {r} modes")
        r = min(N, 2 * r)
    return {"J_low": J_low, "J_up": J_up, "S": S, "modes": r, "rounds": rounds,
            "trace_S_X0": trace}
