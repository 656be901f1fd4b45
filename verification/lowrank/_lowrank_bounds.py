"""Rigorous helpers of the low-rank box proof: controller variation along a radial
segment, exact power-of-two equilibration, the permanent bound of a determinant
perturbation, guarded inverses (:mod:`verification.lowrank._lowrank_cells`)."""

from __future__ import annotations

import numpy as np

from ..nyquist import SLACK, U, channel_variation


def _seg_distance(points: np.ndarray, ra: np.ndarray, rb: np.ndarray, theta: float
                  ) -> np.ndarray:
    """Distances ``(n, k)`` from the radial segments ``[ra, rb] e^{i theta}`` to points."""
    pr = points[None, :] * np.exp(-1j * theta)
    tc = np.clip(pr.real, ra[:, None], rb[:, None])
    return np.hypot(pr.real - tc, pr.imag)


def controller_variation(ch, ra, rb, theta, r0, h0abs):
    """``sup |h_c(s) - h_c(s_0)|`` over the radial segments ``[ra, rb] e^{i theta}``,
    ``s_0 = r0 e^{i theta}``, ``h0abs >= |h_c(s_0)|``: shape ``(n, p)``.

    Realised channels ``h = g s^e prod phi_i`` through the logarithmic derivative: for
    ``phi = kappa + rho/(s - pi)`` it is ``1/(s - z) - 1/(s - pi)`` (zero ``z = pi -
    rho/kappa``), at most ``|rho/kappa| / (d_z d_pi)`` on the segment (``1/d_pi`` when
    ``kappa = 0``), so ``|h~(s)/h~(s_0) - 1| <= e^Lam - 1`` with ``Lam`` the largest
    distance from ``s_0`` on the segment times the sum of those bounds.  The telescoping
    product bound of :func:`verification.nyquist._nyquist_bounds.channel_variation` grows like
    ``(1 + d)^k`` over ``k`` sections; this one like the true ``alpha L / r``."""
    if ch.kind == "ideal":
        return channel_variation(ch, ra, rb, theta, r0)[1]
    L = np.maximum(rb - r0, r0 - ra)                  # farthest point from s_0
    out = []
    for c, (e, _g, kappa, rho, pi) in enumerate(ch.factors):
        lam = np.zeros(ra.shape)
        if pi.size:
            dp = _seg_distance(pi.astype(complex), ra, rb, theta)
            zero = kappa != 0
            z = np.where(zero, pi - rho / np.where(zero, kappa, 1.0), 0.0)
            dz = _seg_distance(z.astype(complex), ra, rb, theta)
            rate = np.where(zero[None], np.abs(rho / np.where(zero, kappa, 1.0))[None]
                            / (dz * dp), 1.0 / dp)
            lam = L * np.sum(rate, axis=1) * (1 + SLACK)
        base = h0abs[:, c] / (r0 if e else 1.0)                 # |h~(s_0)|
        grow = np.expm1(lam)
        dh = base * (L * np.exp(lam) + r0 * grow) if e else base * grow
        out.append(dh * (1 + SLACK) + 8 * U * h0abs[:, c])
    return np.stack(out, axis=1)


def equilibrate(B: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Power-of-two row and column scalings ``(rs, cs, rs B cs)`` (exact in floating
    point) that bring every row and column maximum of a stack of matrices near 1."""
    def pow2(x):
        _, e = np.frexp(np.where(x > 0, x, 1.0))          # x = m 2^e, m in [1/2, 1)
        return np.ldexp(1.0, -e)

    rs = pow2(np.max(np.abs(B), axis=-1))
    B1 = B * rs[..., None]
    cs = pow2(np.max(np.abs(B1), axis=-2))
    return rs, cs, B1 * cs[..., None, :]


def permanent_excess(Y: np.ndarray) -> np.ndarray:
    """``perm(I + Y) - 1`` (plus its rounding) for a stack of nonnegative ``n x n``
    matrices, by Ryser's formula.

    It bounds ``|det(I + X) - 1|`` for every ``|X| <= Y`` (entrywise): ``det(I + X)`` is
    the sum of the principal minors of ``X`` and ``|det X_S| <= perm(|X_S|) <=
    perm(Y_S)``.  Sharp for perturbations concentrated in a few rows (a rank-one ``X`` in
    one row moves the determinant by its diagonal entry only), where ``(1 + ||X||)^n - 1``
    loses a factor ``n``.
    """
    n = Y.shape[-1]
    subs = np.array([[(k >> j) & 1 for j in range(n)] for k in range(1, 2 ** n)], float)
    sign = (-1.0) ** (n - subs.sum(axis=1))
    A = Y + np.eye(n)
    with np.errstate(over="ignore", invalid="ignore"):
        terms = np.prod(A @ subs.T, axis=-2)                          # (..., 2^n - 1)
        perm = terms @ sign
        err = (4 * n + 2 ** n) * U * np.sum(np.abs(terms), axis=-1)   # products, sum
    out = perm - 1 + err
    return np.where(np.all(np.isfinite(Y), axis=(-2, -1)), np.maximum(out, 0), np.inf)


def safe_inv(A: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Inverses of a stack of matrices and a flag per matrix (``False``: singular, the
    inverse is then the identity and must not be used)."""
    try:
        return np.linalg.inv(A), np.ones(A.shape[:-2], bool)
    except np.linalg.LinAlgError:
        flat = A.reshape(-1, *A.shape[-2:])
        out = np.empty_like(flat)
        ok = np.ones(flat.shape[0], bool)
        eye = np.eye(A.shape[-1])
        for i, a in enumerate(flat):
            try:
                out[i] = np.linalg.inv(a)
            except np.linalg.LinAlgError:
                out[i], ok[i] = eye, False
        return out.reshape(A.shape), ok.reshape(A.shape[:-2])
