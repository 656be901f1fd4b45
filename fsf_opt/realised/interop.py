"""Export realised loops and plants as python-control ``StateSpace`` objects.

The realised loop of a design (:func:`fsf_opt.realised.evaluate.realised_loop`: the plant in
modal coordinates plus the Oustaloup channel filters) closed by ``u = -G* y`` is an
ordinary LTI system, so it can be handed to python-control for Bode plots,
``initial_response``, ``forced_response``, norms and so on.  Signals:

inputs, ``inputs="force"`` (default)
    one disturbance force per actuator, ``f_<actuator>``, added to the control
    force: ``M w'' + ... = D (u + f)``.
inputs, ``inputs="initial"``
    the columns ``F`` of a factor ``F F' = X0`` of the performance index's initial
    covariance (docs/conventions.md), ``x0_<k>``: the impulse response from input ``k`` is the
    free response from ``x(0) = F e_k`` (filters at rest).
outputs, ``outputs="response"`` (default)
    the displacement of every DOF (named by its DOF label), then the control
    effort ``u = -G* y`` of every actuator (``u_<actuator>``).
outputs, ``outputs="performance"``
    ``[Q^(1/2) x; R^(1/2) u]``, so that with ``inputs="initial"`` the squared H2
    norm is the index ``J = trace(P X0)`` of :func:`fsf_opt.realised.performance.closed_loop_cost`.

States are named ``xi<k>`` (modal plant states, ``[w; w'] = T xi``; :mod:`fsf_opt.realised.plant`)
then ``xf<k>`` (viscoelastic and channel filter states).  ``D = 0`` throughout.

python-control is imported lazily (it is slow to import).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from fsf_opt._errors import InputError

__all__ = ["plant_statespace", "to_statespace"]

_INPUTS = ("force", "initial")
_OUTPUTS = ("response", "performance")


def _psd_factor(X: np.ndarray, name: str) -> np.ndarray:
    """``F`` with ``F F' = X`` (eigen-factor of a symmetric PSD matrix, zero columns dropped)."""
    lam, V = np.linalg.eigh(0.5 * (X + X.T))
    scale = max(float(np.max(np.abs(lam))), 1e-300)
    if lam[0] < -1e-10 * scale:
        raise InputError(f"`{name}` must be positive semidefinite (smallest eigenvalue "
                         f"{lam[0]:.3e})")
    keep = lam > 1e-14 * scale
    return V[:, keep] * np.sqrt(lam[keep])


def _state_names(n_plant: int, n: int) -> list[str]:
    return [f"xi{k}" for k in range(n_plant)] + [f"xf{k}" for k in range(n - n_plant)]


def to_statespace(problem: Any, design: Any, *, inputs: str = "force",
                  outputs: str = "response") -> Any:
    """The realised closed loop of ``design`` as a python-control ``StateSpace``.

    Parameters
    ----------
    problem : Problem
    design : Design
    inputs : {"force", "initial"}
        Disturbance forces at the actuators, or the initial-condition inputs of the
        performance index (module docstring).
    outputs : {"response", "performance"}
        Displacements and control effort, or the performance output whose squared H2
        norm is ``J`` (with ``inputs="initial"``).

    Returns
    -------
    control.StateSpace
        ``A = A_loop - B G* C`` of :func:`fsf_opt.realised.evaluate.realised_loop`.

    Raises
    ------
    InputError
        Unknown ``inputs`` or ``outputs``, or a gain of the wrong shape.
    """
    import control

    from fsf_opt._validate import as_matrix
    from fsf_opt.realised.evaluate import realised_loop

    if inputs not in _INPUTS:
        raise InputError(f"`inputs` must be one of {_INPUTS}; got {inputs!r}")
    if outputs not in _OUTPUTS:
        raise InputError(f"`outputs` must be one of {_OUTPUTS}; got {outputs!r}")
    s = problem.structure
    loop = realised_loop(problem, design.channels)
    G = as_matrix(design.gain, "gain", shape=(loop.B.shape[1], loop.C.shape[0]))
    A = loop.closed(G)
    n, N = A.shape[0], s.n_dof
    acts = list(s.actuator_labels)
    if inputs == "force":
        Bw = loop.B
        in_names = [f"f_{a}" for a in acts]
    else:
        Bw = _psd_factor(loop.X0, "X0")
        in_names = [f"x0_{k}" for k in range(Bw.shape[1])]
    K_u = -G @ loop.C                               # u = K_u x
    if outputs == "response":
        Cw = np.zeros((N, n))
        Cw[:, :2 * N] = loop.plant.T[:N]            # w = T[:N] xi
        C = np.vstack([Cw, K_u])
        out_names = list(s.dof_labels) + [f"u_{a}" for a in acts]
    else:
        Qh = _psd_factor(loop.Q, "Q").T
        Rh = np.linalg.cholesky(np.asarray(loop.R, dtype=float)).T
        C = np.vstack([Qh, Rh @ K_u])
        out_names = [f"zq{k}" for k in range(Qh.shape[0])] + \
            [f"zr{k}" for k in range(Rh.shape[0])]
    return control.ss(A, Bw, C, np.zeros((C.shape[0], Bw.shape[1])), inputs=in_names,
                      outputs=out_names, states=_state_names(2 * N, n),
                      name=f"{problem.name}:{design.method}")


def plant_statespace(problem: Any) -> Any:
    """The realised open-loop plant as a python-control ``StateSpace``.

    Inputs are the actuator forces ``u`` (one per actuator, named by its label);
    outputs the displacements (DOF labels) then the velocities (``<dof>_dot``),
    ``[w; w'] = T xi``; states ``xi<k>`` (modal) then ``xf<k>`` (viscoelastic filters).

    Parameters
    ----------
    problem : Problem

    Returns
    -------
    control.StateSpace
    """
    import control

    from fsf_opt.realised.context import context

    s = problem.structure
    plant = context(problem).plant
    N, n = s.n_dof, plant.n
    C = np.zeros((2 * N, n))
    C[:, :2 * N] = plant.T
    return control.ss(plant.A, plant.B, C, np.zeros((2 * N, s.n_inputs)),
                      inputs=list(s.actuator_labels),
                      outputs=list(s.dof_labels) + [f"{d}_dot" for d in s.dof_labels],
                      states=_state_names(2 * N, n), name=f"{problem.name}:plant")
