r"""The sampled-data loop: continuous realised plant, zero-order hold, discrete controller.

The plant is the realised plant of :mod:`fsf_opt.realised.plant` (the structure in
modal coordinates, the viscoelastic ``K_V D^b w`` term realised by its Oustaloup
filters), ``xp' = Ap xp + Bp u``, with ``u`` held constant over each period
``T = 1 / rate`` (zero-order hold) and the measured signals ``v = Cv xp`` sampled at
``t_k = k T``.  With the discrete controller ``xc+ = Ac xc + Bc v``,
``u = Cc xc + Dc v`` (:mod:`fsf_opt.realised.discrete`) and ``Phi = expm(Ap T)``,
``Gamma = int_0^T expm(Ap s) ds Bp``, the loop is ``x[k+1] = Ad x[k]`` with

* no delay, ``x = [xp; xc]``: ``u_k = Cc xc_k + Dc Cv xp_k`` is applied at ``t_k``;
* one sample of computation delay, ``x = [xp; xc; ud]``: the ``u`` computed at
  ``t_k`` is applied over ``[t_(k+1), t_(k+2))``.

**Index.**  ``J_d = E int_0^inf (xp'Q xp + u'R u) dt`` of the sampled-data loop,
*including the intersample cost*: over one period the integrand is a quadratic form
of ``zeta_k = [xp_k; u_k]``, ``zeta' Qd zeta`` with
``Qd = int_0^T E(s)' blkdiag(Q, R) E(s) ds``, ``E(s) = expm([[Ap, Bp], [0, 0]] s)``
(Van Loan 1978), so ``J_d = trace(P X0)`` with ``Ad' P Ad - P + M' Qd M = 0``
(``zeta_k = M x_k``) -- the exact continuous-time index of the hybrid loop, with the
same ``Q``, ``R`` and ``X0`` as the continuous realised loop (controller at rest).

References
----------
C. F. Van Loan, "Computing integrals involving the matrix exponential", IEEE Trans.
Automat. Control 23(3) (1978) 395-404.
T. Chen, B. Francis, *Optimal Sampled-Data Control Systems*, Springer, 1995.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from fsf_opt.fractional.responses import StructureResponse, TimeResponse
from fsf_opt.fractional.structure_response import check_history, dof_vector
from fsf_opt.model.problem import initial_covariance
from fsf_opt.realised.context import context
from fsf_opt.realised.discrete import DiscreteController, measured_rows
from fsf_opt.realised.plant import Plant

__all__ = ["SampledLoop", "sampled_loop", "zoh", "sampled_cost", "simulate_structure_sampled"]


def zoh(A: np.ndarray, B: np.ndarray, T: float) -> tuple[np.ndarray, np.ndarray]:
    """``(expm(A T), int_0^T expm(A s) ds B)`` from one exponential of ``[[A, B], [0, 0]]``."""
    n, m = B.shape
    F = np.zeros((n + m, n + m))
    F[:n, :n] = A
    F[:n, n:] = B
    E = sla.expm(F * T)
    return E[:n, :n], E[:n, n:]


@dataclass(frozen=True, kw_only=True)
class SampledLoop:
    """``x[k+1] = A x[k]`` of the sampled-data loop (module docstring).

    Attributes
    ----------
    A : ndarray
        Closed-loop transition matrix over one period.
    M : ndarray
        ``[xp_k; u_k] = M x_k``: plant state and the input held over ``[t_k, t_(k+1))``.
    Phi, Gamma : ndarray
        Zero-order-hold plant.
    Cv : ndarray
        Measured signals ``v = Cv xp``.
    controller : DiscreteController
    plant : Plant
    Q, R, X0 : ndarray
        Plant weight, input weight and plant initial covariance (plant coordinates).
    delay : bool
        Whether one sample of computation delay is modelled.
    """

    A: np.ndarray
    M: np.ndarray
    Phi: np.ndarray
    Gamma: np.ndarray
    Cv: np.ndarray
    controller: DiscreteController
    plant: Plant
    Q: np.ndarray
    R: np.ndarray
    X0: np.ndarray
    delay: bool

    @property
    def rate(self) -> float:
        """Sampling rate in Hz."""
        return self.controller.rate

    @property
    def n_plant(self) -> int:
        """Plant states (the first of ``x``)."""
        return self.Phi.shape[0]

    def initial_covariance(self) -> np.ndarray:
        """``X0`` on the plant states, controller (and delay) states at rest."""
        n = self.A.shape[0]
        out = np.zeros((n, n))
        out[: self.n_plant, : self.n_plant] = self.X0
        return out


def sampled_loop(problem, design, controller: DiscreteController, *,
                 delay: bool = False) -> SampledLoop:
    """Assemble the sampled-data loop of ``design`` with ``controller`` (module docstring)."""
    plant = context(problem).plant
    Phi, Gam = zoh(plant.A, plant.B, 1.0 / controller.rate)
    Cv = measured_rows(plant, problem, design)
    Ac, Bc, Cc, Dc = controller.A, controller.B, controller.C, controller.D
    n_p, n_c, m = Phi.shape[0], Ac.shape[0], Gam.shape[1]
    n = n_p + n_c + (m if delay else 0)
    A = np.zeros((n, n))
    M = np.zeros((n_p + m, n))
    M[:n_p, :n_p] = np.eye(n_p)
    pc = slice(n_p, n_p + n_c)
    A[pc, :n_p] = Bc @ Cv
    A[pc, pc] = Ac
    if delay:
        pu = slice(n_p + n_c, n)
        A[:n_p, :n_p] = Phi
        A[:n_p, pu] = Gam
        A[pu, :n_p] = Dc @ Cv
        A[pu, pc] = Cc
        M[n_p:, pu] = np.eye(m)
    else:
        A[:n_p, :n_p] = Phi + Gam @ Dc @ Cv
        A[:n_p, pc] = Gam @ Cc
        M[n_p:, :n_p] = Dc @ Cv
        M[n_p:, pc] = Cc
    return SampledLoop(A=A, M=M, Phi=Phi, Gamma=Gam, Cv=Cv, controller=controller,
                       plant=plant, Q=plant.weight(problem.Q), R=np.asarray(problem.R, float),
                       X0=plant.covariance(initial_covariance(problem)), delay=delay)


def intersample_weight(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray,
                       T: float) -> np.ndarray:
    """``Qd = int_0^T E(s)' blkdiag(Q, R) E(s) ds`` by Van Loan's block exponential."""
    n, m = B.shape
    nz = n + m
    F = np.zeros((nz, nz))
    F[:n, :n] = A
    F[:n, n:] = B
    W = sla.block_diag(Q, R)
    H = np.zeros((2 * nz, 2 * nz))
    H[:nz, :nz] = -F.T
    H[:nz, nz:] = W
    H[nz:, nz:] = F
    E = sla.expm(H * T)
    Qd = E[nz:, nz:].T @ E[:nz, nz:]
    return 0.5 * (Qd + Qd.T)


def sampled_cost(loop: SampledLoop) -> float:
    """``J_d`` of the sampled-data loop with the intersample cost (module docstring).

    Returns ``inf`` when the loop is not Schur stable.
    """
    if np.max(np.abs(np.linalg.eigvals(loop.A))) >= 1.0:
        return float("inf")
    Qd = intersample_weight(loop.plant.A, loop.plant.B, loop.Q, loop.R, 1.0 / loop.rate)
    W = loop.M.T @ Qd @ loop.M
    P = sla.solve_discrete_lyapunov(loop.A.T, 0.5 * (W + W.T))
    return float(np.trace(P @ loop.initial_covariance()))


def _initial_state(loop: SampledLoop, w0, v0, history: str) -> np.ndarray:
    """Plant from ``(w0, v0)``; filters (plant and controller) in steady state with the past."""
    N, plant = loop.plant.N, loop.plant
    n_p, n_c = loop.n_plant, loop.controller.n_states
    x = np.zeros(loop.A.shape[0])
    x[: 2 * N] = plant.T_inv @ np.r_[w0, v0]
    past = {"released": np.r_[w0, 0 * v0], "relaxed": np.r_[w0, v0],
            "rest": np.zeros(2 * N)}[history]
    xp_past = np.zeros(n_p)
    xp_past[: 2 * N] = plant.T_inv @ past
    if n_p > 2 * N and np.any(past):
        f = slice(2 * N, n_p)
        x[f] = xp_past[f] = -np.linalg.solve(plant.A[f, f], plant.A[f, : 2 * N] @ xp_past[: 2 * N])
    c = loop.controller
    v_past = loop.Cv @ xp_past
    if n_c:
        x[n_p:n_p + n_c] = np.linalg.solve(np.eye(n_c) - c.A, c.B @ v_past)
    if loop.delay:
        x[n_p + n_c:] = c.C @ x[n_p:n_p + n_c] + c.D @ v_past
    return x


def simulate_structure_sampled(problem, design, loop: SampledLoop, w0: object, v0: object,
                               duration: float, *, substeps: int = 1,
                               history: str = "released") -> StructureResponse:
    """Response of the sampled-data loop, ``substeps`` points per period (intersample exact).

    Initial conditions as :func:`fsf_opt.realised.simulate.simulate_structure_realised`
    (the discrete filters start in their steady state with the past of ``history``).

    Returns
    -------
    StructureResponse
        ``loop = "sampled"``; ``u`` is the held input on each interval.
    """
    history = check_history(history)
    s = problem.structure
    labels = list(s.dof_labels)
    w0 = dof_vector(w0, labels, "w0")
    v0 = dof_vector(v0, labels, "v0")
    T = 1.0 / loop.rate
    steps = int(np.ceil(float(duration) / T))
    sub = max(1, int(substeps))
    Phi_s, Gam_s = zoh(loop.plant.A, loop.plant.B, T / sub)
    x = _initial_state(loop, w0, v0, history)
    n_p = loop.n_plant
    X = np.empty((steps * sub + 1, n_p))
    U = np.empty((steps * sub + 1, s.n_inputs))
    for k in range(steps):
        u = loop.M[n_p:] @ x
        xp = x[:n_p]
        for j in range(sub):
            X[k * sub + j], U[k * sub + j] = xp, u
            xp = Phi_s @ xp + Gam_s @ u
        x = loop.A @ x
    X[-1], U[-1] = x[:n_p], loop.M[n_p:] @ x
    t = np.arange(steps * sub + 1) * (T / sub)
    phys = X[:, : 2 * s.n_dof] @ loop.plant.T.T
    state = TimeResponse(t=t, z=X, order=1.0, method="expm",
                         reason=f"sampled-data loop at {loop.rate:g} Hz, zero-order hold")
    return StructureResponse(t=t, w=phys[:, : s.n_dof], v=phys[:, s.n_dof:], u=U,
                             loop="sampled", history=history, design_method=design.method,
                             dof_labels=tuple(labels), actuator_labels=tuple(s.actuator_labels),
                             state=state)
