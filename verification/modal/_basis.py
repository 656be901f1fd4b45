"""Modal basis for :mod:`verification.modal._modal`: eigenvector columns and cluster blocks.

Builds the real matrix ``T`` and the block-diagonal ``Lambda`` of
``A_s T ~ T Lambda``: a unit real eigenvector for each real eigenvalue, the two
real columns of a phase-normalised complex eigenvector (real and imaginary parts
orthogonal) for each complex pair, and, for a cluster of close ill-conditioned
eigenvalues, an orthonormal basis of its invariant subspace taken from the real
Schur form reordered by LAPACK ``dtrsen`` (Bai & Demmel 1993).

References
----------
Z. Bai, J. W. Demmel, "On swapping diagonal blocks in real Schur form", Linear
Algebra Appl. 186 (1993) 73-95.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

__all__ = ["Block", "Schur", "build_blocks", "clusters_of"]


@dataclass
class Block:
    cols: np.ndarray  # (n, m) columns of T
    lam: np.ndarray  # (m, m) block of Lambda
    normal: bool
    eig: complex  # representative eigenvalue


def clusters_of(w: np.ndarray, radius: np.ndarray, partner: np.ndarray) -> list[list[int]]:
    """Connected components of |w_i - w_j| <= max(r_i, r_j), closed under conjugation."""
    n = w.size
    parent = np.arange(n)

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    def union(i: int, j: int) -> None:
        ri, rj = find(i), find(j)
        if ri != rj:
            parent[max(ri, rj)] = min(ri, rj)

    d = np.abs(w[:, None] - w[None, :])
    close = d <= np.maximum(radius[:, None], radius[None, :])
    for i, j in zip(*np.nonzero(np.triu(close, 1)), strict=True):
        union(int(i), int(j))
    for i in range(n):
        if partner[i] >= 0:
            union(i, int(partner[i]))
    groups: dict[int, list[int]] = {}
    for i in range(n):
        groups.setdefault(find(i), []).append(i)
    return list(groups.values())


def _pair_columns(v: np.ndarray) -> np.ndarray:
    """Real columns [vr, vi] of a complex eigenvector, phase-rotated to be orthogonal."""
    vr, vi = v.real, v.imag
    a, b, c = vr @ vr, vi @ vi, vr @ vi
    alpha = 0.5 * np.arctan2(-2.0 * c, a - b)
    ca, sa = np.cos(alpha), np.sin(alpha)
    vr, vi = vr * ca - vi * sa, vr * sa + vi * ca
    s = np.sqrt(2.0 / (vr @ vr + vi @ vi))
    return np.column_stack([vr * s, vi * s])


class Schur:
    """One real Schur form of ``A_s``, reordered per cluster with LAPACK ``dtrsen``."""

    def __init__(self, As: np.ndarray):
        self.As = As
        self._form: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    def form(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if self._form is None:
            S, Z = sla.schur(self.As, output="real")
            self._form = (S, Z, sla.eigvals(S, check_finite=False))
        return self._form

    def cluster_block(self, w: np.ndarray, idx: list[int]) -> Block | None:
        """Orthonormal basis of the invariant subspace of eigenvalues ``w[idx]``."""
        from scipy.linalg.lapack import dtrsen

        S, Z, _ = self.form()
        diag = _schur_diagonal(S)
        nearest = np.argmin(np.abs(diag[:, None] - w[None, :]), axis=1)
        select = np.isin(nearest, idx).astype(np.int32)
        m = len(idx)
        if int(select.sum()) != m:
            return None
        try:
            ts, qs, *_, m_out, _s, _sep, info = dtrsen(select, S, Z, job="N")
        except Exception:  # LAPACK wrapper failure: no block for this cluster
            return None
        if info != 0 or m_out != m:
            return None
        return Block(cols=qs[:, :m], lam=ts[:m, :m].copy(), normal=False, eig=complex(w[idx[0]]))


def _schur_diagonal(S: np.ndarray) -> np.ndarray:
    """Eigenvalues of a real quasi-triangular matrix in diagonal order."""
    n = S.shape[0]
    out = np.empty(n, dtype=complex)
    i = 0
    while i < n:
        if i + 1 < n and S[i + 1, i] != 0:
            out[i : i + 2] = np.linalg.eigvals(S[i : i + 2, i : i + 2])
            i += 2
        else:
            out[i] = S[i, i]
            i += 1
    return out


def build_blocks(schur, w, vr, clusters, pair_limit):
    blocks: list[Block] = []
    bad: list[str] = []
    for idx in clusters:
        if len(idx) == 1 and w[idx[0]].imag == 0:
            v = vr[:, idx[0]].real
            blocks.append(
                Block(
                    cols=(v / np.linalg.norm(v))[:, None],
                    lam=np.array([[w[idx[0]].real]]),
                    normal=True,
                    eig=complex(w[idx[0]]),
                )
            )
            continue
        if len(idx) == 2 and w[idx[0]].imag != 0 and w[idx[0]] == np.conj(w[idx[1]]):
            k = idx[0] if w[idx[0]].imag > 0 else idx[1]
            cols = _pair_columns(vr[:, k])
            nr = np.linalg.norm(cols, axis=0)
            if max(nr) <= pair_limit * min(nr):
                lam = np.array([[w[k].real, w[k].imag], [-w[k].imag, w[k].real]])
                blocks.append(Block(cols=cols, lam=lam, normal=True, eig=complex(w[k])))
                continue
        blk = schur.cluster_block(w, idx)
        if blk is None:
            bad.append(f"Schur reordering failed for a cluster of {len(idx)} eigenvalues")
        else:
            blocks.append(blk)
    return blocks, bad
