"""The realised plant: the structure as an ordinary LTI system (docs/conventions.md, realised loop).

The plant is built in **energy-normalised modal coordinates**: with mass-normalised
modes ``Phi`` (``Phi' M Phi = I``, ``Phi' K Phi = Omega^2``) the physical state is
``x = [w; w'] = T xi`` with ``T = blkdiag(Phi Omega^-1, Phi)``, so that
``xi' Q xi = x' blkdiag(K, M) x`` has ``Q_xi = I`` and every mode carries its energy
on the same scale.  The similarity leaves every cost and eigenvalue unchanged but
makes the Lyapunov equations of the index solvable in floating point: on the ABE
beam with ``X0 = I`` the Hewer-Kenney condition number of the LQR-loop Lyapunov
equation drops from 9e19 (physical coordinates, where the computed ``J`` was 24 %
off ``trace(S X0)``) to 2.6e5 (``J`` agrees with ``trace(S X0)`` to 1e-11).

A viscoelastic term ``K_V D^b w`` (thesis Eq 68) is realised with the same
band-limited Oustaloup filters as the channels: ``D^b`` of each DOF that ``K_V``
couples (of the displacement for ``b < 1``, of the velocity for ``1 < b < 2``),
fed back into the equations of motion; those filter states follow the ``2N``
modal ones.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from fsf_opt.fractional.expanded import Channel
from fsf_opt.model.loads import shaping_filter
from fsf_opt.model.normal_modes import block_congruence, modal_basis, modal_state_space
from fsf_opt.model.problem import Problem


@dataclass(frozen=True, kw_only=True)
class Plant:
    """``xi' = A xi + B u`` of a problem in modal coordinates, with ``x = T xi``.

    Attributes
    ----------
    A, B
        Realised plant matrices (modal coordinates).
    N
        DOFs; ``xi[:2N]`` are the modal states, ``xi[2N:]`` the viscoelastic filter states.
    T, T_inv
        ``[w; w'] = T xi[:2N]`` and its exact inverse.
    n_visco
        Number of states realising ``K_V D^b w``.
    n_shaping
        Number of ground-motion shaping-filter states (the last ones; only for the
        disturbance index, :func:`with_shaping_filter`).
    load_cov
        Their covariance ``Bs 2 pi S0 Bs'`` (the load's equivalent ``X0``) or ``None``.
    """

    A: np.ndarray
    B: np.ndarray
    N: int
    T: np.ndarray
    T_inv: np.ndarray
    n_visco: int = 0
    n_shaping: int = 0
    load_cov: np.ndarray | None = None

    @property
    def n(self) -> int:
        """State dimension."""
        return self.A.shape[0]

    def weight(self, Q: np.ndarray) -> np.ndarray:
        """A weight ``Q`` on ``x = [w; w']`` in plant coordinates, ``blkdiag(T'QT, 0)``."""
        return self._pad(block_congruence(self.T.T, Q, self.N))

    def covariance(self, X0: np.ndarray) -> np.ndarray:
        """A covariance ``X0`` of ``x(0)`` in plant coordinates, ``blkdiag(T^-1 X0 T^-T, 0)``
        (plus the shaping-filter block ``load_cov`` of a disturbance index)."""
        out = self._pad(block_congruence(self.T_inv, X0, self.N))
        if self.load_cov is not None:
            out[self.n - self.n_shaping:, self.n - self.n_shaping:] += self.load_cov
        return out

    def _pad(self, X: np.ndarray) -> np.ndarray:
        out = np.zeros((self.n, self.n))
        out[: 2 * self.N, : 2 * self.N] = 0.5 * (X + X.T)
        return out

    def to_physical(self, xi: np.ndarray) -> np.ndarray:
        """``[w; w']`` from plant states (rows of ``xi`` are states)."""
        return self.T @ xi[: 2 * self.N]

    def measurement_rows(self, problem: Problem, channels: Sequence[Channel]
                         ) -> tuple[np.ndarray, np.ndarray]:
        """Rows of ``xi`` giving each channel DOF's displacement and velocity."""
        idx = [problem.structure.dof_index(c.dof) for c in channels]
        Cd = np.zeros((len(idx), self.n))
        Cv = np.zeros((len(idx), self.n))
        Cd[:, : 2 * self.N] = self.T[idx]
        Cv[:, : 2 * self.N] = self.T[[self.N + j for j in idx]]
        return Cd, Cv


def realised_plant(problem: Problem) -> Plant:
    """The problem's structure as an LTI plant in modal coordinates (viscoelastic term
    realised; for the disturbance index with a ground-motion spectrum, its shaping filter
    appended, :func:`with_shaping_filter`)."""
    plant = _structure_plant(problem)
    if problem.X0_spec != "disturbance":
        return plant
    return with_shaping_filter(problem, plant)


def _structure_plant(problem: Problem) -> Plant:
    """:func:`realised_plant` without a load's shaping filter."""
    s = problem.structure
    N = s.n_dof
    phi, sigma = modal_basis(problem)
    disp = phi / sigma                        # w = disp @ a
    A, B, T, T_inv = modal_state_space(problem)
    if not s.is_viscoelastic:
        return Plant(A=A, B=B, N=N, T=T, T_inv=T_inv)
    from fsf_opt.realised.realisation import DISPLACEMENT, channel_filter

    dofs = np.flatnonzero(np.any(s.K_V != 0, axis=0))
    f = channel_filter(float(s.b), band=problem.band, sections=problem.sections)
    nf = f.n_states
    n = 2 * N + nf * dofs.size
    Aa = np.zeros((n, n))
    Aa[: 2 * N, : 2 * N] = A
    Ba = np.zeros((n, B.shape[1]))
    Ba[: 2 * N] = B
    PhiT_KV = phi.T @ s.K_V
    for k, j in enumerate(dofs):
        i0 = 2 * N + k * nf
        src = np.zeros(2 * N)             # the filter input w_j (or w_j') in modal states
        if f.input == DISPLACEMENT:
            src[:N] = disp[j]
        else:
            src[N:] = phi[j]
        Aa[i0:i0 + nf, i0:i0 + nf] = f.A
        Aa[i0:i0 + nf, : 2 * N] += np.outer(f.B[:, 0], src)
        # realised D^b w_j = C xf + D * input enters b' = ... - Phi' K_V[:, j] D^b w_j
        Aa[N:2 * N, i0:i0 + nf] -= np.outer(PhiT_KV[:, j], f.C[0])
        Aa[N:2 * N, : 2 * N] -= f.D[0, 0] * np.outer(PhiT_KV[:, j], src)
    return Plant(A=Aa, B=Ba, N=N, T=T, T_inv=T_inv, n_visco=nf * dofs.size)


def with_shaping_filter(problem: Problem, plant: Plant) -> Plant:
    """``plant`` with the ground-motion shaping filter of ``problem.loads`` appended (its
    output ``a_g`` enters as the force ``E a_g = -M r a_g``), or ``plant`` itself for a white
    spectrum.  The filter's covariance block is ``Bs 2 pi S0 Bs'``."""
    d = problem.loads.disturbance
    filt = shaping_filter(d)
    if filt is None:
        return plant
    As, Bs, Cs = filt
    N, n, ns = plant.N, plant.n, As.shape[0]
    phi, _ = modal_basis(problem)
    A = np.zeros((n + ns, n + ns))
    A[:n, :n] = plant.A
    A[n:, n:] = As
    A[N:2 * N, n:] = (phi.T @ d.E) @ Cs
    B = np.vstack([plant.B, np.zeros((ns, plant.B.shape[1]))])
    return Plant(A=A, B=B, N=N, T=plant.T, T_inv=plant.T_inv, n_visco=plant.n_visco,
                 n_shaping=ns, load_cov=d.intensity * (Bs @ Bs.T))
