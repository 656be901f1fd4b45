"""Zero exclusion of the scaled-time return difference on cells (segment x sub-box).

With the data of :class:`verification.lowrank._lowrank_model.LowRankLoop`, the closed-loop poles
of a parameter point are the zeros of ``det(D(s) + X Theta Y(s)')`` with ``D`` diagonal
(the modes) and a low rank ``nc = nK + nM + m``; away from the zeros of ``D`` (open-loop
poles, all damped more than the floor) they are the zeros of ``f(s) = det(I + Theta
Y(s)' D(s)^-1 X)``.  A **cell** is a radial segment ``[r_a, r_b] e^{i theta}`` of the
boundary ray times a physical sub-box; it is proved when ``f`` has no zero on it for any
parameter point of the sub-box.

* **Resonant modes are bordered.** A mode whose ``d_k = s^2 + 2 zeta' z_k omega_k s +
  omega_k^2`` varies by more than :data:`RESONANT` of its size over the cell is moved out
  of ``D^-1`` into a border: ``det [[I + Theta S_rest, Theta Y_K], [-X_K', diag d_K]] =
  f prod d_k`` (Schur complement), which has no ``1 / d_k``.
* **Vertices.** Each row ``r`` of ``Theta`` carries one real parameter (``g_K,i``,
  ``g_M,i``, ``eta`` per input) and each border entry one (``zeta'``), so the bordered
  determinant is *affine in each of them*: for fixed values of everything else its values
  over their box lie in the convex hull of its values at the ``2^(nc + nK)`` vertices
  (multi-affine mapping).  The spring and mass terms, which move the modes by more than
  their damping width, are therefore treated exactly.
* **Disks.** Everything else (the position on the segment, ``zeta'`` in the non-bordered
  modes, the controller's time scale ``a``) is a perturbation ``|G| <= E`` of the
  matrix ``B(v)`` at each vertex.  With ``B~ = D_r B D_c`` (exact power-of-two
  equilibration), ``W ~ B~^-1`` computed and ``Y = |W B~ - I| + |W| D_r E D_c`` (plus
  rounding), ``|det(B + G) / det B - 1| <= (a + b) / (1 - b)`` with ``a = perm(I + Y) -
  1`` (the sum of the principal minors bounds ``det(I + X) - 1`` for ``|X| <= Y``) and
  ``b`` the same for ``|W B~ - I|``: a disk around each vertex value.  The permanent is
  per vertex; unlike ``(1 + ||X||)^n - 1`` it does not lose a factor ``n`` on
  perturbations concentrated in one row (the controller's), and it is invariant under
  diagonal similarity, so bad scaling costs nothing.
* **Hull test.** The cell is proved when one direction ``u`` separates 0 from all disks:
  ``Re(conj(u) c_v) > rho_v`` for every vertex ``v`` (with a few units of rounding).

Rounding enters every radius explicitly (first-order estimates: sums of ``N`` terms,
products, LU with partial pivoting through its backward error ``3 n 2^(n-1) n u
max|B~|``), and each radius is multiplied by ``1 + SLACK``, as in
:mod:`verification.nyquist._nyquist_bounds`.
"""

from __future__ import annotations

import itertools

import numpy as np

from ..nyquist import SLACK, U, channel_values
from ._lowrank_bounds import controller_variation, equilibrate, permanent_excess, safe_inv
from ._lowrank_model import LowRankLoop

#: A mode is bordered when its ``d_k`` varies by more than this fraction over a cell.
RESONANT = 0.3
#: Largest number of bordered modes per cell (more: split the segment).
MAX_BORDER = 2
#: Largest ``cells x vertices`` per vectorised block.
BLOCK = 8192
#: Directions tried by the hull test (besides the real axis).
DIRECTIONS = 24


def _halfwidth(pair):
    lo, hi = pair
    return (lo + hi) / 2, (hi - lo) / 2


def check_cells(loop: LowRankLoop, ra: np.ndarray, rb: np.ndarray, lo: np.ndarray,
               hi: np.ndarray, theta: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Test ``n`` cells; returns ``(ok, split, margin)``: proved flags, what to split
    (-1: the segment, ``i >= 0``: physical parameter ``i``) and the hull margin
    (``> 0`` iff proved, relative to ``|f|`` at the cell's centre)."""
    n = ra.size
    ok = np.zeros(n, bool)
    split = np.full(n, -1)
    margin = np.full(n, -np.inf)
    der = loop.derived(lo, hi)
    r0, Lh = (ra + rb) / 2, (rb - ra) / 2
    s0 = r0 * np.exp(1j * theta)
    zc, zr = _halfwidth(der.zeta)
    ck = 2 * loop.zk * loop.w
    w2 = loop.w ** 2
    dc = s0[:, None] ** 2 + (zc[:, None] * ck) * s0[:, None] + w2
    rho_seg = Lh[:, None] * (2 * rb[:, None] + der.zeta[1][:, None] * ck)
    rho_z = ck * (rb * zr)[:, None]
    rho_rd = 10 * U * (r0[:, None] + loop.w) ** 2
    rho = rho_seg + rho_z + rho_rd
    shift_parts = _shift(loop, der, r0)
    q = (rho + shift_parts.sum(axis=1)) / np.abs(dc)
    nres = np.sum(q > RESONANT, axis=1)
    over = nres > MAX_BORDER
    if over.any():
        split[over] = _overfull_split(loop, lo[over], hi[over], q[over] > RESONANT,
                                      rho_seg[over], rho_z[over], shift_parts[over])
    for nk in range(MAX_BORDER + 1):
        idx = np.flatnonzero(nres == nk)
        step = max(1, BLOCK // 2 ** (loop.nc + nk))
        for i in range(0, idx.size, step):
            j = idx[i:i + step]
            res = _block(loop, j, nk, ra, rb, r0, Lh, s0, dc, rho, rho_seg, rho_z, q, der,
                         lo, hi, theta)
            ok[j], split[j], margin[j] = res
    return ok, split, margin


def _shift(loop: LowRankLoop, der, r0: np.ndarray) -> np.ndarray:
    """First-order size ``(n, nK + nM, N)`` of the change of each ``d_k`` by each
    low-rank term over the sub-box (``|g_i - g_i,c| u_ik^2``, times ``|s|^2`` for
    masses): modes that the springs or masses can move onto the segment are bordered too
    (selection only; the proof itself is exact in those parameters)."""
    u2 = loop.rows[:loop.nK + loop.nM] ** 2
    rK = (der.gK[1] - der.gK[0]) / 2
    rM = (der.gM[1] - der.gM[0]) / 2 * (r0 ** 2)[:, None]
    return np.concatenate([rK, rM], axis=1)[:, :, None] * u2[None]


def _overfull_split(loop, lo, hi, res, rho_seg, rho_z, shift) -> np.ndarray:
    """What to split when more than :data:`MAX_BORDER` modes are resonant: the segment,
    the damping range or the spring / mass parameter that makes them so."""
    seg = np.sum(np.where(res, rho_seg, 0), axis=1)
    zet = np.sum(np.where(res, rho_z, 0), axis=1)
    sh = np.sum(np.where(res[:, None, :], shift, 0), axis=2)              # (n, nK + nM)
    w = _widths(loop, lo, hi)
    owners = np.concatenate([w["gK"], w["gM"]], axis=1)                   # (n, nK+nM, P)
    by_param = np.einsum("nr,nrp->np", sh, owners)
    by_param += zet[:, None] * w["zeta"]
    best = np.argmax(by_param, axis=1)
    top = by_param[np.arange(lo.shape[0]), best]
    return np.where(seg >= top, -1, best)


def _sel(der, j):
    return type(der)(**{k: tuple(a[j] for a in getattr(der, k))
                        for k in ("gK", "gM", "eta", "alpha", "zeta")})


def _block(loop, j, nk, ra, rb, r0, Lh, s0, dc, rho, rho_seg, rho_z, q, der, lo, hi,
           theta):
    """:func:`check_cells` on the cells ``j``, all with ``nk`` bordered modes."""
    d = _sel(der, j)
    ra, rb, r0, Lh, s0 = ra[j], rb[j], r0[j], Lh[j], s0[j]
    dc, rho, rho_seg, rho_z, q = dc[j], rho[j], rho_seg[j], rho_z[j], q[j]
    n, N = dc.shape
    K = np.argsort(-q, axis=1)[:, :nk]
    res = np.zeros((n, N), bool)
    np.put_along_axis(res, K, True, axis=1)
    adc = np.abs(dc)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv_c = np.where(res, 0, 1 / dc)
        inv_r = np.where(res, 0, rho / (adc * (adc - rho)) + 4 * U / adc)
    share_z = np.where(res, 0, rho_z / rho)
    rows, cols = loop.rows, loop.cols
    ar, ac = np.abs(rows), np.abs(cols)
    Sc = np.einsum("bk,nk,kc->nbc", rows, inv_c, cols)
    Sr = np.einsum("bk,nk,kc->nbc", ar, inv_r, ac) \
        + (N + 4) * U * np.einsum("bk,nk,kc->nbc", ar, np.abs(inv_c), ac)
    Sz = np.einsum("bk,nk,kc->nbc", ar, inv_r * share_z, ac)
    RK = np.take_along_axis(rows[None], K[:, None, :], axis=2)            # (n, nb, nk)
    XK = cols[K]                                                           # (n, nk, nc)
    Wt = np.concatenate([Sc, RK], axis=2)                                  # (n, nb, nx)
    Wr = np.concatenate([Sr, U * np.abs(RK)], axis=2)
    Wz = np.concatenate([Sz, 0 * RK.real], axis=2)
    return _assemble(loop, nk, K, XK, Wt, Wr, Wz, ra, rb, r0, Lh, s0, d, lo[j], hi[j],
                     rho_seg, theta)


def _assemble(loop, nk, K, XK, Wt, Wr, Wz, ra, rb, r0, Lh, s0, d, lo, hi, rho_seg, theta):
    """Rows of the bordered matrix, their perturbation bounds, the vertex test."""
    nK, nM, m, nc = loop.nK, loop.nM, loop.m, loop.nc
    n, nx = Wt.shape[0], nc + nk
    ch = loop.channels
    ac_, ar_ = _halfwidth(d.alpha)
    h0, eh = channel_values(ch, ac_ * r0, theta)
    dh = controller_variation(ch, d.alpha[0] * ra, d.alpha[1] * rb, theta, ac_ * r0,
                              np.abs(h0) + eh)
    la, ls = 2 * ar_ * rb, ac_ * (rb - ra)
    sh_a = la / np.maximum(la + ls, 1e-300)
    G, Ga = loop.gain, np.abs(loop.gain)
    top = np.empty((n, nc, nx), complex)
    E_seg = np.zeros((n, nx, nx))
    E_a = np.zeros((n, nx, nx))
    E_z = np.zeros((n, nx, nx))
    gmax = [np.maximum(np.abs(a), np.abs(b)) for a, b in (d.gK, d.gM)]
    top[:, :nK] = Wt[:, :nK]
    E_seg[:, :nK] = gmax[0][:, :, None] * (Wr[:, :nK] - Wz[:, :nK])
    E_z[:, :nK] = gmax[0][:, :, None] * Wz[:, :nK]
    sl = slice(nK, nK + nM)
    s2 = (s0 ** 2)[:, None, None]
    top[:, sl] = s2 * Wt[:, sl]
    grow2 = (2 * rb * Lh + 4 * U * r0 ** 2)[:, None, None]
    E_seg[:, sl] = gmax[1][:, :, None] * ((rb ** 2)[:, None, None] * (Wr[:, sl] - Wz[:, sl])
                                          + grow2 * (np.abs(Wt[:, sl]) + Wr[:, sl]))
    E_z[:, sl] = gmax[1][:, :, None] * (rb ** 2)[:, None, None] * Wz[:, sl]
    cw = slice(nK + nM, None)
    Hc = G[None] * h0[:, None, :]                                          # (n, m, p)
    top[:, nK + nM:] = np.einsum("nlc,ncx->nlx", Hc, Wt[:, cw])
    em = d.eta[1][:, None, None]
    ha = np.abs(h0) + 2 * (dh + eh)
    Wa_, Wra, Wza = np.abs(Wt[:, cw]), Wr[:, cw], Wz[:, cw]
    rnd = (loop.p + 4) * U * np.einsum("lc,nc,ncx->nlx", Ga, np.abs(h0), Wa_)
    ctl_z = np.einsum("lc,nc,ncx->nlx", Ga, ha, Wza)
    ctl_r = np.einsum("lc,nc,ncx->nlx", Ga, ha, Wra - Wza) + rnd \
        + np.einsum("lc,nc,ncx->nlx", Ga, eh, Wa_)
    ctl_h = np.einsum("lc,nc,ncx->nlx", Ga, dh, Wa_)
    E_seg[:, nK + nM:nc] = em * (ctl_r + ctl_h * (1 - sh_a)[:, None, None])
    E_a[:, nK + nM:nc] = em * ctl_h * sh_a[:, None, None]
    E_z[:, nK + nM:nc] = em * ctl_z
    bord = np.zeros((n, nk, nx), complex)
    ck = 2 * loop.zk * loop.w
    wK, ckK = loop.w[K], ck[K]
    if nk:
        bord[:, :, :nc] = -XK
        dia = (s0[:, None] ** 2 + wK ** 2)
        rs = np.take_along_axis(rho_seg, K, axis=1) + 10 * U * (r0[:, None] + wK) ** 2
        for t in range(nk):
            bord[:, t, nc + t] = dia[:, t]
            E_seg[:, nc + t, nc + t] = rs[:, t] + 2 * ckK[:, t] * d.zeta[1] * r0 * 4 * U
    ranges = [d.gK[0], d.gM[0]], [d.gK[1], d.gM[1]]
    plo = np.concatenate(ranges[0] + [np.repeat(d.eta[0][:, None], m, 1),
                                      np.repeat(d.zeta[0][:, None], nk, 1)], axis=1)
    phi = np.concatenate(ranges[1] + [np.repeat(d.eta[1][:, None], m, 1),
                                      np.repeat(d.zeta[1][:, None], nk, 1)], axis=1)
    zfac = ckK * s0[:, None] if nk else np.zeros((n, 0), complex)
    return _vertices(loop, nk, top, bord, zfac, plo, phi, E_seg, E_a, E_z, d, lo, hi)


def _matrix(top, bord, zfac, pars, nc, nk):
    """Bordered matrices at parameter values ``pars`` (``(n, V, nc + nk)``)."""
    n, V = pars.shape[:2]
    nx = nc + nk
    B = np.zeros((n, V, nx, nx), complex)
    B[:, :, :nc] = pars[:, :, :nc, None] * top[:, None]
    B[:, :, np.arange(nc), np.arange(nc)] += 1.0
    B[:, :, nc:] = bord[:, None]
    for t in range(nk):
        B[:, :, nc + t, nc + t] += pars[:, :, nc + t] * zfac[:, None, t]
    return B


def _vertices(loop, nk, top, bord, zfac, plo, phi, E_seg, E_a, E_z, d, lo, hi):
    """Vertex values ``det B(v)``, their disks and the hull test (module docstring)."""
    nc = loop.nc
    nx = nc + nk
    npar = plo.shape[1]
    corners = np.array(list(itertools.product((0, 1), repeat=npar)), float)   # (V, npar)
    pars = plo[:, None] + corners[None] * (phi - plo)[:, None]
    B = _matrix(top, bord, zfac, pars, nc, nk)                              # (n, V, x, x)
    good = np.all(np.isfinite(B), axis=(2, 3))
    B[~good] = np.eye(nx)
    rs, cs, Bt = equilibrate(B)
    scale = rs[..., :, None] * cs[..., None, :]
    W, wok = safe_inv(Bt)
    good &= wok
    Wa = np.abs(W)
    lu = 3 * nx * nx * 2.0 ** (nx - 1) * U * np.max(np.abs(Bt), axis=(2, 3))
    dlt = np.abs(W @ Bt - np.eye(nx)) + (nx + 2) * U * (Wa @ np.abs(Bt)) \
        + (Wa.sum(axis=3) * lu[..., None])[..., None] * np.ones(nx)
    Et = (E_seg + E_a + E_z)[:, None] * scale
    extra = 6 * U * np.abs(Bt) + lu[..., None, None]                        # B's rounding
    WE = Wa @ (Et + extra)
    W0 = Wa[:, 0]
    parts = [W0 @ (X * scale[:, 0]) for X in (E_seg, E_a, E_z)]           # shares only
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        Y = (dlt + WE) * (1 + SLACK)
        b_ = np.prod(1 + np.sum(dlt, axis=3) * (1 + SLACK), axis=-1) - 1
        c = np.linalg.det(Bt) / (np.prod(rs, axis=-1) * np.prod(cs, axis=-1))
        bad = ~good | ~(b_ < 0.25) | ~np.isfinite(c)

        # perm(I + Y) <= prod_i (1 + sum_j Y_ij): try that cheap bound first, and pay
        # for the permanent (per vertex) only on the cells it does not prove.
        rows = np.prod(1 + np.sum(Y, axis=3), axis=-1) - 1
        rad = (np.abs(c) * (rows + b_) / (1 - b_) + 4 * nx * U * np.abs(c)) * (1 + SLACK)
        rad = np.where(bad | ~np.isfinite(rad), np.inf, rad)
        marg = _hull_margin(c, rad)
        need = ~(marg > 8 * U * np.max(np.abs(c), axis=1))
        if need.any():
            rad[need] = _perm_radius(Y[need], c[need], b_[need], bad[need], nx)
            marg[need] = _hull_margin(c[need], rad[need])
    shares = np.stack([np.sum(X, axis=(1, 2)) for X in parts], 1)
    split = _choose_split(loop, nk, c, rad, corners, shares, d, lo, hi)
    size = np.maximum(np.mean(np.abs(c), axis=1), 1e-300)
    # Re(conj(u) c_v) itself carries a rounding of a few units of |c_v|.
    ok = marg > 8 * U * np.max(np.abs(c), axis=1)
    return ok, split, marg / size


def _perm_radius(Y, c, b_, bad, nx):
    """Vertex disk radii from the permanent bound ``a = perm(I + Y) - 1``."""
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        r = (np.abs(c) * (permanent_excess(Y) + b_) / (1 - b_) + 4 * nx * U * np.abs(c)) \
            * (1 + SLACK)
    return np.where(bad | ~np.isfinite(r), np.inf, r)


def _hull_margin(c: np.ndarray, rad: np.ndarray) -> np.ndarray:
    """``max_u min_v (Re(conj(u) c_v) - rad_v)`` over the real axis, the mean direction
    and :data:`DIRECTIONS` more (``> 0``: 0 is separated from every disk)."""
    mean = np.mean(c, axis=1)
    ang = np.concatenate([np.zeros((c.shape[0], 1)), np.angle(mean)[:, None],
                          np.linspace(0, 2 * np.pi, DIRECTIONS, endpoint=False)[None]
                          + np.zeros((c.shape[0], 1))], axis=1)
    u = np.exp(-1j * ang)                                               # (n, A)
    vals = (u[:, :, None] * c[:, None, :]).real - rad[:, None, :]       # (n, A, V)
    return np.max(np.min(vals, axis=2), axis=1)


def _choose_split(loop, nk, c, rad, corners, shares, d, lo, hi):
    """What to split in a failing cell: the segment or the physical parameter with the
    largest share of the vertex spread and of the disk radii (a heuristic)."""
    n, V = c.shape
    npar = corners.shape[1]
    spread = np.zeros((n, npar))
    for r in range(npar):
        a, b = corners[:, r] == 0, corners[:, r] == 1
        spread[:, r] = np.mean(np.abs(c[:, b] - c[:, a]), axis=1)
    rmean = np.mean(np.where(np.isfinite(rad), rad, 0), axis=1)
    share = shares / np.maximum(shares.sum(1, keepdims=True), 1e-300)
    P = lo.shape[1]
    w = _widths(loop, lo, hi)
    nK, nM, m = loop.nK, loop.nM, loop.m
    owners = ([w["gK"][:, i] for i in range(nK)] + [w["gM"][:, i] for i in range(nM)]
              + [w["eta"]] * m + [w["zeta"]] * nk)
    vert = np.zeros((n, P))
    for r, own in enumerate(owners):
        vert += spread[:, r:r + 1] * own
    disk = (rmean * share[:, 1])[:, None] * w["alpha"] \
        + (rmean * share[:, 2])[:, None] * w["zeta"]
    seg = rmean * share[:, 0]
    # Vertex-limited (the hull of the vertex values alone comes near 0): split the
    # parameter that spreads them most; else shrink the largest source of the disks.
    centre = _hull_margin(c, np.zeros_like(rad))
    finite = np.all(np.isfinite(rad), axis=1) & np.all(np.isfinite(shares), axis=1)
    by_vertex = finite & (centre <= 0.25 * np.mean(np.abs(c), axis=1))
    seg = np.where(finite, seg, np.inf)
    best_v = np.argmax(vert, axis=1)
    best_d = np.argmax(disk, axis=1)
    disk_choice = np.where(seg >= disk[np.arange(n), best_d], -1, best_d)
    return np.where(by_vertex, best_v, disk_choice)


def _widths(loop: LowRankLoop, lo: np.ndarray, hi: np.ndarray) -> dict:
    """Shares ``(n, P)`` of each physical parameter in the width of each derived
    quantity (relative log-widths; rows sum to 1 where the quantity varies)."""
    c, r = (lo + hi) / 2, (hi - lo) / 2
    rel = r / np.maximum(np.abs(c), 1e-300)
    n, P = lo.shape

    def norm(x):
        return x / np.maximum(x.sum(axis=1, keepdims=True), 1e-300)

    def only(*idx, weights=None):
        out = np.zeros((n, P))
        for t, i in enumerate(idx):
            if i >= 0:
                out[:, i] = rel[:, i] * (1 if weights is None else weights[t])
        return norm(out)

    def lowrank(ell, k, iscale):
        out = []
        for i in range(ell.size):
            x = np.abs(k[i])[None, :] * r
            if iscale >= 0:
                x[:, iscale] = abs(ell[i]) * rel[:, iscale]
            out.append(norm(x))
        return np.stack(out, 1) if out else np.zeros((n, 0, P))

    return {"gK": lowrank(loop.ellK, loop.kK, loop.iE),
            "gM": lowrank(loop.ellM, loop.kM, loop.iR),
            "eta": only(loop.iE), "alpha": only(loop.iE, loop.iR),
            "zeta": only(loop.iZ, loop.iE, loop.iR, weights=(1, 0.5, 0.5))}
