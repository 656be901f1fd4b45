"""Rigorous values and segment bounds of a modal return difference (modal Nyquist certificate).

For a structure whose plant is exactly modal (no viscoelastic term, ``Phi' C Phi``
diagonal) the loop transfer of a design with channels ``(d_k, alpha_k)`` and gain ``G*``
(``m`` inputs x ``p`` channels) is ``P(s) = H(s) T(s)`` with::

    T_kl(s) = sum_j a_kjl g_j(s),   a_kjl = Phi[d_k, j] (Phi' D)[j, l],
    g_j(s) = 1 / ((s - p_j)(s - conj p_j)),   p_j = -c_j/2 + i sqrt(w_j^2 - c_j^2/4),

``c_j = (Phi' C Phi)_jj = 2 z_j w_j``, ``w_j^2 = (Phi' K Phi)_jj``, and ``H = diag(h_k)``
with ``h_k(s) = s^alpha_k`` (principal branch; the **ideal** loop) or the channel's
realised filter (the **realised** loop): ``s^e * gain * prod_i (kappa_i + rho_i/(s - pi_i))``
with ``e = 1`` for a velocity-driven channel, Oustaloup sections ``(s - z)/(s - p) =
1 + (p - z)/(s - p)`` and roll-off lags ``w/(s + w) = 0 + w/(s + w)``, exactly the transfer
function of the state-space cascade of :mod:`fsf_opt.realised.realisation` (the same
floating-point ``rho = p - z``).  The return difference is ``f(s) = det(I_m + G* P(s))``.

Everything here is evaluated on a ray ``s = r e^{i theta}``.  The bounds, for a radial
segment ``[r_a, r_b]`` (length ``L``) and a base point ``s_0`` (either end):

* ``|g_j(s) - g_j(s_0)| <= L sup |g_j'|`` and ``|g_j'(s)| = |2 s + c_j| |g_j(s)|^2 <=
  (2 r_b + c_j) / (d_p d_q)^2`` with ``d_p, d_q`` the distances of ``p_j``, ``conj p_j`` to
  the segment, so ``|T_kl(s) - T_kl(s_0)| <= L sum_j |a_kjl| (2 r_b + c_j)/(d_p d_q)^2``;
* ``|s^alpha - s_0^alpha| <= r_b^alpha - r_a^alpha`` on a ray (same argument); a
  factor ``kappa + rho/(s - pi)`` moves by at most ``|rho| L / (d_pi |s_0 - pi|)``; a
  product moves by at most ``prod(|x_i| + d_i) - prod |x_i|`` (telescoping);
* ``|det(X + E) - det X| <= (||X|| + ||E||)^m - ||X||^m`` (spectral norm, Ipsen and Rehman
  2008, Cor. 2.14), with ``||.||_2 <= ||.||_F`` and ``|(Y E)_il| <= sum_k |Y_ik| |E_kl|``.
  It is applied to ``Z F(s)`` with ``Z`` the computed inverse of ``F(s_0) = I + G* P(s_0)``
  (any ``Z`` will do: ``det Z`` cancels): with ``e0 >= ||Z F(s_0) - I||`` and ``kappa >=
  ||Z G* (P(s) - P(s_0))||``, ``|f(s) - f(s_0)| < |f(s_0)|`` follows from ``(1 + e0 +
  kappa)^m - (1 + e0)^m < (1 - e0)^m``.  Preconditioning matters: near a resonance
  ``G* P`` is dominated by one rank-one modal term, ``F`` is ill-conditioned, and the bound
  applied to ``F`` itself needed ten times more segments (a 16-mode beam: 22764 vs 2252).

Floating point is accounted for explicitly: the computed ``T`` carries the radius
``eta * sum_j |a_kjl| |g_j|`` with ``eta = 2 (N + 6) u + 10 u (1 + max_j (r + w_j)^2 |g_j|)``
(summation of ``N`` terms, plus the relative error of each ``g_j`` from the subtractions
``s - p_j``), each channel factor its own first-order radius, the determinant of an
``m x m`` matrix ``16 m^2 u ||F||^m`` (LU with partial pivoting, ``m`` small); every
bound is further multiplied by
``1 + SLACK`` (``SLACK = 1e-9``, far above the ``~N u ~ 1e-13`` rounding of the bound
sums themselves).  The modal basis ``Phi`` (``eigh``) is taken as exact; its residual is
recorded by :mod:`verification.nyquist._nyquist_cert`.

Tail: for ``|s| >= R > max(w_j, |pi_i|)`` every factor bound (``|kappa| + |rho|/(|s| - |pi|)``,
``|s|^e / (|s| - w_j)^2`` with ``e < 2``) decreases in ``|s|``, so ``||G* P(s)|| <=
tail_norm(R)`` for all ``|s| >= R``, whatever ``arg s``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

#: Unit roundoff of float64.
U = np.finfo(float).eps / 2
#: Relative slack multiplied into every bound (module docstring).
SLACK = 1e-9
#: Rows (points or segments) per chunk of the points x modes arrays.
CHUNK = 1024


@dataclass(frozen=True, kw_only=True)
class ModalLoop:
    """The data of ``f(s) = det(I + G* H(s) T(s))`` (module docstring).

    Attributes
    ----------
    kind : {"ideal", "realised"}
    w, c : ndarray, shape (N,)
        ``sqrt((Phi'K Phi)_jj)`` and ``(Phi'C Phi)_jj``.
    poles : ndarray of complex, shape (N,)
        The upper plant poles ``p_j``.
    weights : ndarray, shape (N, p*m)
        ``a_kjl`` at column ``k*m + l``.
    gain : ndarray, shape (m, p)
    alpha : ndarray, shape (p,)
        Channel orders (the ideal loop's ``s^alpha``).
    factors : tuple
        Realised loop: per channel ``(e, gain, kappa, rho, pi)`` (arrays over factors).
    n_states : int
        State dimension of the loop this stands for.
    """

    kind: str
    w: np.ndarray
    c: np.ndarray
    poles: np.ndarray
    weights: np.ndarray
    gain: np.ndarray
    alpha: np.ndarray
    factors: tuple = ()
    n_states: int = 0
    info: dict = field(default_factory=dict)

    @property
    def p(self) -> int:
        """Number of channels."""
        return self.gain.shape[1]

    @property
    def m(self) -> int:
        """Number of inputs."""
        return self.gain.shape[0]

    def filter_poles(self) -> np.ndarray:
        """Moduli of every realised filter pole (empty for the ideal loop)."""
        if not self.factors:
            return np.zeros(0)
        return np.concatenate([np.abs(f[4]) for f in self.factors] + [np.zeros(0)])


def _grow(x: np.ndarray, d: np.ndarray) -> np.ndarray:
    """``prod(x + d) - prod(x)`` along the last axis (``x, d >= 0``), without the
    cancellation of the direct difference when ``d << x``."""
    pos = np.all(x > 0, axis=-1)
    xs = np.where(x > 0, x, 1.0)
    direct = np.prod(x + d, axis=-1) - np.prod(x, axis=-1)
    with np.errstate(over="ignore", invalid="ignore"):
        rel = np.prod(x, axis=-1) * np.expm1(np.sum(np.log1p(d / xs), axis=-1))
    return np.where(pos, rel, direct)


def _det_grow(nu: np.ndarray, e: np.ndarray, m: int) -> np.ndarray:
    """``(nu + e)^m - nu^m`` for ``nu, e >= 0``."""
    return _grow(np.repeat(nu[..., None], m, -1), np.repeat(e[..., None], m, -1))


def channel_values(loop: ModalLoop, r: np.ndarray, theta: float
                   ) -> tuple[np.ndarray, np.ndarray]:
    """``(h, err)`` of every channel at ``s = r e^{i theta}``, shape ``(len(r), p)``:
    computed values and a bound on their rounding error."""
    r = np.asarray(r, float)
    if loop.kind == "ideal":
        a = loop.alpha[None, :]
        h = r[:, None] ** a * np.exp(1j * a * theta)
        return h, 4 * U * np.abs(h)
    s = r * np.exp(1j * theta)
    hs, errs = [], []
    for e, g, kappa, rho, pi in loop.factors:
        val = g * (s if e else np.ones_like(s))
        rel = np.full(s.shape, (2 + e) * U)
        if pi.size:
            den = s[:, None] - pi[None, :]
            q = rho[None, :] / den
            phi = kappa[None, :] + q
            rel = rel + np.sum(4 * U + np.abs(q) / np.abs(phi)
                               * (U * (r[:, None] + np.abs(pi)) / np.abs(den) + 4 * U), axis=1)
            val = val * np.prod(phi, axis=1)
        hs.append(val)
        errs.append(rel * np.abs(val))
    return np.stack(hs, axis=1), np.stack(errs, axis=1)


def channel_variation(loop: ModalLoop, ra: np.ndarray, rb: np.ndarray, theta: float,
                      r0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(hmax0, dh)``, shape ``(nseg, p)``: a bound on ``|h_k(s_0)|`` (true value) and on
    ``sup |h_k(s) - h_k(s_0)|`` over the radial segment ``[ra, rb]``, base ``s_0 = r0 e^{i
    theta}`` (``r0`` is ``ra`` or ``rb``)."""
    L = rb - ra
    if loop.kind == "ideal":
        a = loop.alpha[None, :]
        h0 = r0[:, None] ** a * (1 + 8 * U)
        return h0, (rb[:, None] ** a - ra[:, None] ** a) * (1 + SLACK) + 8 * U * h0
    s0 = r0 * np.exp(1j * theta)
    rot = np.exp(-1j * theta)
    h0s, dhs = [], []
    for e, g, kappa, rho, pi in loop.factors:
        xs = [np.full(r0.shape, g)]
        ds = [np.zeros(r0.shape)]
        if e:
            xs.append(r0.copy())
            ds.append(L.copy())
        if pi.size:
            pr = pi[None, :] * rot                      # the pole in ray coordinates
            tc = np.clip(pr.real, ra[:, None], rb[:, None])
            dseg = np.hypot(pr.real - tc, pr.imag)
            den0 = np.abs(s0[:, None] - pi[None, :])
            phi0 = np.abs(kappa[None, :] + rho[None, :] / (s0[:, None] - pi[None, :]))
            phi0 = phi0 * (1 + 8 * U) + 8 * U * np.abs(rho[None, :]) / den0 \
                * (1 + (r0[:, None] + np.abs(pi)) / den0)
            xs += list(phi0.T)
            ds += list((np.abs(rho)[None, :] * L[:, None] / (dseg * den0)).T)
        x, d = np.stack(xs, -1), np.stack(ds, -1)
        h0s.append(np.prod(x, axis=-1))
        dhs.append(_grow(x, d) * (1 + SLACK))
    return np.stack(h0s, 1), np.stack(dhs, 1)


def modal_values(loop: ModalLoop, r: np.ndarray, theta: float
                 ) -> tuple[np.ndarray, np.ndarray]:
    """``(T, errT)`` at ``s = r e^{i theta}``: shape ``(len(r), p*m)`` (module docstring)."""
    W = loop.weights
    Wa = np.abs(W)
    N = loop.w.size
    T = np.empty((r.size, W.shape[1]), complex)
    err = np.empty((r.size, W.shape[1]))
    for i in range(0, r.size, CHUNK):
        rr = r[i:i + CHUNK]
        s = (rr * np.exp(1j * theta))[:, None]
        g = 1.0 / ((s - loop.poles[None, :]) * (s - np.conj(loop.poles)[None, :]))
        T[i:i + CHUNK] = (g.real @ W) + 1j * (g.imag @ W)
        ga = np.abs(g)
        eta = 2 * (N + 6) * U + 10 * U * (1 + np.max((rr[:, None] + loop.w) ** 2 * ga, axis=1))
        err[i:i + CHUNK] = eta[:, None] * (ga @ Wa)
    return T, err


def modal_variation(loop: ModalLoop, ra: np.ndarray, rb: np.ndarray, theta: float
                    ) -> np.ndarray:
    """Bound on ``sup |T(s) - T(s_0)|`` over each radial segment, shape ``(nseg, p*m)``."""
    Wa = np.abs(loop.weights)
    rot = np.exp(-1j * theta)
    pu, pl = loop.poles * rot, np.conj(loop.poles) * rot
    out = np.empty((ra.size, Wa.shape[1]))
    for i in range(0, ra.size, CHUNK):
        a, b = ra[i:i + CHUNK, None], rb[i:i + CHUNK, None]
        dp = np.hypot(pu.real - np.clip(pu.real, a, b), pu.imag)
        dq = np.hypot(pl.real - np.clip(pl.real, a, b), pl.imag)
        D = (2 * b + loop.c) / (dp * dq) ** 2
        out[i:i + CHUNK] = (b - a) * (D @ Wa)
    return out * (1 + SLACK)


def _gain_norm(Gabs: np.ndarray, X: np.ndarray, m: int, p: int) -> np.ndarray:
    """``|| |G| X ||_F`` for nonnegative ``X`` of shape ``(n, p*m)`` (channel-major)."""
    Y = np.einsum("ik,nkl->nil", Gabs, X.reshape(-1, p, m))
    return np.sqrt(np.sum(Y * Y, axis=(1, 2)))


@dataclass(frozen=True)
class PointValues:
    """Values at points of a ray: ``f`` and its rounding radius ``rad``; ``ZG`` a bound on
    ``|Z G*|`` for ``Z ~ F^-1`` (computed inverse of ``F = I + G* P``) and ``e0`` a bound on
    ``||Z F - I||_F`` for the true ``F``; the modal part ``T`` and its radius ``errT``."""

    f: np.ndarray
    rad: np.ndarray
    ZG: np.ndarray
    e0: np.ndarray
    T: np.ndarray
    errT: np.ndarray


def point_values(loop: ModalLoop, r: np.ndarray, theta: float) -> PointValues:
    """:class:`PointValues` at ``s = r e^{i theta}``."""
    m, p = loop.m, loop.p
    h, eh = channel_values(loop, r, theta)
    T, eT = modal_values(loop, r, theta)
    hh = np.repeat(h, m, axis=1)
    ehh = np.repeat(eh, m, axis=1)
    P = hh * T
    errP = np.abs(hh) * eT + ehh * (np.abs(T) + eT) + 2 * U * np.abs(P)
    F = np.eye(m)[None] + np.einsum("ik,nkl->nil", loop.gain, P.reshape(-1, p, m))
    Gabs = np.abs(loop.gain)
    er = _gain_norm(Gabs, errP, m, p) * (1 + SLACK) + (p + 2) * U * _gain_norm(
        Gabs, np.abs(P), m, p) + 2 * U
    f = np.linalg.det(F) if m > 1 else F[:, 0, 0]
    nu = _fro(F) * (1 + 4 * U * (m + 2))
    rad = (_det_grow(nu, er, m) + 16 * m * m * U * (nu + er) ** m) * (1 + SLACK)
    good = np.isfinite(f) & (f != 0)
    Z = np.zeros_like(F)
    Z[good] = np.linalg.inv(F[good])
    Za = np.abs(Z)
    ZG = np.abs(Z @ loop.gain) + (p + 2) * U * (Za @ Gabs)
    e0 = (_fro(Z @ F - np.eye(m)) * (1 + 4 * U * (m + 2)) + (m + 2) * U * _fro(Za @ np.abs(F))
          + _fro(Z) * er) * (1 + SLACK)
    e0 = np.where(good, e0, np.inf)
    return PointValues(f=f, rad=rad, ZG=ZG, e0=e0, T=T, errT=eT)


def _fro(X: np.ndarray) -> np.ndarray:
    """Frobenius norms of a stack of matrices."""
    return np.sqrt(np.sum(np.abs(X) ** 2, axis=(-2, -1)))


def segment_ok(loop: ModalLoop, r: np.ndarray, vals: PointValues, idx: np.ndarray,
               theta: float) -> tuple[np.ndarray, np.ndarray]:
    """Test the segments ``[r[i], r[i+1]]``, ``i`` in ``idx``: ``|f(s) - f(s_0)| < |f(s_0)|``
    proved from either end ``s_0``.

    With ``Z ~ F(s_0)^-1``, ``e0 >= ||Z F(s_0) - I||`` and ``kappa >= ||Z G* (P(s) -
    P(s_0))||`` the determinant bound gives ``|det Z| |f(s) - f(s_0)| <= (1 + e0 +
    kappa)^m - (1 + e0)^m`` and ``|det Z| |f(s_0)| >= (1 - e0)^m``.  Returns ``(ok,
    ratio)``, ``ratio`` the quotient of the two at the better end (< 1 means proved).
    """
    m, p = loop.m, loop.p
    ra, rb = r[idx], r[idx + 1]
    dT = modal_variation(loop, ra, rb, theta)
    best = np.full(idx.size, np.inf)
    for j in (idx, idx + 1):
        h0, dh = channel_variation(loop, ra, rb, theta, r[j])
        h0, dh = np.repeat(h0, m, axis=1), np.repeat(dh, m, axis=1)
        T0 = np.abs(vals.T[j]) + vals.errT[j]
        dP = ((h0 * dT + dh * T0 + dh * dT) * (1 + SLACK)).reshape(-1, p, m)
        kappa = _fro(np.einsum("nik,nkl->nil", vals.ZG[j], dP)) * (1 + SLACK)
        e0 = vals.e0[j]
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            ratio = _det_grow(1 + e0, kappa, m) * (1 + SLACK) / (1 - e0) ** m
        ratio = np.where(np.isfinite(ratio) & (e0 < 1), ratio, np.inf)
        best = np.minimum(best, ratio)
    return best < 1.0 - 1e-9, best


def tail_norm(loop: ModalLoop, R: float) -> float:
    """A bound on ``||G* P(s)||_2`` valid for every ``|s| >= R`` (module docstring);
    ``inf`` when ``R`` does not exceed every plant and filter pole modulus."""
    wmax = float(np.max(loop.w)) * (1 + 1e-9)
    fp = loop.filter_poles()
    if R <= wmax or (fp.size and R <= float(np.max(fp)) * (1 + 1e-9)):
        return float("inf")
    if loop.kind == "ideal":
        hb = R ** loop.alpha
    else:
        hb = np.array([g * R**e * np.prod(np.abs(kappa) + np.abs(rho) / (R - np.abs(pi)))
                       for e, g, kappa, rho, pi in loop.factors])
    tb = (1.0 / (R - loop.w * (1 + 1e-9)) ** 2) @ np.abs(loop.weights)
    Pb = np.repeat(hb, loop.m) * tb
    return float(_gain_norm(np.abs(loop.gain), Pb[None], loop.m, loop.p)[0]) * (1 + 1e-6)
