"""The realised closed loop as an LTI system: ``x(t) = expm(A_cl t) x0``."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import scipy.linalg as sla

from fsf_opt._validate import as_matrix, check_square
from fsf_opt.fractional.responses import (
    StructureResponse,
    TimeResponse,
    check_times,
    check_vector,
    time_grid,
)
from fsf_opt.fractional.structure_response import check_history, dof_vector

if TYPE_CHECKING:
    from fsf_opt.fractional.design import Design
    from fsf_opt.model.problem import Problem

__all__ = ["simulate_realised", "simulate_structure_realised"]


def simulate_realised(A_cl: object, x0: object, t: object) -> TimeResponse:
    """Free response ``x(t) = expm(A_cl t) x0`` of an LTI system (exact discretisation).

    On a uniform grid one ``Phi = expm(A_cl h)`` is applied step by step, otherwise
    ``expm`` of each interval.

    Parameters
    ----------
    A_cl : (n, n) array_like
    x0 : (n,) array_like
    t : (nt,) array_like
        Strictly increasing times ``>= 0``.

    Returns
    -------
    TimeResponse
        ``method = "expm"``, ``order = 1``.
    """
    A = as_matrix(A_cl, "A_cl")
    n = check_square(A, "A_cl")
    x0 = check_vector(x0, n, "x0")
    t = check_times(t)
    grid = time_grid(t)
    X = np.empty((t.size, n))
    x = sla.expm(A * t[0]) @ x0
    X[0] = x
    if t.size > 1:
        Phi = sla.expm(A * grid.h) if grid.uniform else None
        for k in range(1, t.size):
            x = (Phi if Phi is not None else sla.expm(A * (t[k] - t[k - 1]))) @ x
            X[k] = x
    return TimeResponse(t=t, z=X, order=1.0, method="expm",
                        reason="uniform grid" if grid.uniform else "per-interval expm")


def simulate_structure_realised(problem: Problem, design: Design, w0: object, v0: object,
                                t: object, *, history: str = "released") -> StructureResponse:
    """Realised closed loop (plant plus Oustaloup filters) from ``w(0) = w0``, ``w'(0) = v0``.

    The state is ``[xi; viscoelastic filter states; channel filter states]`` with
    ``[w; w'] = T xi`` (modal plant coordinates, :mod:`fsf_opt.realised.plant`;
    :func:`fsf_opt.realised.evaluate.realised_loop`).  Filter states start in steady state
    with the part of ``(w0, v0)`` that ``history`` says was there before ``t = 0``:
    ``"released"`` ``(w0, 0)``, ``"relaxed"`` ``(w0, v0)``, ``"rest"`` nothing (all 0).

    Returns
    -------
    StructureResponse
    """
    from fsf_opt.realised.evaluate import realised_loop

    history = check_history(history)
    s = problem.structure
    labels = list(s.dof_labels)
    w0 = dof_vector(w0, labels, "w0")
    v0 = dof_vector(v0, labels, "v0")
    loop = realised_loop(problem, design.channels)
    G = np.asarray(design.gain)
    A = loop.closed(G)
    n, N = A.shape[0], s.n_dof
    T, T_inv = loop.plant.T, loop.plant.T_inv
    x0 = np.zeros(n)
    x0[:2 * N] = T_inv @ np.r_[w0, v0]
    past = {"released": np.r_[w0, 0 * v0], "relaxed": np.r_[w0, v0], "rest": 0 * x0[:2 * N]}
    if n > 2 * N and np.any(past[history]):
        f = slice(2 * N, n)
        x0[f] = -np.linalg.solve(A[f, f], A[f, :2 * N] @ (T_inv @ past[history]))
    state = simulate_realised(A, x0, t)
    u = -(state.z @ loop.C.T) @ G.T
    x = state.z[:, :2 * N] @ T.T
    return StructureResponse(t=state.t, w=x[:, :N], v=x[:, N:], u=u,
                             loop="realised", history=history, design_method=design.method,
                             dof_labels=tuple(labels), actuator_labels=tuple(s.actuator_labels),
                             state=state)
