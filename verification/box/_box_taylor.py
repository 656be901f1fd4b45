r"""Second-order eigenvalue inclusion for ``A(q)`` over a parameter box.

:mod:`verification.box._box_bound` follows the eigenvalues of ``A(q) = A_fix + P L M(q)^-1
F(q)`` to first order and bounds everything else by Gershgorin radii that are *first
order* in the box width: the off-diagonal part of ``sum_k delta_k Phi_k``.  On
``abe_beam_realistic`` the lightly damped high FE modes have an angular margin of about
``1e-3 |lambda|`` while that coupling is ``1e-2 |lambda|`` at the full box, so the first-
order disks need thousands of sub-boxes.  Here both defects are removed:

1. **Second-order Taylor model.**  With ``H_k = M_c^-1 M_k``, ``G_k = M_c^-1 F_k``,
   ``Y1_k = G_k - H_k X_c`` (``X_c = M_c^-1 F_c``) the exact identity
   ``(I+H)^-1 Y = Y - H Y + H^2 Y - (I+H)^-1 H^3 Y`` gives

   .. math:: W A(q) V = \Lambda + D_0 + \sum_k \delta_k \Phi_k
             + \sum_{k,l} \delta_k \delta_l \Psi_{kl} + W L R_3 V,

   ``Phi_k = W L Y1_k V``, ``Psi_kl = -W L H_k Y1_l V`` and a *third-order* remainder
   ``R_3 = H_d^2 sum_k delta_k G_k - (I+H)^-1 H^3 Y`` plus the terms of the inexact
   inverse (``E_c = Minv M_c - I``), bounded entrywise as in :mod:`._box_bound`.
2. **Similarity decoupling** (first-order eigenvector correction, the block-diagonal
   "Sylvester decoupling" of Stewart & Sun 1990, §V.2, with ``1 x 1`` blocks).  With
   ``S = sum_k delta_k S_k``, ``(S_k)_ij = (Phi_k)_ij / (lambda_j - lambda_i)`` off the
   diagonal (``Lambda S - S Lambda = -offdiag(E)``, ``E = sum_k delta_k Phi_k``), for
   every ``q`` the matrix ``B = (I+S)^-1 B_0 (I+S)`` (``B_0 = V^-1 A(q) V``) has the
   eigenvalues of ``A(q)``, and exactly

   .. math:: B = \Lambda + \mathrm{diag}(E) + Q + [E, S] + S\,\mathrm{off}(E)
             + \underbrace{Z + [Q+Z, S] - S[E + Q + Z, S] + S^2 (I+S)^{-1}[B_0, S]
             }_{\text{third order}}

   (``Q = sum delta_k delta_l Psi_kl``, ``Z`` the remainder of ``B_0``).  So the
   Gershgorin radii are *second order* (``|E_ij E_jm| / gap``) and the disk centres
   follow the eigenvalues to second order: ``c_i = lambda_i + sum_k delta_k phi_ik +
   sum_kl delta_k delta_l psi_kli`` with ``psi_kli`` the diagonal of the explicit
   second-order matrix -- the classical second-order eigenvalue perturbation
   ``sum_j E_ij E_ji / (lambda_i - lambda_j)`` plus ``Psi``.

Pairs of eigenvalues closer than ``4 sqrt(|E_ij| |E_ji|)`` are not decoupled
(``S_ij = 0``); their first-order coupling stays in the radii and the counting of
:mod:`._robust_box` treats them as one component.  ``S`` is any matrix (its floating-point
values are taken as exact); the residual of ``Lambda S - S Lambda + off(E)`` is bounded
and kept.  ``V`` is balanced by powers of two (exact) so that ``|W_i| ~ |V_i|``.

All products carry rounding radii (:func:`verification.box._box_bound._mul`); the ``K^2``
second-order products ``Phi_k S_l``, ``S_l Phi_k``, ``S_k off_dec(Phi_l)`` are evaluated
through the rank-``N`` factors ``Phi_k = fl(WL Y1_k)`` and their rounding radii summed
in closed form by :mod:`verification.box._box_second`.  The third-
order terms are bounded by products of entrywise bounds and ``|(I+X)^-1| <= I + Xbar +
x^2/(1-x) J`` (``x = ||Xbar||_inf < 1``).  The quadratic centre motion is handled exactly
where it matters: :mod:`._robust_box` takes, per direction, the minimum of the quadratic
form over the box as ``sum_k min(0, a_kk w_k^2) - sum_{k<l} |a_kl + a_lk| w_k w_l``.

References
----------
G. W. Stewart, J.-G. Sun, *Matrix Perturbation Theory*, Academic Press 1990.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla

from ._affine_loop import AffineLoop
from ._box_bound import _U, BoxBound, _gam, _mul, centre_parts, sparse_mul
from ._box_second import second_order

#: Pairs closer than this multiple of their coupling stay coupled (not decoupled by S).
CLUSTER = 4.0


def _inv_bound(Xbar: np.ndarray) -> np.ndarray | None:
    """Entrywise bound of ``|(I+X)^-1|`` given ``|X| <= Xbar``, or ``None``.

    ``|(I+X)^-1| <= I + Xbar + sum_{j>=2} Xbar^j`` and, for a positive ``d`` with
    ``Xbar d <= alpha d`` (``alpha < 1``), ``(Xbar^j)_ab <= alpha^j d_a / d_b``; so the tail
    is at most ``alpha^2/(1-alpha) d_a/d_b``.  ``d`` is a Perron vector of ``Xbar``
    (power iteration; any positive ``d`` is valid, ``alpha`` is computed from it with an
    upward rounding factor).  ``d = 1`` is the ``inf``-norm bound of :mod:`._box_bound`.
    """
    n = Xbar.shape[0]
    d = np.ones(n)
    eps = 1e-6 * float(Xbar.max(initial=0.0)) + 1e-300
    for _ in range(30):
        d = Xbar @ d + eps * d.sum()
        d = np.maximum(d / d.max(), 1e-30)
    alpha = float(np.max((Xbar @ d) / d)) * (1 + 4 * _gam(n))
    x = float(np.max(np.sum(Xbar, axis=1), initial=0.0)) * (1 + 4 * _gam(n))
    if x <= alpha and x < 0.5:
        return (np.eye(n) + Xbar + x * x / (1 - x)) * (1 + 4 * _gam(n))
    if not alpha < 0.9:
        return None
    tail = (alpha * alpha / (1 - alpha)) * np.outer(d, 1.0 / d)
    return (np.eye(n) + Xbar + tail) * (1 + 4 * _gam(n))


def _centre(loop: AffineLoop, Mc: np.ndarray, Fc: np.ndarray):
    """Centre data: ``Minv``, balanced eigen-decomposition of ``A(c)``."""
    Minv = np.linalg.inv(Mc)
    Ac = loop.A_fix.copy()
    Ac[loop.rows] += loop.L @ (Minv @ Fc)
    lam, V = sla.eig(Ac)
    Wm = np.linalg.inv(V)
    s = np.sqrt(np.linalg.norm(Wm, axis=1) / np.linalg.norm(V, axis=0))
    s = 2.0 ** np.round(np.log2(s))                       # exact scaling
    V, Wm = V * s[None, :], Wm / s[:, None]
    return Minv, lam, V, Wm


def _model(loop: AffineLoop, cp: tuple, w: np.ndarray):
    """``lam, V, Wm, Phi, ePhi, Psi, ePsi, Zbar, WL, Y1``: the Taylor model of ``W A(q)
    V`` (item 1), ``Zbar`` bounding ``D_0``, the rounding and the third-order remainder
    (before the ``(I+E)^-1`` of ``W ~ V^-1``, which the caller applies), and the factors
    of ``Phi_k = fl(WL Y1_k)`` (:mod:`verification.box._box_second`)."""
    Mc, Fc, eMc, eFc = cp
    Minv, lam, V, Wm = _centre(loop, Mc, Fc)
    n, N, K = V.shape[0], Mc.shape[0], len(loop.Mk)
    Ec_, eEc = _mul(Minv, 0.0, Mc, 0.0)
    Hc = (np.abs(Ec_ - np.eye(N)) + eEc + 2 * _U * np.abs(Ec_)
          + np.abs(Minv) @ eMc * (1 + 4 * _gam(N)))
    X, eX = _mul(Minv, 0.0, Fc, eFc)
    XV, eXV = _mul(X, eX, V, 0.0)
    WL, eWL = _mul(Wm[:, loop.rows], 0.0, loop.L, 0.0)
    WfV, eWfV = _mul(Wm, 0.0, *sparse_mul(*loop.sparse["A_fix"], V))   # W (A_fix V)
    T1, eT1 = _mul(WL, eWL, XV, eXV)
    D0 = WfV + T1 - np.diag(lam)
    Zbar = np.abs(D0) + eWfV + eT1 + 2 * _U * (np.abs(WfV) + np.abs(T1))
    Y1, eY1, H, eH = [], [], [], []
    Gsum, Hd = np.zeros((N, n)), np.zeros((N, N))
    for k in range(K):
        y, ey = np.zeros((N, n), complex), np.zeros((N, n))
        if loop.Fk[k] is not None:
            G, eG = _mul(Minv, 0.0, *sparse_mul(*loop.sparse[k], V))
            y, ey = y + G, ey + eG
            Gsum += w[k] * (np.abs(G) + eG)
        h = eh = None
        if loop.Mk[k] is not None:
            h, eh = _mul(Minv, 0.0, loop.Mk[k], 0.0)
            HX, eHX = _mul(h, eh, XV, eXV)
            y, ey = y - HX, ey + eHX
            Hd += w[k] * (np.abs(h) + eh)
        Y1.append(y)
        eY1.append(ey * (1 + 4 * _U) + 2 * _U * np.abs(y))
        H.append(h)
        eH.append(eh)
    Phi, ePhi = zip(*(_mul(WL, eWL, y, ey) for y, ey in zip(Y1, eY1, strict=True)),
                    strict=True)
    Psi, ePsi = {}, {}
    for k in range(K):
        if H[k] is None:
            continue
        for l in range(K):
            hy, ehy = _mul(H[k], eH[k], Y1[l], eY1[l])
            p, ep = _mul(WL, eWL, hy, ehy)
            Psi[k, l], ePsi[k, l] = -p, ep
    R3 = _remainder(Hc, Hd, Gsum, np.abs(XV) + eXV + Gsum)
    if R3 is None:
        return None
    Zbar = Zbar + (np.abs(WL) + eWL) @ R3 * (1 + 4 * _gam(N))
    return lam, V, Wm, list(Phi), list(ePhi), Psi, ePsi, Zbar, WL, Y1


def _remainder(Hc, Hd, Gsum, Ybar) -> np.ndarray | None:
    """Bound of ``|R_3 V|`` (item 1): ``H_d^2 G + E_c terms + (I+H)^-1 H^3 Y``."""
    Hbar = (Hc + Hd) * (1 + 4 * _U * Hc.shape[0])
    inv = _inv_bound(Hbar)
    if inv is None:
        return None
    cubic = inv @ (Hbar @ (Hbar @ (Hbar @ Ybar)))
    ec = Hc @ Ybar + (Hc @ (2 * Hd + Hc) + Hd @ Hc) @ Ybar
    return (Hd @ (Hd @ Gsum) + ec + cubic) * (1 + 8 * _gam(Hc.shape[0]))


def _decoupling(lam: np.ndarray, Phi: list, w: np.ndarray):
    """``S_k``, the residual bounds of ``Lambda S_k - S_k Lambda + off(Phi_k)`` and the
    mask of the decoupled pairs (item 2)."""
    O = sum(wk * np.abs(P) for wk, P in zip(w, Phi, strict=True))
    gap = lam[None, :] - lam[:, None]
    dec = np.abs(gap) > CLUSTER * np.sqrt(O * O.T)
    np.fill_diagonal(dec, False)
    safe = np.where(dec, gap, 1.0)
    S, res = [], []
    for P in Phi:
        Sk = np.where(dec, P / safe, 0.0)
        r = np.where(dec, np.abs(P - gap * Sk) + 4 * _U * (np.abs(gap * Sk) + np.abs(P)), 0.0)
        S.append(Sk)
        res.append(r)
    return S, res, dec


def taylor_bound(loop: AffineLoop, lo: np.ndarray, hi: np.ndarray) -> BoxBound:
    """The second-order rigorous decomposition of ``A(q)`` over ``[lo, hi]`` (module
    docstring): a :class:`~verification.box._box_bound.BoxBound` with ``psi`` set."""
    c, w, *cp = centre_parts(loop, lo, hi)
    K = len(loop.Mk)
    got = _model(loop, tuple(cp), w)
    n = loop.A_fix.shape[0]
    if got is None:
        return BoxBound(np.zeros(n), np.zeros((n, K)), w, np.full(n, np.inf),
                        np.full((n, n), np.inf), ok=False)
    lam, V, Wm, Phi, ePhi, Psi, ePsi, Zt, WL, Y1 = got
    Zt = Zt + sum(wk * e for wk, e in zip(w, ePhi, strict=True))
    Zt = Zt + sum(w[k] * w[l] * e for (k, l), e in ePsi.items())
    # B_0 = (I + E_w)^-1 W A V, E_w = W V - I
    WV, eWV = _mul(Wm, 0.0, V, 0.0)
    Ebar = np.abs(WV - np.eye(n)) + eWV
    Qbar = sum((w[k] * w[l] * np.abs(P) for (k, l), P in Psi.items()), np.zeros((n, n)))
    Ebar_f = sum(wk * np.abs(P) for wk, P in zip(w, Phi, strict=True))
    Tb = np.abs(np.diag(lam)) + Ebar_f + Qbar + Zt
    inv = _inv_bound(Ebar)
    if inv is None:
        return BoxBound(lam, np.zeros((n, K)), w, np.full(n, np.inf),
                        np.full((n, n), np.inf), ok=False)
    Z = (Zt + inv @ (Ebar @ Tb) * (1 + 4 * _gam(n))) * (1 + 4 * _gam(n))
    return _decoupled(lam, Phi, Psi, Z, w, (WL, Y1))


def _decoupled(lam, Phi, Psi, Z, w, factors) -> BoxBound:
    """``B = (I+S)^-1 B_0 (I+S)`` bounded (item 2 of the module docstring); ``factors``
    ``(WL, Y)`` with ``Phi[k] = fl(WL @ Y[k])`` (:mod:`verification.box._box_second`)."""
    n, K = lam.size, len(Phi)
    S, res, dec = _decoupling(lam, Phi, w)
    Sbar = sum(wk * np.abs(s) for wk, s in zip(w, S, strict=True))
    Rbar = sum(wk * r for wk, r in zip(w, res, strict=True))
    Okeep = sum(wk * np.abs(np.where(dec, 0.0, P)) for wk, P in zip(w, Phi, strict=True))
    Odec = sum(wk * np.abs(np.where(dec, P, 0.0)) for wk, P in zip(w, Phi, strict=True))
    psi, P2bar, C2, Qbar, Dbar, eC2, rnd, eD = second_order(*factors, Phi, S, dec, Psi, w)
    C2, Dbar = C2 + eC2, Dbar + eD
    QZ = Qbar + Z
    CQZ = QZ @ Sbar + Sbar @ QZ
    Bs = Odec + Rbar + C2 + CQZ
    inv = _inv_bound(Sbar)
    if inv is None:
        return BoxBound(lam, np.zeros((n, K)), w, np.full(n, np.inf),
                        np.full((n, n), np.inf), ok=False)
    SC = Sbar @ (Rbar + C2 + CQZ)
    rest = Z + Rbar + CQZ + SC + _third(Sbar, inv, Bs, Dbar, SC) + rnd
    rest = rest * (1 + 16 * _gam(n))
    phi = np.stack([np.diag(P) for P in Phi], axis=1)
    off = Okeep + P2bar + rest
    np.fill_diagonal(off, 0.0)
    return BoxBound(lam=lam, phi=phi, w=w, zdiag=np.diag(rest).copy(), off=off, psi=psi,
                    coupling=_coupling(lam, Phi, w, dec))


def _third(Sbar, inv, Bs, Dbar, SC) -> np.ndarray:
    """Bound of ``|S^2 (I+S)^-1 X|``, ``X = [B_0, S] = -E_d + R + [E, S] + [Q+Z, S]``
    (``|X| <= Bs``; ``inv`` bounds ``|(I+S)^-1|``).  ``S`` commutes with ``(I+S)^-1``,
    so ``S^2 (I+S)^-1 X = S (I+S)^-1 Y`` with ``Y = S X``, ``|Y| <= Ybar = Dbar + SC``
    (``Dbar = sum_kl w_k w_l |S_k E_d,l|`` keeps the cancellation of that product; ``SC =
    Sbar (R + [E,S] + [Q+Z,S])`` bounds), and ``S (I+S)^-1 = S - S^2 + S^3 (I+S)^-1``.
    Three entrywise bounds of the same matrix, so their minimum is one:
    ``Sbar^2 inv Bs``, ``Sbar Ybar + Sbar^3 inv Bs`` and ``Sbar Ybar + Sbar^2 Ybar +
    Sbar^3 inv Ybar`` (the dense tail of ``inv`` only in the highest power)."""
    t = Sbar @ (inv @ Bs)
    a = Sbar @ t
    Y = Dbar + SC
    SY = Sbar @ Y
    b = SY + Sbar @ a                       # Sbar (Sbar t): the same product
    S2Y = Sbar @ SY
    c = SY + S2Y + Sbar @ (Sbar @ (Sbar @ (inv @ Y)))
    return np.minimum(np.minimum(a, b), c)


def _coupling(lam, Phi, w, dec) -> np.ndarray:
    """``(n, K)`` share of each parameter in the radii (:class:`BoxBound`): first order
    for the pairs left coupled, ``|Phi_k,ij| Ebar_ji / gap`` for the decoupled ones."""
    Ebar = sum(wk * np.abs(P) for wk, P in zip(w, Phi, strict=True))
    np.fill_diagonal(Ebar, 0.0)
    gap = np.abs(lam[None, :] - lam[:, None])
    fac = np.where(dec, Ebar.T / np.where(dec, gap, 1.0), 1.0)
    np.fill_diagonal(fac, 0.0)
    return np.stack([wk * np.sum(np.abs(P) * fac, axis=1) for wk, P in zip(w, Phi, strict=True)],
                    axis=1)
