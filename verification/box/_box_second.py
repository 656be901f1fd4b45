r"""The second-order products of the decoupled box bound, through the low-rank factors.

:func:`verification.box._box_taylor.taylor_bound` needs, for every pair ``k, l`` of
parameters, the ``n x n`` products ``[Phi_k, S_l] = Phi_k S_l - S_l Phi_k`` and
``S_k off_dec(Phi_l)`` (the diagonal of their sum with ``Psi_kl`` is the second-order
centre motion ``psi``; their weighted moduli enter the radii).  The parameters enter
``A(q)`` only through the ``N`` rows of ``M(q)^-1 F(q)``, so every first derivative is a
product of an ``n x N`` and an ``N x n`` factor, ``Phi_k = fl(WL Y_k)`` (``WL = W P L``,
``Y_k = Y1_k V``; rank at most ``N``, e.g. 22 at ``n = 88``), and

* ``Phi_k S_l`` is evaluated as ``WL (Y_k S_l)`` and ``S_l Phi_k`` as ``(S_l WL) Y_k``:
  ``2 N n^2`` operations instead of ``n^3``;
* ``S_k off_dec(Phi_l) = S_k Phi_l - S_k keep(Phi_l)``, where ``keep(Phi_l)`` holds the
  entries of ``Phi_l`` that are not decoupled (its diagonal and the few clustered
  pairs): ``S_k Phi_l`` is one of the products above, ``S_k keep(Phi_l)`` a column
  scaling plus a product over the few rows and columns of clustered pairs.

**Rounding.**  ``Phi_k`` is the floating-point matrix of the model (taken as exact, its
own error is bounded in ``Zbar`` by the caller), but ``WL Y_k`` differs from it by at
most ``g |WL| |Y_k|`` (``g = gamma_m``, ``m = max(n, N) + 2``, Higham 2002, §3.5).  So,
with ``T = fl(Y_k S_l)``, ``|fl(WL T) - Phi_k S_l| <= g |WL||T| + g |WL||Y_k||S_l| + g
|WL||Y_k||S_l|`` and ``|T| <= (1 + g)|Y_k||S_l|``: at most ``G |WL||Y_k||S_l|`` with
``G = 3 g (1 + g)``; the same for ``S_l Phi_k`` (``G |S_l||WL||Y_k|``).  The column
scaling and the clustered product of ``S_k keep(Phi_l)`` are inner products of at most
``n + 1`` terms: ``g |S_k||keep(Phi_l)|``.  Each subtraction or addition of complex
numbers errs by at most ``U`` times the modulus of its exact result, which is bounded by
the moduli of its operands (each at most ``1 + G`` times its bound).  Summed over
``k, l`` with the weights ``w_k w_l`` all these bounds are bilinear, so their sums are
closed-form products of ``|WL|``, ``Ybar = sum_k w_k |Y_k|``, ``Sbar = sum_l w_l |S_l|``
and ``Kbar = sum_l w_l |keep(Phi_l)|``, evaluated in floating point with the factor
``1 + 8 gamma_{n+K}`` (sums of non-negative products ``n + K`` operations deep).

Unlike the direct products (before this module), the radius of ``C2`` (the bound of
``sum w_k w_l |[Phi_k, S_l]|`` used by the third-order terms) holds the product
rounding as well as that of the subtraction.
"""

from __future__ import annotations

import numpy as np

from ._box_bound import _U, _gam


def second_order(WL: np.ndarray, Y: list, Phi: list, S: list, dec: np.ndarray, Psi: dict,
                 w: np.ndarray):
    """Second-order centre motion and bounds, with their rounding radii.

    Parameters
    ----------
    WL, Y
        The factors: ``Phi[k]`` is ``fl(WL @ Y[k])`` (``n x N`` and ``N x n``).
    Phi, S, dec
        The first derivatives, the decoupling matrices and the mask of the decoupled
        pairs (:func:`verification.box._box_taylor._decoupling`).
    Psi
        ``{(k, l): Psi_kl}`` (absent pairs are zero).
    w
        The half-widths of the box.

    Returns
    -------
    tuple
        ``psi`` (``(n, K, K)``, the diagonals of ``p2_kl = [Phi_k, S_l] + S_k
        off_dec(Phi_l) + Psi_kl`` as computed), the weighted sums of ``|p2_kl|``,
        ``|[Phi_k, S_l]|``, ``|Psi_kl|``, ``|S_k off_dec(Phi_l)|`` (``P2bar, C2, Qbar,
        Dbar``, of the computed values) and the radii ``eC2, rnd, eD``: ``C2 + eC2`` and
        ``Dbar + eD`` bound the exact sums, ``rnd`` bounds ``sum w_k w_l |p2_kl -
        fl(p2_kl)|`` (module docstring).
    """
    n, K = Phi[0].shape[0], len(Phi)
    # every product in the layout [i, l, j] (rows of one k side by side, contiguous)
    Sh = np.concatenate(S, axis=1)                     # n x Kn: [S_0 .. S_K-1]
    SW = np.stack(S, axis=1).reshape(n * K, n) @ WL    # (n K) x N: [(i, l)] = (S_l WL)_i
    kd = ~dec
    np.fill_diagonal(kd, False)                        # clustered pairs (off the diagonal)
    rows, cols = np.flatnonzero(kd.any(axis=1)), np.flatnonzero(kd.any(axis=0))
    dg = np.stack([np.diag(P) for P in Phi])           # [l, j] = (Phi_l)_jj
    ww_all = np.outer(w, w)
    psi = np.zeros((n, K, K), complex)
    P2bar, C2, Qbar, Dbar = (np.zeros((n, n)) for _ in range(4))
    zero = np.zeros((n, n), complex)
    ii = np.arange(n)
    # all S_l Phi_k at once: BB[i, l, k, j] = (S_l Phi_k)_ij; work arrays reused for
    # every k (fresh large temporaries cost page faults)
    BB = (SW @ np.concatenate(Y, axis=1)).reshape(n, K, K, n)
    T = np.empty((Y[0].shape[0], K * n), complex)
    A, D = np.empty((n, K * n), complex), np.empty((n, K, n), complex)
    R = np.empty((n, K, n))
    a3 = A.reshape(n, K, n)
    for k in range(K):
        ww = ww_all[k]
        np.matmul(WL, np.matmul(Y[k], Sh, out=T), out=A)      # a3[:, l] = Phi_k S_l
        a3 -= BB[:, :, k, :]                                  # [Phi_k, S_l]
        np.multiply(S[k][:, None, :], dg[None, :, :], out=D)  # S_k diag(Phi_l)
        np.subtract(BB[:, k], D, out=D)                       # S_k Phi_l - S_k diag(Phi_l)
        if rows.size:
            sub = S[k][:, rows]
            for l in range(K):
                D[:, l, cols] -= sub @ np.where(kd, Phi[l], 0.0)[np.ix_(rows, cols)]
        C2 += ww @ np.abs(a3, out=R)
        Dbar += ww @ np.abs(D, out=R)
        a3 += D                                               # p2 (without Psi)
        if any((k, l) in Psi for l in range(K)):
            ps = np.stack([Psi.get((k, l), zero) for l in range(K)], axis=1)
            a3 += ps
            Qbar += ww @ np.abs(ps, out=R)
        P2bar += ww @ np.abs(a3, out=R)
        psi[:, k, :] = a3[ii, :, ii]
    eC2, rnd, eD = _rounding(WL, Y, S, Phi, dec, Qbar, w)
    return psi, P2bar, C2, Qbar, Dbar, eC2, rnd, eD


def _rounding(WL, Y, S, Phi, dec, Qbar, w):
    """``eC2, rnd, eD`` of :func:`second_order` in closed form (module docstring)."""
    n, N, K = WL.shape[0], WL.shape[1], len(Phi)
    g = _gam(max(n, N) + 2)
    G = 3 * g * (1 + g)
    up = 1 + 8 * _gam(n + K)
    aWL = np.abs(WL)
    Ybar = sum(wk * np.abs(y) for wk, y in zip(w, Y, strict=True))
    Sbar = sum(wk * np.abs(s) for wk, s in zip(w, S, strict=True))
    Kbar = sum(wk * np.abs(np.where(dec, 0.0, P)) for wk, P in zip(w, Phi, strict=True))
    PS = aWL @ (Ybar @ Sbar)                  # bounds sum ww |WL||Y_k||S_l|
    SP = (Sbar @ aWL) @ Ybar                  # bounds sum ww |S_l||WL||Y_k|
    SK = Sbar @ Kbar                          # bounds sum ww |S_k||keep(Phi_l)|
    grow = 1 + G
    # |comm| <= |a| + |b|: products (G) and the subtraction (U, of operands <= grow x)
    eC2 = (G + 2 * _U * grow) * (PS + SP)
    # d = S_k Phi_l - S_k keep(Phi_l): products (G SP, g SK) and the subtraction
    eD = G * SP + g * SK + 2 * _U * grow * (SP + SK)
    # p2 = (comm + d) + Psi: errors of comm and d, two additions of bounded operands
    rnd = eC2 + eD + 2 * _U * grow * (2 * (PS + SP) + 2 * (SP + SK) + Qbar)
    return eC2 * up, rnd * up, eD * up
