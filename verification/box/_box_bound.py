r"""Rigorous eigenvalue inclusion for ``A(q)`` over a parameter box.

For an :class:`~verification.box._affine_loop.AffineLoop`
``A(q) = A_fix + P L M(q)^-1 F(q)`` and a box ``|q - c| <= w`` (entrywise), with the
eigen-decomposition ``A(c) V = V Lambda`` computed at the centre and ``W ~ V^-1``,

.. math:: V^{-1} A(q) V = \Lambda + \sum_k \delta_k \Phi_k + Z(q),
          \qquad |Z(q)| \le \bar Z \text{ entrywise, for every } q \text{ in the box,}

with ``delta = q - c`` and ``Phi_k = W P L M_c^-1 (F_k - M_k X_c) V`` the exact first
derivative.  The remainder bound (Neumann series, Horn & Johnson 1985 §5.6): with
``Minv ~ M(c)^-1``, ``M(q)^-1 F(q) = (I + H)^-1 Y``, ``H = (Minv M(c) - I) +
sum delta_k Minv M_k``, ``Y = Minv F(q)``, one has exactly

.. math:: (I+H)^{-1} Y - X_c - \textstyle\sum_k \delta_k (G_k - H_k X_c)
          = (I+H)^{-1} H^2 Y - E_c Y - H_1 \textstyle\sum_k \delta_k G_k,

and ``|(I+H)^-1| <= I + Hbar + h^2/(1-h) J`` (``h = ||Hbar||_inf < 1``, ``J`` all ones).
``W V = I + E`` is accounted for by ``V^-1 = (I+E)^-1 W``.  Every product carries a
rounding bound (midpoint-radius arithmetic, Rump 1999; the product error bound
``|fl(AB) - AB| <= gamma_k |A||B|``, Higham 2002, §3.5), so ``Zbar`` holds for the
exact matrices of the model (the floating-point FE, filter and gain data taken as exact).

References
----------
S. M. Rump, "Fast and parallel interval arithmetic", BIT 39 (1999) 534-554.
N. J. Higham, *Accuracy and Stability of Numerical Algorithms*, 2nd ed., SIAM 2002.
R. A. Horn, C. R. Johnson, *Matrix Analysis*, Cambridge 1985 (Neumann series, §5.6;
Gershgorin, §6.1).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import scipy.linalg as sla

from ._affine_loop import AffineLoop

_U = np.finfo(float).eps / 2


def _gam(k: int) -> float:
    """A safe ``gamma`` for a length-``k`` complex inner product (Higham 2002, Lemma 3.5)."""
    return 4.0 * (k + 2) * _U / (1 - 4.0 * (k + 2) * _U)


def _mul(a: np.ndarray, ea: np.ndarray | float, b: np.ndarray, eb: np.ndarray | float
         ) -> tuple[np.ndarray, np.ndarray]:
    """``(fl(a b), radius)``: ``|a_true b_true - fl(a b)| <= radius`` when
    ``|a_true - a| <= ea`` and ``|b_true - b| <= eb`` (midpoint-radius product:
    ``gamma |a||b| + ea (|b| + eb) + |a| eb``; with one radius zero its two terms are one
    product, ``|a| (gamma |b| + eb)`` or ``(gamma |a| + ea) |b|``, equal in exact
    arithmetic; the rounding of evaluating the non-negative radius, at most ``gamma``
    relative, is inside the factor ``1 + 4 gamma``)."""
    c = a @ b
    aa, ab = np.abs(a), np.abs(b)
    g = _gam(a.shape[1])
    if np.ndim(ea) and np.ndim(eb) == 0 and not np.any(eb):
        r = (g * aa + ea) @ ab                      # gamma |a||b| + ea |b|
    elif np.ndim(eb) and np.ndim(ea) == 0 and not np.any(ea):
        r = aa @ (g * ab + eb)                      # gamma |a||b| + |a| eb
    else:
        r = g * (aa @ ab)
        if np.any(ea):
            r = r + (ea @ (ab + eb) if np.ndim(ea) else ea * (np.sum(ab + eb, axis=0)))
        if np.any(eb):
            r = r + (aa @ eb if np.ndim(eb) else eb * np.sum(aa, axis=1, keepdims=True))
    return c, r * (1 + 4 * g)


def sparse_mul(S, aS, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`_mul` for an exact sparse left factor ``S`` (``aS = |S|``, both CSR):
    ``(fl(S b), gamma_m |S||b| (1 + 4 gamma_m))``, ``m`` the inner dimension (an upper
    bound of the length of every sparse inner product)."""
    g = _gam(S.shape[1])
    return np.asarray(S @ b), np.asarray(aS @ np.abs(b)) * (g * (1 + 4 * g))


def centre_parts(loop: AffineLoop, lo: np.ndarray, hi: np.ndarray):
    """``c, w, M_c, F_c, eM, eF``: a floating-point centre ``c`` and half-widths ``w``
    with ``[lo, hi]`` inside ``[c - w, c + w]`` (``w`` rounded up from
    ``max(hi - c, c - lo)``: ``c`` itself is rounded), and ``M(c)``, ``F(c)`` computed in
    floating point with entrywise radii ``eM``, ``eF`` of their rounding errors
    (``|fl(sum_j a_j x_j) - sum_j a_j x_j| <= gamma_m sum_j |a_j x_j|``, Higham 2002,
    §3.1, with the rounded offsets ``c_k - q0_k`` counted as one more operation)."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    c = 0.5 * (lo + hi)
    w = np.maximum(hi - c, c - lo)
    w = np.nextafter(w * (1 + 4 * _U), np.inf)
    Mc, Fc = loop.parts(c)
    d = np.abs(c - loop.q0) * (1 + 2 * _U)
    g = _gam(2 * len(loop.Mk) + 2)
    eM, eF = np.abs(loop.M0), np.abs(loop.F0)
    for dk, Mk, Fk in zip(d, loop.Mk, loop.Fk, strict=True):
        if Mk is not None:
            eM = eM + dk * np.abs(Mk)
        if Fk is not None:
            eF = eF + dk * np.abs(Fk)
    return c, w, Mc, Fc, g * eM, g * eF


@dataclass(frozen=True)
class BoxBound:
    """``V^-1 A(q) V = Lambda + sum delta_k Phi_k + Z``, ``|Z| <= Zbar``, on one box.

    Attributes
    ----------
    lam
        Eigenvalues of ``A(c)`` (the diagonal of ``Lambda``).
    phi
        ``(n, K)`` diagonals of ``Phi_k`` (first-order eigenvalue motion per unit delta).
    w
        Half-widths of the box.
    zdiag
        ``Zbar_ii``.
    off
        ``(n, n)`` bound on the off-diagonal entries, ``sum_k w_k |Phi_k| + Zbar``
        (diagonal set to zero).
    ok
        False when the Neumann series does not converge on this box (``h >= 1``).
    psi
        ``(n, K, K)`` second-order centre motion ``sum_kl delta_k delta_l psi_ikl``
        (:mod:`verification.box._box_taylor`), or ``None`` (first order only).
    coupling
        ``(n, K)`` share of parameter ``k`` in the radius of disk ``i`` (first order:
        ``w_k sum_j |Phi_k,ij|``; second order: ``w_k sum_j |Phi_k,ij| Ebar_ji /
        |lambda_i - lambda_j|``), or ``None``; only the choice of the axis to split
        uses it, never the proof.
    """

    lam: np.ndarray
    phi: np.ndarray
    w: np.ndarray
    zdiag: np.ndarray
    off: np.ndarray
    ok: bool = True
    psi: np.ndarray | None = None
    coupling: np.ndarray | None = None

    def quad_min(self, e: complex) -> np.ndarray:
        """Lower bound of ``Im(e sum_kl delta_k delta_l psi_ikl)`` over the box, per ``i``:
        ``sum_k min(0, a_kk w_k^2) - sum_{k<l} |a_kl + a_lk| w_k w_l`` (evaluated in
        floating point: its rounding, at most ``(8 + K + K (K - 1) / 2) U`` times
        :meth:`quad_size`, is inside :func:`rounding_slack`)."""
        if self.psi is None:
            return np.zeros(self.lam.size)
        dg, up, lo, ww = self._quad_parts
        out = np.minimum((dg * e).imag, 0.0) @ (self.w ** 2)
        return out - np.abs((up * e).imag + (lo * e).imag) @ ww

    def quad_min_many(self, e: np.ndarray) -> np.ndarray:
        """:meth:`quad_min` for each direction of the array ``e`` at once: ``(n, len(e))``
        (the same floating-point operations per direction, but for the order of the sums
        over ``k``)."""
        if self.psi is None:
            return np.zeros((self.lam.size, np.size(e)))
        dg, up, lo, ww = self._quad_parts
        e = np.asarray(e)
        out = np.einsum("ikm,k->im", np.minimum((dg[:, :, None] * e).imag, 0.0),
                        self.w ** 2)
        return out - np.einsum("ipm,p->im", np.abs((up[:, :, None] * e).imag
                                                   + (lo[:, :, None] * e).imag), ww)

    @cached_property
    def region_cache(self) -> dict:
        """Per-``theta`` direction data of :func:`verification.box._robust_box._region_parts`
        (filled there; the box is fixed)."""
        return {}

    @cached_property
    def _quad_parts(self):
        """``psi_ikk``, ``psi_ikl`` and ``psi_ilk`` for ``k < l``, and ``w_k w_l`` (the
        box is fixed: computed once for every direction of :meth:`quad_min`)."""
        k, l = np.triu_indices(self.psi.shape[1], 1)
        return (np.einsum("ikk->ik", self.psi), self.psi[:, k, l], self.psi[:, l, k],
                self.w[k] * self.w[l])

    def quad_size(self) -> np.ndarray:
        """Bound of ``|sum_kl delta_k delta_l psi_ikl|`` over the box, per ``i``."""
        if self.psi is None:
            return np.zeros(self.lam.size)
        return self._quad_size

    @cached_property
    def _quad_size(self) -> np.ndarray:
        return np.einsum("ikl,k,l->i", np.abs(self.psi), self.w, self.w)


def rounding_slack(K: int) -> float:
    """Relative allowance for the floating-point evaluation of
    :func:`verification.box._robust_box._set_min` with
    ``K`` parameters: the direction ``e`` and each product ``Im(x e)`` carry at most
    ``5 u |x|``; the sum of ``K`` linear terms ``(K + 6) u``, the ``K (K + 1) / 2``
    quadratic terms of :meth:`~verification.box._box_bound.BoxBound.quad_min` ``(8 + K +
    K (K - 1) / 2) u`` and the assembly ``3 u``, each relative to its part of the scale
    ``|lambda| + |phi| w + rho + quad_size``: in all at most ``(K^2 / 2 + K + 20) u``
    times the scale.  Doubled, and never below the ``1e-13`` used before (which it is
    up to ``K = 22``)."""
    return max(1e-13, 2.0 * (0.5 * K * K + K + 20) * _U)


def box_bound(loop: AffineLoop, lo: np.ndarray, hi: np.ndarray) -> BoxBound:
    """The rigorous decomposition of ``A(q)`` over the box ``[lo, hi]`` (module docstring)."""
    c, w, Mc, Fc, eMc, eFc = centre_parts(loop, lo, hi)
    Minv = np.linalg.inv(Mc)
    Xc = Minv @ Fc
    Ac = loop.A_fix.copy()
    Ac[loop.rows] += loop.L @ Xc
    lam, V = sla.eig(Ac)
    Wm = np.linalg.inv(V)
    n, N = Ac.shape[0], Mc.shape[0]
    K = len(loop.Mk)
    # E = W V - I and the spectrum residual D0 = W A_c V - Lambda (A_c with its own error)
    WV, eWV = _mul(Wm, 0.0, V, 0.0)
    Ebar = np.abs(WV - np.eye(n)) + eWV
    Ec_, eEc = _mul(Minv, 0.0, Mc, 0.0)
    Hc = (np.abs(Ec_ - np.eye(N)) + eEc + 2 * _U * np.abs(Ec_)   # |Minv M(c) - I|
          + np.abs(Minv) @ eMc * (1 + 4 * _gam(N)))
    X, eX = _mul(Minv, 0.0, Fc, eFc)
    WL, eWL = _mul(Wm[:, loop.rows], 0.0, loop.L, 0.0)
    XV, eXV = _mul(X, eX, V, 0.0)
    WfV, eWfV = _mul(*_mul(Wm, 0.0, loop.A_fix, 0.0), V, 0.0)
    T1, eT1 = _mul(WL, eWL, XV, eXV)
    D0 = WfV + T1 - np.diag(lam)
    Zbar = np.abs(D0) + eWfV + eT1 + 2 * _U * (np.abs(WfV) + np.abs(T1))
    phi = np.zeros((n, K), complex)
    coup = np.zeros((n, K))
    off = np.zeros((n, n))
    H1 = np.zeros((N, N))
    GV = np.zeros((N, n))
    for k in range(K):
        Mk, Fk = loop.Mk[k], loop.Fk[k]
        Y, eY = np.zeros((N, n), complex), np.zeros((N, n))
        if Fk is not None:
            FV, eFV = _mul(Fk, 0.0, V, 0.0)
            G, eG = _mul(Minv, 0.0, FV, eFV)
            Y, eY = Y + G, eY + eG
            GV += w[k] * (np.abs(G) + eG)
        if Mk is not None:
            Hk, eHk = _mul(Minv, 0.0, Mk, 0.0)
            HX, eHX = _mul(Hk, eHk, XV, eXV)
            Y, eY = Y - HX, eY + eHX
            H1 += w[k] * (np.abs(Hk) + eHk)
        Ph, ePh = _mul(WL, eWL, Y, eY)
        phi[:, k] = np.diag(Ph)
        off += w[k] * np.abs(Ph)
        coup[:, k] = w[k] * (np.abs(Ph).sum(axis=1) - np.abs(phi[:, k]))
        Zbar += w[k] * ePh
    Hbar = (Hc + H1) * (1 + 4 * _U * N)
    h = float(np.max(np.sum(Hbar, axis=1)))
    if not h < 0.5:
        return BoxBound(lam, phi, w, np.full(n, np.inf), np.full((n, n), np.inf), ok=False)
    # remainder R V: |R V| <= Nb Hbar Hbar YVbar + Hc YVbar + H1 GV
    YV = (np.abs(XV) + eXV) + GV
    t = Hbar @ (Hbar @ YV)
    t = t + Hbar @ t + (h * h / (1 - h)) * np.sum(t, axis=0, keepdims=True)
    RV = (t + Hc @ YV + H1 @ GV) * (1 + 8 * _gam(N))
    Zbar += (np.abs(WL) + eWL) @ RV * (1 + 4 * _gam(N))
    # |T| bound and the (I+E)^-1 E term
    Tb = np.abs(np.diag(lam)) + Zbar + off
    e = float(np.max(np.sum(Ebar, axis=1)))
    if not e < 0.5:
        return BoxBound(lam, phi, w, np.full(n, np.inf), np.full((n, n), np.inf), ok=False)
    ET = Ebar @ Tb
    ET = ET + (e * e / (1 - e)) * np.sum(Tb, axis=0, keepdims=True)
    Zbar = (Zbar + ET * (1 + 4 * _gam(n))) * (1 + 4 * _gam(n))
    zdiag = np.diag(Zbar).copy()
    off = off + Zbar
    np.fill_diagonal(off, 0.0)
    return BoxBound(lam=lam, phi=phi, w=w, zdiag=zdiag, off=off, coupling=coup)
