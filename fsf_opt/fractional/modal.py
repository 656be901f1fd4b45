"""Modal analysis of the expanded system: principal Riemann sheet, physical poles.

The eigenvalues ``lambda`` of ``D^(1/m) z = A z`` lie on the ``m`` sheets of the
Riemann surface of ``s^(1/m)`` (thesis Eq 37-41).  Those on the principal sheet,
``-pi/m < arg(lambda) <= pi/m``, are the structural modes, with physical poles
``s = lambda^m``; the others describe creep and relaxation.  The principal-sheet
modes come in conjugate pairs; :func:`principal_modes` returns them sorted by
frequency, as columns ``[v1, conj(v1), v2, conj(v2), ...]`` (thesis Eq 40).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fsf_opt._errors import InputError, SolverError
from fsf_opt.fractional.expanded import FractionalSystem


@dataclass(frozen=True, kw_only=True)
class Modes:
    """Principal-sheet modes of an expanded system.

    Attributes
    ----------
    lam
        Expanded eigenvalues, ``(2k,)``, conjugate pairs ``[l1, conj l1, ...]``
        (a real eigenvalue appears once).
    s
        Physical poles ``lam**m``.
    vectors
        Expanded eigenvectors as columns (thesis Eq 40), normalised so that the
        largest-magnitude entry of each column is 1.
    m
        Base-order denominator.
    """

    lam: np.ndarray
    s: np.ndarray
    vectors: np.ndarray
    m: int

    @property
    def frequencies(self) -> np.ndarray:
        """Damped frequencies ``|Im s|`` of the modes (one per pair), rad/s."""
        return np.abs(self.s[self.pair_starts].imag)

    @property
    def pair_starts(self) -> np.ndarray:
        """Column index of the first member of each mode."""
        starts, i = [], 0
        while i < self.lam.size:
            starts.append(i)
            i += 1 if self.lam[i].imag == 0 else 2
        return np.array(starts, dtype=int)

    @property
    def n_modes(self) -> int:
        """Number of modes (conjugate pairs count once)."""
        return int(self.pair_starts.size)

    def first(self, k: int) -> Modes:
        """The ``k`` lowest-frequency modes (thesis Eq 178-182: the first four)."""
        if not isinstance(k, int | np.integer) or not 1 <= k <= self.n_modes:
            raise InputError(f"`k` (retained modes) must be in 1..{self.n_modes}; got {k!r}")
        starts = self.pair_starts
        stop = starts[k] if k < starts.size else self.lam.size
        return Modes(lam=self.lam[:stop], s=self.s[:stop], vectors=self.vectors[:, :stop],
                     m=self.m)


def eigen(A: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eigenvalues and eigenvectors of ``A`` (clear error if LAPACK fails)."""
    try:
        return np.linalg.eig(A)
    except np.linalg.LinAlgError as exc:  # pragma: no cover - LAPACK failure
        raise SolverError(f"eigen-solve of the expanded system failed: {exc}") from None


def on_principal_sheet(lam: np.ndarray, m: int, *, tol: float = 1e-9) -> np.ndarray:
    """Boolean mask ``|arg(lam)| <= pi/m`` (with relative angular tolerance).

    The sector is closed: a real negative physical pole ``s = -r^m`` (an overdamped
    closed-loop mode) is the conjugate pair ``r e^{+-i pi/m}`` on its two edges, kept
    together as one mode so that the modal matrices stay conjugate-closed (a half-open
    sheet kept only the upper one and could not pair it)."""
    return np.abs(np.angle(lam)) <= np.pi / m * (1 + tol)


def principal_modes(system: FractionalSystem | np.ndarray, m: int | None = None) -> Modes:
    """Principal-sheet modes of ``system`` (or of a bare matrix ``A`` with ``m``).

    Columns are ordered by increasing ``|s|`` (natural frequency), each complex
    mode as the pair ``(v, conj v)`` with ``Im lambda > 0`` first.

    Raises
    ------
    SolverError
        If the principal-sheet eigenvalues do not come in conjugate pairs (the
        eigen-solve is not accurate enough to classify them).
    """
    if isinstance(system, FractionalSystem):
        A, m = system.A, system.m
    else:
        A = np.asarray(system)
        if m is None:
            raise InputError("`m` is required with a bare matrix")
    lam, V = eigen(A)
    keep = on_principal_sheet(lam, m)
    lam, V = lam[keep], V[:, keep]
    scale = max(1.0, float(np.max(np.abs(lam)))) if lam.size else 1.0
    upper = lam.imag > 1e-10 * scale
    real = np.abs(lam.imag) <= 1e-10 * scale
    lam_u, V_u = lam[upper], V[:, upper]
    n_lower = int(np.sum(lam.imag < -1e-10 * scale))
    if n_lower != lam_u.size:
        raise SolverError(f"principal-sheet eigenvalues are not in conjugate pairs "
                          f"({lam_u.size} above, {n_lower} below the real axis)")
    lam_r, V_r = lam[real].real.astype(complex), V[:, real].real.astype(complex)
    all_l = np.concatenate([lam_u, lam_r])
    all_V = np.concatenate([V_u, V_r], axis=1)
    order = np.lexsort((np.angle(all_l), np.abs(all_l ** m)))
    lam_out, cols = [], []
    for i in order:
        v = all_V[:, i]
        v = v / v[np.argmax(np.abs(v))]
        if abs(all_l[i].imag) > 1e-10 * scale:
            lam_out += [all_l[i], np.conj(all_l[i])]
            cols += [v, np.conj(v)]
        else:
            lam_out.append(complex(all_l[i].real))
            cols.append(v.real.astype(complex))
    lam_arr = np.array(lam_out, dtype=complex)
    vec = np.array(cols, dtype=complex).T if cols else np.zeros((A.shape[0], 0), complex)
    return Modes(lam=lam_arr, s=lam_arr ** m, vectors=vec, m=m)
