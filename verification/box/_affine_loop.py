"""Closed loops whose parameter dependence is ``M(q)^-1`` times affine.

Both loops of a design have the structure

    A(q) = A_fix + P L M(q)^-1 F(q),     M(q), F(q) affine in q,

where ``P`` puts an ``N``-row block into the rows ``rows`` of the state:

* **ideal loop** (expanded system, docs/conventions.md): only the top block row depends
  on ``q``; ``L = I`` and ``F(q) = -K(q) E_0 - C(q) E_1 - K_V(q) E_b - D G* C_y``
  (``E_h`` places an ``N x N`` block into the columns of ``D^h w``);
* **realised loop** in the **nominal** modal coordinates ``xi = T0^-1 [w; w']``
  (:mod:`fsf_opt.realised.plant`): only the modal-velocity rows depend on ``q``;
  ``L = Phi0' M0`` and ``F(q) = -K(q) W - C(q) V - K_V(q) Z + D U`` with ``W``, ``V``
  the maps from the state to ``w`` and ``w'``, ``Z`` the realised ``D^b w`` of the
  viscoelastic filters and ``U = -G* C_r`` the control.  The channel filters and the
  measurement rows are physical quantities, so they do not depend on ``q``.

:class:`AffineLoop` stores ``A_fix``, ``rows``, ``L``, ``M(q0)``, ``F(q0)`` and the exact
derivatives ``M_k``, ``F_k`` (the model is affine, :mod:`fsf_opt.model.uncertainty`).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from fsf_opt.fractional.design import Design
from fsf_opt.model.problem import Problem
from fsf_opt.model.uncertainty import Uncertainty


@dataclass(frozen=True, kw_only=True)
class AffineLoop:
    """``A(q) = A_fix + P L M(q)^-1 F(q)`` (see module docstring)."""

    A_fix: np.ndarray
    rows: np.ndarray
    L: np.ndarray
    M0: np.ndarray
    F0: np.ndarray
    Mk: tuple[np.ndarray | None, ...]
    Fk: tuple[np.ndarray | None, ...]
    q0: np.ndarray
    order: float
    kind: str  # "ideal" or "realised"

    def parts(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``M(q)`` and ``F(q)``."""
        d = np.asarray(q, dtype=float) - self.q0
        M, F = self.M0.copy(), self.F0.copy()
        for dk, Mk, Fk in zip(d, self.Mk, self.Fk, strict=True):
            if Mk is not None:
                M += dk * Mk
            if Fk is not None:
                F += dk * Fk
        return M, F

    @cached_property
    def sparse(self) -> dict:
        """``{"A_fix": (S, |S|), k: (S, |S|)}``: CSR copies of ``A_fix`` and of the ``F_k``
        and of their moduli (the kinematic rows and most derivatives are very sparse;
        the box bounds multiply by them on every sub-box: speed only)."""
        from scipy.sparse import csr_matrix

        pair = lambda a: (csr_matrix(a), csr_matrix(np.abs(a)))  # noqa: E731
        out = {"A_fix": pair(self.A_fix)}
        out.update({k: pair(F) for k, F in enumerate(self.Fk) if F is not None})
        return out

    def matrix(self, q: np.ndarray) -> np.ndarray:
        """``A(q)``."""
        M, F = self.parts(q)
        A = self.A_fix.copy()
        A[self.rows] += self.L @ np.linalg.solve(M, F)
        return A


def ideal_affine_loop(problem: Problem, design: Design, unc: Uncertainty) -> AffineLoop:
    """The ideal loop of ``design`` as an :class:`AffineLoop` over ``unc``."""
    from fractions import Fraction

    from fsf_opt.fractional.design import ideal_loop_matrix

    s = problem.structure
    A, m = ideal_loop_matrix(problem, design)
    N, nb = s.n_dof, 2 * m
    n = A.shape[0]

    def place(mat: np.ndarray | None, order: Fraction) -> np.ndarray | None:
        if mat is None:
            return None
        out = np.zeros((N, n))
        j = nb - 1 - int(order * m)
        out[:, j * N:(j + 1) * N] = -mat
        return out

    def force(K, C, KV) -> np.ndarray:
        out = place(K, Fraction(0)) + place(C, Fraction(1))
        if KV is not None and s.b is not None:
            out += place(KV, Fraction(s.b))
        return out

    rows = np.arange(N)
    M0 = np.array(s.M)
    F0 = force(s.K, s.C, s.K_V) + _feedback(problem, design)
    A_fix = A.copy()
    A_fix[rows] = 0.0
    Mk, Fk = [], []
    for p in unc.parameters:
        Mk.append(None if p.dM is None else np.array(p.dM))
        zero = np.zeros((N, N))
        has = any(x is not None for x in (p.dK, p.dC, p.dKV))
        Fk.append(force(zero if p.dK is None else p.dK, zero if p.dC is None else p.dC,
                        p.dKV) if has else None)
    return AffineLoop(A_fix=A_fix, rows=rows, L=np.eye(N), M0=M0, F0=F0, Mk=tuple(Mk),
                      Fk=tuple(Fk), q0=unc.nominal(), order=1.0 / m, kind="ideal")


def _feedback(problem: Problem, design: Design) -> np.ndarray:
    """``-D G* C_y`` (``N x n``) of the ideal loop, exactly (no ``M M^-1``)."""
    from fsf_opt.fractional.expanded import expand

    fs = expand(problem.structure, problem.n, extra_orders=[c.order for c in design.channels])
    return -problem.structure.D @ np.asarray(design.gain, float) @ fs.output_matrix(
        design.channels)


def realised_affine_loop(problem: Problem, design: Design, unc: Uncertainty) -> AffineLoop:
    """The realised loop of ``design`` in the nominal modal coordinates over ``unc``, with
    identical channel filters merged (:func:`fsf_opt.realised.merged.merged_loop`: the
    eigenvalues it drops are the filters' own poles, real and negative for every ``q``,
    since no parameter enters a filter)."""
    from fsf_opt.realised.merged import merged_loop

    s = problem.structure
    N = s.n_dof
    ml = merged_loop(problem, design.channels, design.gain)
    A = ml.A
    n = A.shape[0]
    plant = ml.plant
    T = plant.T
    W = np.zeros((N, n))
    W[:, :2 * N] = T[:N]
    V = np.zeros((N, n))
    V[:, :2 * N] = T[N:]
    U = ml.U
    Z = _visco_map(problem, plant, n)
    KV = s.K_V if s.is_viscoelastic else None

    def force(K, C, KVm) -> np.ndarray:
        out = -K @ W - C @ V
        if KVm is not None and Z is not None:
            out -= KVm @ Z
        return out

    rows = np.arange(N, 2 * N)
    F0 = force(s.K, s.C, KV) + s.D @ U
    A_fix = A.copy()
    A_fix[rows] = 0.0
    Mk, Fk = [], []
    zero = np.zeros((N, N))
    for p in unc.parameters:
        Mk.append(None if p.dM is None else np.array(p.dM))
        has = any(x is not None for x in (p.dK, p.dC, p.dKV))
        Fk.append(force(zero if p.dK is None else p.dK, zero if p.dC is None else p.dC,
                        p.dKV) if has else None)
    L = np.array(plant.T_inv[N:, N:])
    return AffineLoop(A_fix=A_fix, rows=rows, L=L, M0=np.array(s.M), F0=F0, Mk=tuple(Mk),
                      Fk=tuple(Fk), q0=unc.nominal(), order=1.0, kind="realised")


def _visco_map(problem: Problem, plant, n: int) -> np.ndarray | None:
    """``Z`` (``N x n``): the realised ``D^b w_j`` of each padded DOF (plant.py's wiring)."""
    s = problem.structure
    if not s.is_viscoelastic:
        return None
    from fsf_opt.realised.realisation import DISPLACEMENT, channel_filter

    N = s.n_dof
    dofs = np.flatnonzero(np.any(s.K_V != 0, axis=0))
    f = channel_filter(float(s.b), band=problem.band, sections=problem.sections)
    Z = np.zeros((N, n))
    for k, j in enumerate(dofs):
        i0 = 2 * N + k * f.n_states
        Z[j, i0:i0 + f.n_states] = f.C[0]
        src = plant.T[j] if f.input == DISPLACEMENT else plant.T[N + j]
        Z[j, :2 * N] += f.D[0, 0] * src
    return Z


def loops_for(problem: Problem, design: Design, unc: Uncertainty, loop: str
              ) -> dict[str, AffineLoop]:
    """The affine loops ``{"ideal": ..., "realised": ...}`` that ``loop`` asks for."""
    out = {}
    if loop in ("ideal", "both", "sampled"):
        out["ideal"] = ideal_affine_loop(problem, design, unc)
    if loop in ("realised", "both", "sampled"):
        out["realised"] = realised_affine_loop(problem, design, unc)
    return out
