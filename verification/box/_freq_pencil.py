r"""Frequency-domain exclusion of eigenvalues from a ray segment over a box.

For an :class:`~verification.box._affine_loop.AffineLoop` ``A(q) = A_fix + P L M(q)^-1
F(q)`` the *pencil*

.. math:: \mathcal P(s, q) = \begin{pmatrix} s I_n - A_{fix} & -P L \\
          -F(q) & M(q) \end{pmatrix}, \qquad
          \det \mathcal P(s, q) = \det M(q) \, \det(s I - A(q))

(Schur complement of the ``M`` block) is **affine in s and in q**: the parameter-free
channel filters and the plant's kinematic rows stay in ``A_fix`` and are never inverted,
so nothing in the test depends on how close the closed-loop eigenvalues come to the
filter poles.  Where ``M(q)`` is invertible (the model; the box bounds of
:mod:`verification.box._box_bound` check it on every box they prove), ``s`` is an eigenvalue
of ``A(q)`` iff ``P(s, q)`` is singular.

**Cell test.**  A cell is a segment ``{r e^{i theta} : r0 <= r <= r1}`` times a box
``|q - c| <= w``.  With the floating-point centre ``s_c`` (``|s - s_c| <= rho_s`` on the
segment: the half-length plus the rounding of ``r_c (cos theta, sin theta)``), ``P_c =
P(s_c, c)`` (computed with entrywise radii: :func:`verification.box._box_bound.centre_parts`)
and any matrix ``Y`` (``~ P_c^-1``, taken as exact),

.. math:: I - Y \mathcal P(s, q) = (I - Y P_c) - (s - s_c)\, Y \,\mathrm{diag}(I_n, 0)
          - \sum_k \delta_k \, Y_{:, n:} (-F_k \;\; M_k)

exactly, so ``|I - Y P(s, q)| <= Ebar`` entrywise for every point of the cell, with
``Ebar = |I - Y P_c| + rho_s |Y_{:, :n}| + sum_k w_k |Y_{:, n:} G_k|`` (``G_k = (-F_k
M_k)``, each product with its rounding radius, :func:`verification.box._box_bound._mul`).  If
``rho(Ebar) < 1`` then ``rho(I - Y P) <= rho(|I - Y P|) <= rho(Ebar) < 1`` (monotonicity
of the Perron root, Horn & Johnson 1985, Thm 8.1.18), so ``Y P(s, q)`` and ``P(s, q)`` are
nonsingular on the whole cell.  ``rho(Ebar)`` is bounded above by the Collatz-Wielandt
quotient ``max_i (Ebar d)_i / d_i`` for a positive ``d`` (a power-iteration Perron vector;
any positive ``d`` is valid), rounded upwards.  The conjugate ray needs no test:
``P(conj s, q) = conj P(s, q)`` (real data).

A failing cell is split in half along ``r`` or along the parameter whose term contributes
most to the quotient (:func:`exclude_segment`); that choice affects speed only.

References
----------
R. A. Horn, C. R. Johnson, *Matrix Analysis*, Cambridge 1985.
S. M. Rump, "Verification methods", Acta Numerica 19 (2010) 287-449 (approximate-inverse
tests of nonsingularity).
"""

from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass

import numpy as np

from ._affine_loop import AffineLoop
from ._box_bound import _U, _gam, _mul, centre_parts


@dataclass(frozen=True)
class SegmentResult:
    """Outcome of :func:`exclude_segment`: ``proved`` (no eigenvalue of ``A(q)`` on the
    segment ``[0, radius] e^{i theta}`` for any ``q`` of the box), cells analysed."""

    proved: bool
    cells: int
    radius: float
    reason: str = ""


def _collatz(E: np.ndarray) -> tuple[float, np.ndarray]:
    """``(alpha, d)``: a positive ``d`` and an upper bound ``alpha >= rho(E)`` (``E >= 0``)."""
    m = E.shape[0]
    d = np.ones(m)
    eps = 1e-9 * float(E.max(initial=0.0)) + 1e-300
    for _ in range(40):
        d_new = E @ d + eps * d.sum()
        top = d_new.max()
        if not np.isfinite(top) or top <= 0:
            break
        d_new = np.maximum(d_new / top, 1e-200)
        if np.max(np.abs(d_new - d)) < 1e-9:
            d = d_new
            break
        d = d_new
    q = (E @ d) * (1 + 2 * _gam(m)) / d
    return float(q.max(initial=0.0)) * (1 + 4 * _U), d


def pencil_cell(loop: AffineLoop, r0: float, r1: float, lo: np.ndarray, hi: np.ndarray,
                cs: tuple[float, float]) -> tuple[float, float, np.ndarray]:
    """Cell test (module docstring) on ``[r0, r1] e^{i theta}`` x ``[lo, hi]``, with
    ``cs = (cos theta, sin theta)`` in floating point.  Returns ``(alpha, t_s, t_q)``:
    the bound ``alpha >= rho(Ebar)`` (the cell is proved if ``alpha < 1``) and the shares
    of the ``s`` term and of each parameter in the quotient (for splitting only)."""
    n, N = loop.A_fix.shape[0], loop.M0.shape[0]
    c, w, Mc, Fc, eM, eF = centre_parts(loop, lo, hi)
    rc = 0.5 * (r0 + r1)
    rho_s = (max(r1 - rc, rc - r0) + 8 * _U * abs(rc)) * (1 + 8 * _U) + 1e-300
    sc = complex(rc * cs[0], rc * cs[1])
    m = n + N
    P = np.zeros((m, m), complex)
    P[:n, :n] = -loop.A_fix
    P[np.arange(n), np.arange(n)] += sc
    P[loop.rows, n:] = -loop.L
    P[n:, :n] = -Fc
    P[n:, n:] = Mc
    R0 = np.zeros((m, m))
    R0[np.arange(n), np.arange(n)] = 2 * _U * np.abs(np.diag(P)[:n])
    R0[n:, :n] = eF
    R0[n:, n:] = eM
    try:
        Y = np.linalg.inv(P)
    except np.linalg.LinAlgError:
        return np.inf, 1.0, np.zeros(len(w))
    if not np.isfinite(Y).all():
        return np.inf, 1.0, np.zeros(len(w))
    YP, eYP = _mul(Y, 0.0, P, R0)
    Ec = np.abs(np.eye(m) - YP) * (1 + 2 * _U) + eYP
    S = np.zeros((m, m))
    S[:, :n] = rho_s * np.abs(Y[:, :n]) * (1 + 2 * _U)
    terms = []
    for k in range(len(w)):
        Gk = np.zeros((N, m))
        if loop.Fk[k] is not None:
            Gk[:, :n] = -loop.Fk[k]
        if loop.Mk[k] is not None:
            Gk[:, n:] = loop.Mk[k]
        if not Gk.any() or w[k] == 0:
            terms.append(None)
            continue
        Z, eZ = _mul(Y[:, n:], 0.0, Gk, 0.0)
        terms.append(w[k] * (np.abs(Z) + eZ) * (1 + 2 * _U))
    Ebar = Ec + S
    for t in terms:
        if t is not None:
            Ebar = Ebar + t
    Ebar = Ebar * (1 + 2 * (len(w) + 3) * _U)
    alpha, d = _collatz(Ebar)
    share = lambda T: float(np.max((T @ d) / d))  # noqa: E731
    t_q = np.array([0.0 if t is None else share(t) for t in terms])
    return alpha, share(S), t_q


def exclude_segment(loop: AffineLoop, radius: float, lo: np.ndarray, hi: np.ndarray,
                    theta: float, *, max_cells: int = 4000, deadline: float = np.inf
                    ) -> SegmentResult:
    """Prove by branch and bound that no ``A(q)``, ``q`` in ``[lo, hi]``, has an
    eigenvalue on ``{r e^{+-i theta} : 0 <= r <= radius}`` (module docstring); stops
    unproved after ``max_cells`` cells or at the CPU time ``deadline``
    (``time.process_time``)."""
    cs = (float(np.cos(theta)), float(np.sin(theta)))
    radius = float(np.nextafter(radius, np.inf))
    queue = deque([(0.0, radius, np.asarray(lo, float), np.asarray(hi, float))])
    cells = 0
    while queue:
        if cells >= max_cells or time.process_time() > deadline:
            why = f"{max_cells} cells" if cells >= max_cells else "CPU budget"
            return SegmentResult(False, cells, radius, f"frequency test: {why} used up, "
                                 f"{len(queue)} cell(s) left")
        r0, r1, clo, chi = queue.popleft()
        cells += 1
        alpha, t_s, t_q = pencil_cell(loop, r0, r1, clo, chi, cs)
        if alpha < 1.0:
            continue
        t_q = np.where(chi - clo > 1e-12 * np.maximum(1.0, np.abs(chi)), t_q, -1.0)
        if r1 - r0 > 1e-12 * max(1.0, r1) and t_s >= t_q.max(initial=-1.0):
            mid = 0.5 * (r0 + r1)
            queue.extend([(r0, mid, clo, chi), (mid, r1, clo, chi)])
            continue
        if t_q.max(initial=-1.0) <= 0:
            return SegmentResult(False, cells, radius, "frequency test: a cell cannot "
                                 "be split further")
        k = int(np.argmax(t_q))
        mid = 0.5 * (clo[k] + chi[k])
        a_hi, b_lo = chi.copy(), clo.copy()
        a_hi[k], b_lo[k] = mid, mid
        queue.extend([(r0, r1, clo, a_hi), (r0, r1, b_lo, chi)])
    return SegmentResult(True, cells, radius, f"no eigenvalue on the ray up to |s| = "
                         f"{radius:.4g} ({cells} cells)")
