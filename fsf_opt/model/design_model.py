"""The design model of a large FE model: its lowest modes, in sensor coordinates.

A problem file may ask for the designs to be optimised on a modal truncation::

    [design_model]
    modes = 60        # the 60 lowest modes of the FE model

The truncation is a Galerkin projection ``w = V z`` onto the span of the ``r`` lowest
mass-normalised modes ``Phi_r``, in coordinates chosen so that every sensor DOF of the
problem (``sensors.candidates``, ``baseline.sensors``, ``baseline.reduced_sensors``) is
itself a coordinate: with ``S`` the rows of those DOFs,

    z = T q,   T = [S Phi_r; s Z'],   V = Phi_r T^-1,

where ``q`` are the modal coordinates, ``Z`` an orthonormal basis of the null space of
``S Phi_r`` and ``s`` the mean singular value of ``S Phi_r`` (so that ``T`` is balanced).
The first ``p`` entries of ``z`` are exactly the sensor displacements ``S w`` of the
truncated motion, so every channel of a design on the model is a channel of the full
model.  The model is ``V' M V``, ``V' C V``, ``V' K V``, ``V' D`` with the weight
``Q_r = blkdiag(V, V)' Q blkdiag(V, V)`` (and a load ``V' E``, outputs ``Cw V``); its
modes are exactly the retained ones (same frequencies and, for modal damping, damping
ratios).

This is the thesis's truncation, with the check it lacked: a design made on the model is
evaluated (``J`` with its error bound, ``J_lqr``) and certified on the **full** model, and
the gap is reported (:mod:`fsf_opt.optimise.methods`).  Nothing corrects the static
contribution of the dropped modes to the sensor readings; the full-model evaluation
measures what that costs.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from fsf_opt._errors import InputError
from fsf_opt.model.problem import Problem
from fsf_opt.model.structure import Structure

__all__ = ["design_model", "sensor_dofs"]


def sensor_dofs(problem: Problem) -> tuple[str, ...]:
    """The DOFs a design may feed back: candidates and baseline sensors, in that order."""
    out: list[str] = []
    for lab in (*problem.candidates, *problem.baseline.get("sensors", ()),
                *problem.baseline.get("reduced_sensors", ())):
        if lab not in out:
            out.append(str(lab))
    return tuple(out)


def _sensor_coordinates(phi_r: np.ndarray, rows: list[int]) -> tuple[np.ndarray, np.ndarray]:
    """``(T, T^-1)`` of the module docstring."""
    SP = phi_r[rows]
    p, r = SP.shape
    if p > r:
        raise InputError(f"`design_model.modes` = {r} is fewer than the {p} sensor DOFs "
                         "(candidates and baseline sensors); keep at least that many modes")
    U, sv, Vt = np.linalg.svd(SP)
    if sv.size < p or sv[-1] <= 1e-10 * sv[0]:
        raise InputError(f"`design_model.modes` = {r}: the {p} sensor DOFs are not independent "
                         "in the retained modes (their mode-shape rows are rank deficient); "
                         "keep more modes")
    Z = Vt[p:].T                                    # null space of S Phi_r
    T = np.vstack([SP, float(np.mean(sv)) * Z.T])
    return T, np.linalg.inv(T)


def design_model(problem: Problem) -> Problem:
    """The problem on its ``[design_model]`` truncation (module docstring).

    Raises
    ------
    InputError
        The problem has no ``[design_model]`` (the other conditions are checked when the
        problem file is read, :func:`fsf_opt.model.problem_sections.parse_design_modes`),
        or the sensor DOFs are dependent in the retained modes.
    """
    from fsf_opt.model.normal_modes import modal_basis

    r = getattr(problem, "design_modes", None)
    if r is None:
        raise InputError("the problem has no [design_model] section")
    s = problem.structure
    phi, _ = modal_basis(problem)
    labels = sensor_dofs(problem)
    rows = [s.dof_index(lab) for lab in labels]
    T, T_inv = _sensor_coordinates(phi[:, :r], rows)
    V = phi[:, :r] @ T_inv
    p = len(rows)

    def project(X: np.ndarray) -> np.ndarray:
        Y = V.T @ X @ V
        return 0.5 * (Y + Y.T)

    N = s.n_dof
    Vb = np.zeros((2 * N, 2 * r))
    Vb[:N, :r] = V
    Vb[N:, r:] = V
    structure = Structure(M=project(s.M), K=project(s.K), C=project(s.C), D=V.T @ s.D,
                          dof_labels=(*labels, *(f"z{k + 1}" for k in range(r - p))),
                          actuator_labels=s.actuator_labels,
                          name=f"{s.name} ({r} lowest modes)")
    Q = Vb.T @ problem.Q @ Vb
    return replace(problem, structure=structure, Q=0.5 * (Q + Q.T), design_modes=None,
                   loads=_project_loads(problem.loads, V, Vb),
                   name=f"{problem.name} (design model: {r} modes)")


def _project_loads(loads, V: np.ndarray, Vb: np.ndarray):
    """The ``[disturbance]`` and ``[outputs]`` of the truncation ``w = V z``: the load
    ``V' E`` (as the actuator map ``V' D``; ground motion ``-V' M r``), the outputs
    ``Cw V`` and the stored initial weight ``Vb' Q Vb``.  Absolute accelerations are
    reported on the full model only (their DOFs are not coordinates of the model)."""
    if loads is None:
        return None
    initial = loads.initial
    if initial is not None:
        Q0 = Vb.T @ initial[0] @ Vb
        initial = (0.5 * (Q0 + Q0.T), *initial[1:])
    return replace(loads, disturbance=replace(loads.disturbance, E=V.T @ loads.disturbance.E),
                   outputs=replace(loads.outputs, Cw=loads.outputs.Cw @ V, acceleration=()),
                   initial=initial)
