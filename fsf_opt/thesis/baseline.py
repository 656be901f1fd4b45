"""The thesis baseline: full-state LQR, reduced-state transform, fractional transform.

- :func:`lqr_baseline`: LQR on ``x = [w; w']`` (thesis Eq 1-8, 51-55); for a
  viscoelastic structure on the equivalent ``C*``, ``K*`` model (Eq 69-83).
- :func:`reduced_baseline`: the reduced-state transform ``G_R = G Phi_R`` on the
  first modes (thesis Eq 177-186).
- :func:`transform_baseline`: the fractional transform ``G* = G Phi`` on the
  principal-sheet modes of the closed loop (thesis Eq 56-66, 84-89, 190-203),
  applied to the reduced gain first when ``baseline.reduced_sensors`` is given.

Each returns a :class:`BaselineResult` holding the :class:`~fsf_opt.fractional.design.Design`
and every intermediate quantity that the thesis prints.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from fractions import Fraction

import numpy as np

from fsf_opt._errors import InputError
from fsf_opt.fractional.design import Design
from fsf_opt.fractional.expanded import Channel, FractionalSystem, expand, expand_matrices
from fsf_opt.fractional.modal import Modes, principal_modes
from fsf_opt.model.problem import Problem
from fsf_opt.thesis.lqr import LqrResult, lqr, newton_start
from fsf_opt.thesis.transforms import Transformation, equivalent_damping, transformation


@dataclass(frozen=True, kw_only=True)
class EquivalentModel:
    """The second-order model the LQR is designed on: ``M w'' + C w' + K w = D u``.

    For a viscoelastic structure ``C = C*`` and ``K = K*`` (thesis Eq 79-80), with
    the open-loop principal-sheet modes they were built from.
    """

    C: np.ndarray
    K: np.ndarray
    open_modes: Modes | None = None


@dataclass(frozen=True, kw_only=True)
class BaselineResult:
    """A thesis design and its intermediate quantities."""

    design: Design
    lqr: LqrResult
    model: EquivalentModel
    closed_modes: Modes | None = None
    transformation: Transformation | None = None
    full_gain: np.ndarray | None = None
    extras: dict = field(default_factory=dict)


def equivalent_model(problem: Problem) -> EquivalentModel:
    """``(C, K)`` for the LQR: the structure's own, or ``C*``, ``K*`` if viscoelastic."""
    s = problem.structure
    if not s.is_viscoelastic:
        return EquivalentModel(C=s.C, K=s.K)
    fs = expand(s, problem.n)
    modes = principal_modes(fs)
    disp = fs.block(0) * fs.N + np.arange(fs.N)
    C_star, K_star = equivalent_damping(s.M, modes, disp)
    return EquivalentModel(C=s.C + C_star, K=K_star, open_modes=modes)


def _lqr(problem: Problem, model: EquivalentModel) -> LqrResult:
    """LQR of the (equivalent) model, solved in energy-normalised modal coordinates.

    The CARE is posed for ``xi = T^-1 x`` with ``T = blkdiag(Phi Omega^-1, Phi)`` of the
    elastic modes (:func:`fsf_opt.model.normal_modes.modal_state_space`, the realised
    plant's coordinates, so an elastic structure's CARE is the realised plant's and is
    solved once), where ``x' Q x`` is ``|xi|^2``; the physical-coordinate CARE of a
    50-element beam fails to reorder its Hamiltonian pencil.  The
    result is mapped back exactly: ``G = G_xi T^-1``, ``S = T^-T S_xi T^-1``.
    """
    from fsf_opt.model.normal_modes import block_congruence, modal_state_space

    s = problem.structure
    N = s.n_dof
    if s.is_viscoelastic:
        A_xi, B_xi, T, T_inv = modal_state_space(problem, C=model.C, K=model.K)
    else:
        A_xi, B_xi, T, T_inv = modal_state_space(problem)
    Q_xi = block_congruence(T.T, problem.Q, N)
    Q_xi = 0.5 * (Q_xi + Q_xi.T)
    R = np.atleast_2d(np.asarray(problem.R, dtype=float))
    res = lqr(A_xi, B_xi, Q_xi, R, G0=newton_start(A_xi, B_xi, N, Q=Q_xi, R=R))
    S = T_inv.T @ res.S @ T_inv
    return LqrResult(G=res.G @ T_inv, S=0.5 * (S + S.T), poles=res.poles)


def closed_system(problem: Problem, model: EquivalentModel, G: np.ndarray, n: int,
                   extra_orders: tuple[Fraction, ...] = ()) -> FractionalSystem:
    """Expanded closed loop ``M w'' + (C + D G2) w' + (K + D G1) w = 0`` (Eq 56-59, 84-88)."""
    s = problem.structure
    N = s.n_dof
    return expand_matrices(s.M, model.K + s.D @ G[:, :N], C=model.C + s.D @ G[:, N:], D=s.D,
                           n=n, dof_labels=s.dof_labels, extra_orders=extra_orders)


def lqr_baseline(problem: Problem) -> BaselineResult:
    """Full-state LQR: channels ``(dof, 0)`` and ``(dof, 1)`` for every DOF (thesis Eq 7)."""
    t0 = time.perf_counter()
    model = equivalent_model(problem)
    res = _lqr(problem, model)
    s = problem.structure
    channels = tuple(Channel(d, o) for o in (0, 1) for d in s.dof_labels)
    design = Design(problem=problem.name, method="lqr", channels=channels, gain=res.G,
                    base_order=Fraction(1, problem.n),
                    solver={"status": "CARE solved", "iterations": 0,
                            "wall_s": time.perf_counter() - t0},
                    info={"note": "full-state LQR on x = [w; w']" + (
                        " of the equivalent C*, K* model" if s.is_viscoelastic else "")})
    return BaselineResult(design=design, lqr=res, model=model, full_gain=res.G)


def _state_gain(problem: Problem, channels: tuple[Channel, ...], gain: np.ndarray) -> np.ndarray:
    """Expand a gain on displacement/velocity channels to the full state (thesis G_RE)."""
    s = problem.structure
    N = s.n_dof
    G = np.zeros((gain.shape[0], 2 * N))
    for j, c in enumerate(channels):
        if c.order not in (0, 1):
            raise InputError(f"channel {c} is not a displacement or velocity")
        G[:, int(c.order) * N + s.dof_index(c.dof)] += gain[:, j]
    return G


def reduced_baseline(problem: Problem) -> BaselineResult:
    """Reduced-state transform ``G_R = G Phi' Phi''^-1`` (thesis Eq 177-186)."""
    t0 = time.perf_counter()
    sensors = problem.baseline.get("reduced_sensors")
    if not sensors:
        raise InputError("`baseline.reduced_sensors` is needed for the reduced-state method")
    base = lqr_baseline(problem)
    G = base.lqr.G
    k = int(problem.baseline.get("retained_modes", len(sensors)))
    closed = closed_system(problem, base.model, G, 1)
    modes = principal_modes(closed).first(k)
    channels = tuple(Channel(d, o) for o in (0, 1) for d in sensors)
    tr = transformation(modes, closed.state_rows(), closed.rows(channels))
    G_R = G @ tr.Phi
    design = Design(problem=problem.name, method="reduced", channels=channels, gain=G_R,
                    base_order=Fraction(1, problem.n),
                    solver={"status": "transform computed", "iterations": 0,
                            "wall_s": time.perf_counter() - t0},
                    info={"retained_modes": k, "cond_Phi_B": tr.cond_B,
                          "imag_residual": tr.imag_residual})
    return BaselineResult(design=design, lqr=base.lqr, model=base.model, closed_modes=modes,
                          transformation=tr, full_gain=_state_gain(problem, channels, G_R))


def transform_baseline(problem: Problem) -> BaselineResult:
    """Fractional transform ``G* = G Phi`` (thesis Eq 60-66, 89; Eq 202 after Eq 186)."""
    t0 = time.perf_counter()
    bl = problem.baseline
    if "sensors" not in bl:
        raise InputError("`baseline.sensors` is needed for the transform method")
    orders = bl.get("orders") or tuple(Fraction(k, problem.n) for k in reversed(range(2 *
                                                                                      problem.n)))
    channels = tuple(Channel(d, o) for o in orders for d in bl["sensors"])
    extras: dict = {}
    if bl.get("reduced_sensors"):
        red = reduced_baseline(problem)
        G, lqr_res, model = red.full_gain, red.lqr, red.model
        extras["reduced"] = red
    else:
        base = lqr_baseline(problem)
        G, lqr_res, model = base.lqr.G, base.lqr, base.model
    k = int(bl.get("retained_modes", len(channels) // 2))
    closed = closed_system(problem, model, G, problem.n, tuple(c.order for c in channels))
    modes = principal_modes(closed).first(k)
    tr = transformation(modes, closed.state_rows(), closed.rows(channels))
    G_star = G @ tr.Phi
    design = Design(problem=problem.name, method="transform", channels=channels, gain=G_star,
                    base_order=Fraction(1, closed.m),
                    solver={"status": "transform computed", "iterations": 0,
                            "wall_s": time.perf_counter() - t0},
                    info={"retained_modes": k, "cond_Phi_B": tr.cond_B,
                          "imag_residual": tr.imag_residual,
                          "gain_source": "G_RE (Eq 186)" if "reduced" in extras else "LQR G"})
    return BaselineResult(design=design, lqr=lqr_res, model=model, closed_modes=modes,
                          transformation=tr, full_gain=G, extras=extras)


BASELINES = {"lqr": lqr_baseline, "reduced": reduced_baseline, "transform": transform_baseline}
