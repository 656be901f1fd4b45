r"""Modal certificate: block-diagonal LMI certificate plus a rigorous perturbation bound.

A generic SDP costs :math:`O(n^6)` and is out of reach beyond a few tens of
states.  For a nominal system the certificate is built in modal coordinates.

**Construction.**  ``A_s`` is the balanced, power-of-two scaled matrix
(:mod:`verification.eigen._balance`, exact).  Its eigenvectors (unit columns; for a
complex pair the phase is chosen so that real and imaginary parts are
orthogonal, and the two real columns have total squared norm 2) give a real
matrix ``T`` with

.. math::  A_s T = T \Lambda + R, \qquad \Lambda = \operatorname{blkdiag}(\Lambda_k),

:math:`\Lambda_k = [\lambda]` for a real eigenvalue and
:math:`\Lambda_k = [[a, b], [-b, a]]` for :math:`\lambda = a \pm ib`, ``R`` the
residual.  Eigenvalues that are ill-conditioned and close to each other
(clusters, defective eigenvalues) are grouped: their invariant subspace gets an
orthonormal basis from the real Schur form reordered by LAPACK ``dtrsen``,
``U^T A_s U = B`` is one (non-normal) block, balanced by an exact power-of-two
diagonal ``D`` (columns ``U D``, block ``D^{-1} B D``) and certified by a small SDP
(:mod:`verification.lmi._sdp`, at most ``max_block`` states).  Grouping is tried in
rounds: none, then eigenvalues closer than :math:`f\,\kappa_i n u \|A_s\|_F`
for :math:`f = 1, 10^2, 10^4` (:math:`\kappa_i` the eigenvalue condition
number), until the bound below holds.
Each block :math:`k` gets a certificate :math:`X_k` of the LMI of
:mod:`verification.lmi._lmi` (``"smf"`` for :math:`q < 1`, ``"sector"`` for
:math:`q \ge 1`), with a verified :math:`X_k \succ 0` and a per-block margin
:math:`\mu_k = -\lambda_{\max}(\mathcal L(\Lambda_k, X_k)) > 0`.  Analytically,
for normal blocks (no solver): ``sector``: :math:`X_k = I`, and
:math:`\mu_k = 2\rho\sin\delta` for :math:`\lambda = \rho e^{i\psi}` with angular
margin :math:`\delta = |\psi| - q\pi/2`; ``smf``: :math:`X_r = I`,
:math:`X_i = -tJ` (:math:`J = [[0, 1], [-1, 0]]`, :math:`0 \le t < 1`), giving
:math:`Q = \cos\phi\, I + t\sin\phi\, J` and
:math:`\mathcal L = 2(a\cos\phi - b t\sin\phi) I`; as :math:`t \to 1`,
:math:`\mu_k / (2\|Q\|) \to \rho\sin\delta`, the distance to the sector; ``t`` is
kept :math:`\le 1 - \tau` with :math:`\tau \approx 0.1\sin\delta` so that
:math:`X_k` stays verifiably positive while losing at most about 10 % of margin.

**The bound.**  Write :math:`E = T^{-1} A_s T - \Lambda = T^{-1} R` (exactly,
for the stored floating-point ``T`` and :math:`\Lambda`) and
:math:`\eta_k = \mu_k / (2\|N_k\|_2)` with :math:`N_k` the block multiplying
``A`` in the LMI (:math:`N = Q = \operatorname{Re}(rX)` for ``smf``,
:math:`N = X` for ``sector``).  Claim: if

.. math::  \|E\|_2 < \eta_{\min} = \min_k \eta_k ,

then :math:`X = T X_\Lambda T^{\mathsf T}` with
:math:`X_\Lambda = \operatorname{blkdiag}(X_k/\mu_k)` certifies ``A_s``, hence
``A`` (exact balancing), hence stability.  Proof: ``T`` is invertible (checked
below), so :math:`X \succ 0` iff :math:`X_\Lambda \succ 0`, true block by block.
The LMI is a congruence:
:math:`\mathcal L(A_s, X) = \hat T\, \mathcal L(\Lambda + E, X_\Lambda)\, \hat T^{\mathsf T}`
(:math:`\hat T = T` for ``smf``, :math:`I_2 \otimes T` for ``sector``), and
:math:`\mathcal L` is affine in ``A``:
:math:`\mathcal L(\Lambda + E, X_\Lambda) = \mathcal L(\Lambda, X_\Lambda) + \Delta`
with :math:`\Delta = E N_\Lambda + N_\Lambda^{\mathsf T} E^{\mathsf T}` (``smf``) or
:math:`\beta \otimes (E X_\Lambda) + \beta^{\mathsf T} \otimes (X_\Lambda E^{\mathsf T})`
(``sector``, :math:`\beta` orthogonal).  With the weights :math:`1/\mu_k`,
:math:`\mathcal L(\Lambda, X_\Lambda) \preceq -I` and
:math:`\|N_\Lambda\|_2 = \max_k \|N_k\|/\mu_k = 1/(2\eta_{\min})`, so
:math:`\|\Delta\|_2 \le 2\|E\|_2\|N_\Lambda\|_2 = \|E\|_2/\eta_{\min} < 1` and
:math:`\mathcal L(\Lambda + E, X_\Lambda) \prec 0`.  For normal blocks
:math:`\eta_{\min}` is (about) the smallest distance of an eigenvalue of
:math:`\Lambda` to the unstable sector, so the test matches Bauer-Fike.

**Bounding** :math:`\|E\|_2` **in floating point.**  :math:`\|E\|_2 \le
\|R\|_2 / \sigma_{\min}(T)`.  ``R`` is computed as
:math:`\hat R = fl(A_s T - T\Lambda)` with
:math:`|R - \hat R| \le \gamma_{n+2}(|A_s||T| + |T||\Lambda|)`,
:math:`\gamma_k = ku/(1-ku)` (Higham 2002, Sec. 3.5), so
:math:`\|R\|_2 \le \|\hat R\|_2 + \gamma_{n+2}\,\| |A_s||T| + |T||\Lambda| \|_F`.
The computed singular values of ``T`` are exact for a perturbation of
relative size :math:`p(n)u` (backward stable SVD); we take :math:`p(n) = 10n`,
so :math:`\sigma_{\min}(T) \ge \hat\sigma_{\min} - 10nu\,\hat\sigma_{\max}`.
:math:`\|\hat R\|_2` is bounded by :math:`\|\hat R\|_F` and the whole
numerator inflated by :math:`1 + 10^{-8}` (the relative rounding of computing
the norms is :math:`O(nu)`).  The
decision requires the resulting bound to be at most :math:`\eta_{\min}/2`: a
factor-2 safety margin against the rounding constants and the rounding in the
:math:`\mu_k`.  ``checks`` reports the bound, :math:`\eta_{\min}`, the computed
residual, :math:`\sigma_{\min}(T)`, and (for information only) the computed
off-block part of :math:`T^{-1} A_s T`.

**Ill-conditioned bases.**  For ``cond(T)`` above about :math:`10^6` (the 120- and
200-element cantilevers: :math:`1.3 \cdot 10^7`, :math:`8 \cdot 10^7`) the bound above
is dominated by the rounding allowance of ``R`` and by :math:`1/\sigma_{\min}(T)`.
When it fails, the bound of :mod:`verification.modal._residual` is used instead: ``R``
formed from error-free pieces (allowance about :math:`u\|R\|`) and
:math:`\|E\|_2 \le \|YR\|_2 / (1 - \|I - YT\|_2)` for a computed inverse ``Y``,
every product with its rounding bound.  Same threshold :math:`\eta_{\min}/2`;
``checks["bound_method"]`` says which bound decided (``"residual / sigma_min(T)"``
or ``"error-free residual, approximate inverse of T"``), ``E_bound_svd`` and
``E_bound_inverse`` give both values.

References
----------
J. Sabatier, M. Moze, C. Farges (2010); M. Moze, J. Sabatier, A. Oustaloup
(2007); M. Chilali, P. Gahinet (1996): see :mod:`verification.lmi._lmi`.
F. L. Bauer, C. T. Fike, "Norms and exclusion theorems", Numer. Math. 2 (1960).
N. J. Higham, Accuracy and Stability of Numerical Algorithms, 2nd ed., SIAM 2002.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla

from ..eigen import Spectrum, balance
from ..eigen import spectrum as compute_spectrum
from ..lmi import default_form, lmi_blocks, solve_lmi
from ._basis import Schur, build_blocks, clusters_of
from ._residual import accurate_residual, gamma, inverse_bound

__all__ = ["ModalResult", "modal_certificate"]

_U = np.finfo(np.float64).eps / 2
_J = np.array([[0.0, 1.0], [-1.0, 0.0]])


@dataclass(frozen=True, kw_only=True)
class ModalResult:
    """Outcome of the modal certificate (see module docstring)."""

    verified: bool
    reason: str
    checks: dict = field(default_factory=dict)
    wall_s: float = 0.0


def _normal_certificate(form: str, q: float, lam: np.ndarray, eig: complex, eps: float):
    """Analytic certificate unknowns of a 1x1 or normal 2x2 block."""
    m = lam.shape[0]
    if form == "sector":
        return {"X": np.eye(m)}
    if m == 1:
        return {"Xr": np.eye(1), "Xi": np.zeros((1, 1))}
    phi = (1.0 - q) * np.pi / 2
    a, b = lam[0, 0], lam[0, 1]  # lam = [[a, b], [-b, a]], b > 0
    psi = abs(np.angle(eig))
    delta = psi - q * np.pi / 2
    tau = float(np.clip(0.1 * np.sin(np.clip(delta, 0.0, np.pi / 2)), 4 * eps, 0.5))
    t = 1.0 - tau
    if a < 0 and b > 0:
        t_star = -(b / a) / np.tan(phi)  # maximiser of mu / (2 ||Q||)
        t = min(t, t_star)
    return {"Xr": np.eye(2), "Xi": -t * _J}


def _block_margin(form, q, lam, unknowns, eps):
    """(positivity ok, mu_k (after a rounding allowance), ||N_k||) for one block."""
    pos, stab, ns = lmi_blocks(form, q, lam, unknowns)
    pos_ok = all(np.linalg.eigvalsh(P)[0] >= eps * np.linalg.norm(P, 2) for P in pos)
    nnorm = sum(float(np.linalg.norm(N, 2)) for N in ns)
    m2 = stab.shape[0]
    allowance = 10.0 * m2**2 * _U * 2.0 * float(np.linalg.norm(lam, 2)) * nnorm
    mu = -float(np.linalg.eigvalsh(stab)[-1]) - allowance
    return bool(pos_ok), mu, nnorm


def _attempt(schur, q, form, w, vr, clusters, eps, solver_options, max_block):
    """One assembly; returns (verified, retry, reason, checks)."""
    As = schur.As
    blocks, bad = build_blocks(schur, w, vr, clusters, pair_limit=1e3)
    if bad:
        return False, True, "; ".join(bad), {}
    etas, failed = [], []
    for blk in blocks:
        m = blk.lam.shape[0]
        if blk.normal:
            unknowns = _normal_certificate(form, q, blk.lam, blk.eig, eps)
        else:
            if m > max_block:
                why = f"a cluster block of size {m} exceeds max_block={max_block}"
                return False, False, why, {}
            # balance the block (exact: its columns are rescaled by the powers of two
            # of T_b) and solve for it scaled by a power of two (the LMI is linear in
            # the matrix); the margin is re-checked below on the balanced block
            bal = balance(blk.lam)
            blk.cols, blk.lam = blk.cols @ bal.T, bal.mats[0] / bal.c
            res = solve_lmi(
                list(bal.mats), q, form=form, rel_margin=eps, solver_options=solver_options
            )
            if not res.verified:
                failed.append(f"cluster block of size {m} at {blk.eig:.4g}: {res.reason}")
                continue
            unknowns = res.unknowns
        pos_ok, mu, nnorm = _block_margin(form, q, blk.lam, unknowns, eps)
        if not pos_ok or mu <= 0:
            failed.append(f"block at eigenvalue {blk.eig:.4g} has no certificate (margin {mu:.3g})")
            continue
        etas.append(mu / (2.0 * nnorm))
    sizes = [b.lam.shape[0] for b in blocks]
    checks: dict = {
        "n_blocks": len(blocks),
        "largest_block": max(sizes),
        "n_cluster_blocks": sum(not b.normal for b in blocks),
    }
    if failed:
        more = f" (and {len(failed) - 3} more)" if len(failed) > 3 else ""
        return False, False, "; ".join(failed[:3]) + more, checks
    eta_min = float(min(etas))
    checks.update(_bound(As, blocks, eta_min))
    ok = bool(checks["E_bound"] <= 0.5 * eta_min)
    how = checks["bound_method"]
    if ok:
        reason = (
            f"modal blocks certified; perturbation bound ||E|| <= {checks['E_bound']:.3g} "
            f"({how}) is below half the smallest block margin {eta_min:.3g} "
            f"(cond(T) {checks['cond_T']:.3g})"
        )
    else:
        reason = (
            f"perturbation bound ||E|| <= {checks['E_bound']:.3g} ({how}) is not below half "
            f"the smallest block margin {eta_min:.3g} (cond(T) {checks['cond_T']:.3g})"
        )
    return ok, not ok, reason, checks


def _bound(As: np.ndarray, blocks: list, eta_min: float) -> dict:
    """Rigorous bound of ``||E||_2`` (module docstring), with the numbers behind it.

    First ``(||R_hat|| + rounding) / sigma_min(T)``; if that is not below half of
    ``eta_min``, the sharper bound of :mod:`verification.modal._residual` (residual in
    error-free pieces, approximate inverse of ``T``), which is the one used then.
    """
    n = As.shape[0]
    T = np.column_stack([b.cols for b in blocks])
    Lam = sla.block_diag(*[b.lam for b in blocks])
    R = As @ T - T @ Lam
    sv = np.linalg.svd(T, compute_uv=False)
    sig_min = sv[-1] - 10 * n * _U * sv[0]
    g = gamma(n + 2)
    dR = g * np.linalg.norm(np.abs(As) @ np.abs(T) + np.abs(T) @ np.abs(Lam), "fro")
    r_norm = float(np.linalg.norm(R, "fro"))  # >= ||R||_2
    bound = (r_norm + dR) * (1 + 1e-8) / sig_min if sig_min > 0 else np.inf
    checks: dict = {
        "residual_norm": r_norm,
        "residual_rounding_bound": float(dR),
        "sigma_min_T": float(sv[-1]),
        "cond_T": float(sv[0] / sv[-1]) if sv[-1] > 0 else np.inf,
        "E_bound_svd": float(bound),
        "bound_method": "residual / sigma_min(T)",
    }
    if not bound <= 0.5 * eta_min:
        checks.update(_sharp_bound(As, T, blocks))
        if checks.get("E_bound_inverse", np.inf) < bound:
            bound = checks["E_bound_inverse"]
            checks["bound_method"] = "error-free residual, approximate inverse of T"
    checks.update(
        {
            "E_bound": float(bound),
            "block_margin_min": eta_min,
            "E_bound_threshold": 0.5 * eta_min,
            "bound_ratio": float(bound / eta_min),
        }
    )
    if sig_min > 0:
        E = np.linalg.solve(T, R)
        mask = sla.block_diag(*[np.ones(b.lam.shape) for b in blocks]) == 0
        checks["offblock_residual_computed"] = float(np.linalg.norm(np.where(mask, E, 0.0), 2))
    return checks


def _sharp_bound(As: np.ndarray, T: np.ndarray, blocks: list) -> dict:
    """Checks of the :mod:`verification.modal._residual` bound (empty if it cannot run)."""
    spans, start = [], 0
    for b in blocks:
        m = b.lam.shape[0]
        spans.append((slice(start, start + m), b.lam))
        start += m
    got = accurate_residual(As, T, spans)
    if got is None:
        return {"sharp_bound": "skipped: slice grid could underflow"}
    R, r_err = got
    inv = inverse_bound(T, R, r_err)
    return {
        "residual_norm_accurate": float(np.linalg.norm(R, "fro")),
        "residual_accurate_error": float(r_err),
        "inverse_theta": inv["theta"],
        "YR_norm": inv["YR_norm"],
        "E_bound_inverse": inv["E_bound"],
    }


def modal_certificate(
    As: np.ndarray,
    q: float,
    *,
    rel_margin: float = 1e-9,
    solver_options: dict | None = None,
    max_block: int = 24,
    spectrum: Spectrum | None = None,
) -> ModalResult:
    """Certify balanced, scaled ``A_s`` by modal blocks and a perturbation bound.

    Parameters
    ----------
    As : (n, n) ndarray
        Balanced, power-of-two scaled matrix (:func:`verification.eigen._balance.balance`).
    q : float
        Commensurate order in ``(0, 2)``.
    rel_margin : float
        Relative margin for the positivity of each block certificate.
    solver_options : dict, optional
        Clarabel options for the small SDPs of cluster blocks.
    max_block : int
        Largest cluster block certified by SDP.
    spectrum : Spectrum, optional
        Eigen-decomposition of ``As`` if already computed.

    Returns
    -------
    ModalResult
        ``verified`` only if every block is certified and the bound of the
        module docstring holds; never raises on numerical trouble.
    """
    t0 = time.perf_counter()
    n = As.shape[0]
    form = default_form(q)
    eps = max(float(rel_margin), 10.0 * 4**2 * _U)
    try:
        spec = spectrum if spectrum is not None else compute_spectrum(As)
    except Exception as exc:  # LAPACK failure
        return ModalResult(
            verified=False,
            reason=f"eigendecomposition failed: {exc}",
            wall_s=time.perf_counter() - t0,
        )
    w, vr, kappa = spec.w, spec.vr, spec.kappa
    base = kappa * n * _U * max(np.linalg.norm(As, "fro"), np.finfo(float).tiny)
    partner = -np.ones(n, dtype=int)
    for i in range(n - 1):
        if w[i].imag > 0 and w[i + 1] == np.conj(w[i]):
            partner[i], partner[i + 1] = i + 1, i
    if np.any((w.imag != 0) & (partner < 0)):
        return ModalResult(
            verified=False,
            reason="a complex eigenvalue has no exact conjugate partner",
            wall_s=time.perf_counter() - t0,
        )
    reason, checks, ok = "", {}, False
    schur = Schur(As)
    rounds: list[float] = []
    previous = None
    for factor in (0.0, 1.0, 1e2, 1e4):
        clusters = clusters_of(w, factor * base, partner)
        key = sorted(tuple(c) for c in clusters)
        if key == previous:
            continue
        big = max(len(c) for c in clusters)
        if rounds and big > max_block:
            reason += (
                f"; merging close eigenvalues gives a cluster of {big} > max_block={max_block}"
            )
            break
        previous = key
        try:
            ok, retry, reason, checks = _attempt(
                schur, q, form, w, vr, clusters, eps, solver_options, max_block
            )
        except (np.linalg.LinAlgError, ValueError) as exc:  # e.g. non-finite eigenvectors
            ok, retry, reason, checks = False, False, f"modal assembly failed: {exc}", {}
        rounds.append(factor)
        if ok or not retry:
            break
    checks["cluster_radius_factor"] = rounds[-1] if rounds else None
    return ModalResult(verified=ok, reason=reason, checks=checks, wall_s=time.perf_counter() - t0)
