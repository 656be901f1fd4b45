"""The disturbance index ``J_d = E[z'z]`` in stationary response, and stationary RMS.

For ``x' = A x + B u + B_w w`` with white ``w``, ``E[w(t) w(s)'] = W delta(t - s)``
(``W = 2 pi S0``, two-sided PSD ``S0``, :mod:`fsf_opt.model.loads`), and a stable loop
``u = -F y``, the stationary covariance solves ``A_cl Sigma + Sigma A_cl' + B_w W B_w' =
0``, so::

    J_d = E[x'Qx + u'Ru] = trace((Q + C'F'RFC) Sigma) = trace(P X0),  X0 = B_w W B_w',

the initial-condition index of docs/conventions.md with the load's ``X0``.  Every
existing solver (the accurate index with its error bound, its gradient, the NLP, the
sensor selection, the full-state bound ``J_lqr = trace(S X0)``) therefore serves the
disturbance index unchanged once the problem carries ``Q``, ``R``, ``X0`` of ``J_d``
(:func:`fsf_opt.model.loads.with_index`) and the realised plant carries the
ground-motion shaping filter (:func:`fsf_opt.realised.plant.with_shaping_filter`).  The
filter's states are uncontrollable by ``u``; the CARE of the augmented plant is the
full-information H2 optimum (it feeds the filter states forward), so ``J_lqr`` bounds
every causal controller, the output-feedback designs included.

A single-DOF oscillator ``m x'' + c x' + k x = w`` (``c = 2 zeta omega m``) has
``E[x^2] = pi S0 / (k c) = pi S0 / (2 zeta omega^3 m^2)``.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import solve_continuous_lyapunov

from fsf_opt.model.loads import with_index
from fsf_opt.model.problem import Problem, initial_covariance
from fsf_opt.realised.plant import Plant

__all__ = ["output_maps", "stationary_rms"]


def output_maps(problem: Problem, plant: Plant) -> dict:
    """Rows on the plant state ``xi`` (and on ``u``) of every reported output.

    Returns
    -------
    dict
        ``names``, ``Cx`` (displacements and drifts: ``y = Cx xi``), ``acc_names``,
        ``Ax``, ``Au`` (absolute accelerations ``a = Ax xi + Au u``, ``None`` when the load
        feeds them through directly: a force load), ``actuators``.
    """
    loads = problem.loads
    s, N = problem.structure, plant.N
    disp = plant.T[:N, :]                       # w = disp @ xi[:2N]
    Cx = np.zeros((len(loads.outputs.names), plant.n))
    Cx[:, :2 * N] = loads.outputs.Cw @ disp
    phi = plant.T[N:, N:]                       # w' = Phi b, so w'' = Phi b'
    n_struct = plant.n - plant.n_shaping
    idx = [s.dof_index(a) for a in loads.outputs.acceleration]
    Ax = np.zeros((len(idx), plant.n))
    # absolute = w'' + r a_g: the load term Phi Phi' (-M r) a_g = -r a_g cancels r a_g
    Ax[:, :n_struct] = phi[idx] @ plant.A[N:2 * N, :n_struct]
    Au = phi[idx] @ plant.B[N:2 * N]
    if loads.disturbance.kind != "ground":
        Ax = Au = None
    return {"names": loads.outputs.names, "Cx": Cx, "acc_names": loads.outputs.acceleration,
            "Ax": Ax, "Au": Au, "actuators": s.actuator_labels}


def stationary_rms(problem: Problem, design=None) -> dict:
    """Stationary RMS of every output under the load, for ``design`` on its realised loop
    (``None``: the uncontrolled structure), from one Lyapunov solve.

    These are reported values (scipy's Bartels-Stewart solve, without the error bound of
    the index ``J_d`` itself).

    Returns
    -------
    dict
        ``{"outputs": {name: rms}, "acceleration": {label: rms} (empty for a force load),
        "force": {actuator: rms}, "J_d": E[z'z]}``.
    """
    from fsf_opt.realised.evaluate import realised_loop
    from fsf_opt.realised.plant import realised_plant

    dp = with_index(problem, "disturbance")
    plant = realised_plant(dp)
    maps = output_maps(dp, plant)
    if design is None:
        A, n = plant.A, plant.n
        X0 = plant.covariance(initial_covariance(dp))
        K = np.zeros((plant.B.shape[1], n))
    else:
        loop = realised_loop(dp, design.channels)
        A, n, X0 = loop.closed(design.gain), loop.A.shape[0], loop.X0
        K = np.asarray(design.gain) @ loop.C          # u = -K x
    if np.max(np.linalg.eigvals(A).real) >= 0:
        return {"outputs": dict.fromkeys(maps["names"], np.inf), "acceleration": {},
                "force": {}, "J_d": np.inf}
    Sigma = solve_continuous_lyapunov(A, -X0)
    Sigma = 0.5 * (Sigma + Sigma.T)

    def rms(rows: np.ndarray) -> np.ndarray:
        return np.sqrt(np.clip(np.einsum("ij,jk,ik->i", rows, Sigma, rows), 0.0, None))

    pad = np.zeros((maps["Cx"].shape[0], n - plant.n))
    y = rms(np.hstack([maps["Cx"], pad]))
    u = rms(K)
    out = {"outputs": dict(zip(maps["names"], y.tolist(), strict=True)),
           "force": dict(zip(maps["actuators"], u.tolist(), strict=True)),
           "acceleration": {}}
    if maps["Ax"] is not None and maps["acc_names"]:
        Ax = np.hstack([maps["Ax"], np.zeros((maps["Ax"].shape[0], n - plant.n))])
        a = rms(Ax - maps["Au"] @ K)
        out["acceleration"] = dict(zip(maps["acc_names"], a.tolist(), strict=True))
    q = problem.loads.outputs.q
    R = np.atleast_2d(dp.R)
    out["J_d"] = float(q @ y**2 + np.trace(K @ Sigma @ K.T @ R))
    return out
