r"""Rounding-error radii of computed eigenvalues, for :mod:`verification.eigen._eigen`.

* The strongly connected components of the non-zero pattern of ``A_s`` give an
  exact block-triangular form; each diagonal block is analysed alone (the
  spectrum is the union), with the backward error :math:`\epsilon = n u \|A_s\|_F`
  of the whole matrix (:func:`decoupled`).
* Each computed eigenvalue gets an error radius: :math:`\kappa_i \epsilon` with
  :math:`\kappa_i = 1/|y_i^H x_i|` (first order) for an isolated eigenvalue; for
  a cluster of ``k`` interacting eigenvalues of diameter ``D`` (near-Jordan
  blocks), :math:`\min(D + k \max\kappa_j\epsilon, D + s_k)` with the Hoelder
  spread :math:`s_k = 2 (10\epsilon)^{1/k} \|A_s\|_F^{1-1/k}` (:func:`error_radii`).
* Eigenvalues within their radius of 0 are split into resolvably zero and
  undecided ones (:func:`zeros`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components

__all__ = ["Spectrum", "decoupled", "error_radii", "spectrum", "zeros"]

_U = np.finfo(np.float64).eps / 2


@dataclass(frozen=True)
class Spectrum:
    """Eigen-decomposition of a balanced, scaled matrix ``A_s`` (reused by the modal check)."""

    w: np.ndarray
    vl: np.ndarray
    vr: np.ndarray
    kappa: np.ndarray


def spectrum(As: np.ndarray) -> Spectrum:
    """Eigenvalues, unit left/right eigenvectors and condition numbers ``1/|y^H x|``."""
    w, vl, vr = sla.eig(As, left=True, right=True, check_finite=False)
    s = np.abs(np.einsum("ij,ij->j", vl.conj(), vr))
    kappa = 1.0 / np.maximum(s, np.finfo(float).tiny)
    return Spectrum(w=w, vl=vl, vr=vr, kappa=kappa)


def _holder(k: int, eps: float, fro: float) -> float:
    """Spread of the eigenvalues of a perturbed ``k x k`` Jordan-like block."""
    return 2.0 * (10.0 * eps) ** (1.0 / k) * fro ** (1.0 - 1.0 / k)


def _cluster_radius(dist: np.ndarray, idx: list, base: np.ndarray, eps: float, fro: float):
    """Radius of a cluster: ``min(D + k max base, D + s_k)``, ``D`` its diameter."""
    k = len(idx)
    if k == 1:
        return float(base[idx[0]])
    diam = float(np.max(dist[np.ix_(idx, idx)]))
    return min(diam + k * float(np.max(base[idx])), diam + _holder(k, eps, fro))


def _clusters(w: np.ndarray, base: np.ndarray, eps: float, fro: float) -> list[list]:
    """Agglomerative clusters of eigenvalues whose error discs interact.

    Closest pairs first, two clusters merge when the pair's distance is at most
    twice the sum of the cluster radii (:func:`_cluster_radius`) and the merged
    diameter at most twice the Hoelder spread of a perturbed ``k``-fold
    eigenvalue, ``k`` the merged size.  Capping a cluster's radius by its
    Hoelder spread stops one hugely ill-conditioned (defective) eigenvalue from
    chaining the whole spectrum.
    """
    n = w.size
    dist = np.abs(w[:, None] - w[None, :])
    iu, ju = np.triu_indices(n, 1)
    d = dist[iu, ju]
    cand = np.flatnonzero(d <= 2 * (base[iu] + base[ju]))
    label = np.arange(n)
    members = {i: [i] for i in range(n)}
    rad = {i: float(base[i]) for i in range(n)}
    for t in cand[np.argsort(d[cand], kind="stable")]:
        li, lj = label[iu[t]], label[ju[t]]
        if li == lj or d[t] > 2 * (rad[li] + rad[lj]):
            continue
        merged = members[li] + members[lj]
        if float(np.max(dist[np.ix_(merged, merged)])) > 2 * _holder(len(merged), eps, fro):
            continue
        members[li] = merged
        rad[li] = _cluster_radius(dist, merged, base, eps, fro)
        label[members.pop(lj)] = li
        del rad[lj]
    return list(members.values())


def error_radii(
    As: np.ndarray, spec: Spectrum, scale: tuple[float, float] | None = None
) -> np.ndarray:
    r"""Rounding-error radius of each eigenvalue of the scaled matrix ``As``.

    Parameters
    ----------
    As : (n, n) ndarray
        Balanced, power-of-two scaled matrix (``max|a_ij| < 1``).
    spec : Spectrum
        Its eigen-decomposition.
    scale : (eps, fro), optional
        Backward error and norm to use (those of the whole matrix when ``As`` is
        a diagonal block of it); default ``(n u ||As||_F, ||As||_F)``.

    Returns
    -------
    ndarray
        Radii (same units as ``spec.w``): ``kappa_i eps`` for an isolated
        eigenvalue (``eps = n u ||As||_F``); for a cluster of ``k`` interacting
        eigenvalues (:func:`_clusters`) of diameter ``D``,
        ``min(D + k max kappa_j eps, D + s_k)`` with ``s_k`` the Hoelder spread
        ``2 (10 eps)^(1/k) ||As||_F^(1-1/k)``; never above ``2 ||As||_F + eps``.
    """
    n = As.shape[0]
    fro = float(np.linalg.norm(As, "fro"))
    eps, fro = scale if scale is not None else (n * _U * fro, fro)
    base = spec.kappa * eps
    w = spec.w
    dist = np.abs(w[:, None] - w[None, :])
    radius = base.copy()
    for idx in _clusters(w, base, eps, fro):
        radius[idx] = _cluster_radius(dist, idx, base, eps, fro)
    return np.minimum(radius, 2 * fro + eps)


def zeros(
    As: np.ndarray, w: np.ndarray, radius: np.ndarray, scale: tuple[float, float]
) -> tuple[np.ndarray, np.ndarray]:
    """Eigenvalues that are resolvably 0 (``sure``) and that cannot be told from 0 (``near``).

    ``sure``: computed exactly 0, or ``2 <= k <= 4`` eigenvalues within rounding
    of 0, all within the Hoelder spread of a ``k``-fold zero and at least 1000
    times smaller than every other eigenvalue of the block, while only
    ``1 <= d < k`` singular values of the block are below ``10 n u`` times its
    Frobenius norm (a defective zero, e.g. a double integrator under a
    similarity transform).
    """
    near = np.abs(w) <= radius
    sure = w == 0
    k = int(np.count_nonzero(near))
    eps, fro = scale
    top = float(np.max(np.abs(w[near]))) if k else 0.0
    gap = k < w.size and float(np.min(np.abs(w[~near]))) >= 1e3 * top
    if 2 <= k <= 4 and gap and top <= _holder(k, eps, fro):
        # nullity judged at the block's own scale: a block that is merely tiny
        # against the whole matrix is not singular
        sv = np.linalg.svd(As, compute_uv=False)
        d = int(np.count_nonzero(sv <= 10 * As.shape[0] * _U * float(np.linalg.norm(As, "fro"))))
        if 1 <= d < k:
            sure = sure | near
    return sure, near & ~sure


def decoupled(As: np.ndarray, spec: Spectrum) -> tuple[np.ndarray, ...]:
    """Eigenvalues, radii and zero classes, by irreducible diagonal blocks.

    The strongly connected components of the graph of the non-zeros of ``As``
    give an exact block-triangular form; its spectrum is the union of those of
    the diagonal blocks, each analysed alone (a huge coupling between blocks
    does not move any eigenvalue).  The backward error and norm of the whole
    matrix are kept, so an eigenvalue tiny against ``||As||`` stays unresolved.
    """
    n = As.shape[0]
    fro = float(np.linalg.norm(As, "fro"))
    scale = (n * _U * fro, fro)
    ncomp, labels = connected_components(csr_matrix(As != 0), directed=True, connection="strong")
    parts = [np.arange(n)] if ncomp == 1 else [np.flatnonzero(labels == k) for k in range(ncomp)]
    out: list[list[np.ndarray]] = [[], [], [], []]
    for idx in parts:
        sub = As[np.ix_(idx, idx)]
        sp = spec if ncomp == 1 else spectrum(sub)
        rad = error_radii(sub, sp, scale)
        zero, near = zeros(sub, sp.w, rad, scale)
        for lst, val in zip(out, (sp.w, rad, zero, near), strict=True):
            lst.append(val)
    return tuple(np.concatenate(lst) for lst in out)
