"""The ideal closed loop of a structure: initial state, history terms and response.

Initial state of a structure (:func:`initial_state`; verified in the tests and below).
In the sequential Caputo chain ``z = [D^(2-g) w, ..., D^g w, w]`` with ``D^g z_j =
z_(j-1)``, a ``C^2`` motion ``w`` has ``D^(k/m) w = I^(1-k/m) w'`` for ``0 < k < m``
and ``I^(2-k/m) w''`` for ``m < k < 2m``, both 0 at ``t = 0``, while the ``D^1`` block
is ``w'``.  So ``w(0) = w0, w'(0) = v0`` is ``z(0)``: ``w0`` in the ``w`` block, ``v0``
in the ``D^1`` block, **0 in every fractional block** (including ``D^(2-g) w``).
Evidence: with integer channels only (LQR gain, ``n = 2``) ``E_(1/2)(A_cl t^(1/2))
z(0)`` equals ``expm((A - B G) t) x0``: 1.3e-13 relative on two_dof, 6e-11 on the ABE
beam (``cond(V) = 1e4``), below 1e-8 on random viscous structures with ``n = 1, 2, 3``;
0.1 in a fractional block instead of 0 gives errors above 1e-3.

Caputo means the fractional operators act on ``w - w0 - v0 t``.  A real sensor
``D^h w`` instead sees the history.  ``history`` states which one is simulated:

``"released"`` (default)
    held at rest at ``w0`` for ``t < 0`` (materials and displacement filters relaxed),
    velocity ``v0`` imparted by an impulse at ``t = 0``.  ``w0 = 0`` is the impulse
    response of the performance index (filters at rest); ``v0 = 0`` is the pure
    Caputo problem.
``"relaxed"``
    pure Caputo: every fractional operator acts on ``w - w0 - v0 t`` (realised: every
    filter starts in steady state with its input at ``t = 0``).
``"rest"``
    at rest for ``t < 0``, ``w0`` and ``v0`` imposed at ``t = 0`` (Riemann-Liouville;
    realised: every filter state 0).

A channel ``D^(k/m + i) w`` (``i = 0, 1``) that sees a jump ``r`` of ``w`` (``i = 0``)
or ``w'`` (``i = 1``) is ``C_y z + r t^(-a)/Gamma(1-a)``, ``a = k/m``, so the ideal loop
gets a forcing ``g t^(-a)/Gamma(1-a)``, ``g = -B G* r`` (and ``-M^-1 K_V r`` for the
viscoelastic term).  Its exact response (Laplace, ``x = s^q``: ``x^(k-1)(x - A)^-1 =
A^(k-1)(x - A)^-1 + sum_i x^(k-2-i) A^i``) is ``E_q(A t^q) A^(k-1) g`` plus
``sum_(i<=k-2) A^i g t^(-(k-1-i)q)/Gamma(1-(k-1-i)q)``: for base order 1/2 a shift of
``z(0)``.  ``u`` is then singular (``+-inf``) at ``t = 0`` but finite for ``t > 0``.
Checked against the realised loop: on two_dof with the thesis transform design and
``w0 = (1, 0)`` the matched pairs differ by 1.2e-2 ("released") and 7.4e-3 ("rest") in
``w``, mismatched ones by 4.9e-2; with base order 1/4 and a band of 1e-2..1e3 rad/s
(21 sections) every history matches to 2e-3..6e-3.  The remaining gap in ``u`` is the
Oustaloup filter's flat gain ``~ wb^h`` below the band (``D^h`` of a constant is 0).

References
----------
.. [1] K. Diethelm, *The Analysis of Fractional Differential Equations*, Springer, 2010.
.. [2] R. Garrappa, "Numerical evaluation of two and three parameter Mittag-Leffler
   functions", SIAM J. Numer. Anal. 53(3), 1350-1369, 2015.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from fractions import Fraction
from typing import TYPE_CHECKING

import numpy as np

from fsf_opt._errors import InputError
from fsf_opt.fractional.responses import HISTORIES, StructureResponse, check_times, check_vector
from fsf_opt.fractional.simulate import simulate_ideal

if TYPE_CHECKING:
    from fsf_opt.fractional.design import Design
    from fsf_opt.fractional.expanded import FractionalSystem
    from fsf_opt.model.problem import Problem


def dof_vector(value: object, labels: Sequence[str], name: str) -> np.ndarray:
    if value is None:
        return np.zeros(len(labels))
    if isinstance(value, Mapping):
        out = np.zeros(len(labels))
        for key, x in value.items():
            if key not in labels:
                raise InputError(f"`{name}` names an unknown DOF {key!r}; known: "
                                 f"{', '.join(labels[:12])}")
            out[labels.index(key)] = float(x)
        return check_vector(out, len(labels), name)
    return check_vector(value, len(labels), name)


def initial_state(system: FractionalSystem, w0: object, v0: object = None) -> np.ndarray:
    """Caputo initial state of the expanded system for ``w(0) = w0``, ``w'(0) = v0``.

    ``w0`` in the ``w`` block, ``v0`` in the ``D^1`` block, zero in every fractional
    block (module docstring for the derivation and the numerical evidence).

    Parameters
    ----------
    system : FractionalSystem
    w0, v0 : (N,) array_like, mapping ``{dof label: value}`` or None (zeros)

    Returns
    -------
    ndarray, shape (system.size,)
    """
    N = system.N
    w0 = dof_vector(w0, list(system.dof_labels), "w0")
    v0 = dof_vector(v0, list(system.dof_labels), "v0")
    z0 = np.zeros(system.size)
    z0[system.block(0) * N:(system.block(0) + 1) * N] = w0
    z0[system.block(1) * N:(system.block(1) + 1) * N] = v0
    return z0


def check_history(history: str) -> str:
    if history not in HISTORIES:
        raise InputError(f"`history` must be one of {', '.join(HISTORIES)}; got {history!r}")
    return history


def _jump(order: Fraction, w0: np.ndarray, v0: np.ndarray, history: str
          ) -> tuple[Fraction, np.ndarray] | None:
    """``(a, r)``: a fractional operator of ``order`` sees ``r t^-a / Gamma(1-a)``."""
    if order.denominator == 1:
        return None
    if order < 1:
        return (order, w0) if history == "rest" else None
    return (order - 1, v0) if history in ("rest", "released") else None


def _forced_terms(A: np.ndarray, m: int, forcing: Mapping[int, np.ndarray]
                  ) -> tuple[np.ndarray, dict[Fraction, np.ndarray]]:
    """Exact response to ``D^(1/m) z = A z + sum_k g_k t^(-k/m) / Gamma(1 - k/m)``.

    Returns ``(shift, terms)``: the response is ``E_(1/m)(A t^(1/m)) shift`` plus
    ``sum_e terms[e] t^-e / Gamma(1 - e)`` (module docstring), with
    ``shift = sum_k A^(k-1) g_k`` and ``terms[(k-1-i)/m] = A^i g_k``, ``i <= k-2``.
    """
    shift = np.zeros(A.shape[0])
    terms: dict[Fraction, np.ndarray] = {}
    for k, g in forcing.items():
        shift = shift + np.linalg.matrix_power(A, k - 1) @ g
        for i in range(k - 1):
            e = Fraction(k - 1 - i, m)
            terms[e] = terms.get(e, 0) + np.linalg.matrix_power(A, i) @ g
    return shift, terms


def simulate_structure_ideal(problem: Problem, design: Design, w0: object, v0: object,
                             t: object, *,
                             history: str = "released", method: str = "auto"
                             ) -> StructureResponse:
    """Ideal fractional closed loop of a design, from ``w(0) = w0``, ``w'(0) = v0``.

    The loop is ``expand(problem.structure, problem.n, extra_orders=...).closed(G*,
    channels)`` on the full model; ``u = -G* y`` with ``y = C_y z`` plus the history
    terms (module docstring).

    Parameters
    ----------
    problem : Problem
    design : Design
    w0, v0 : (N,) array_like, mapping ``{dof label: value}`` or None (zeros)
    t : (nt,) array_like
    history : {"released", "relaxed", "rest"}
        What happened before ``t = 0`` (module docstring).
    method : str
        Passed to :func:`simulate_ideal`.

    Returns
    -------
    StructureResponse
    """
    from scipy.special import gamma

    from fsf_opt.fractional.expanded import expand

    history = check_history(history)
    s = problem.structure
    fs = expand(s, problem.n, extra_orders=[c.order for c in design.channels])
    A = fs.closed(design.gain, design.channels)
    G = np.asarray(design.gain)
    labels = list(s.dof_labels)
    w0 = dof_vector(w0, labels, "w0")
    v0 = dof_vector(v0, labels, "v0")
    t = check_times(t)
    z0 = initial_state(fs, w0, v0)
    N, m = fs.N, fs.m
    Cy = fs.output_matrix(design.channels)
    forcing, y_sing = _history_forcing(fs, s, design, w0, v0, history)
    shift, z_sing = _forced_terms(A, m, forcing)
    for e, c in z_sing.items():  # blocks 0..k-2 only: never the w or w' block
        y_sing[e] = y_sing.get(e, 0) + Cy @ c
    state = simulate_ideal(A, fs.g, z0 + shift, t, method=method)
    y = state.z @ Cy.T
    tp = np.where(t > 0, t, np.inf)
    u_sing = {e: -G @ c for e, c in y_sing.items()}
    for e, c in y_sing.items():
        y += np.outer(tp ** -float(e) / gamma(1 - float(e)), c)
    u = -y @ G.T
    singular = t[0] == 0 and _mark_singular(u, G, u_sing, y_sing)
    w = state.z[:, fs.block(0) * N:(fs.block(0) + 1) * N]
    v = state.z[:, fs.block(1) * N:(fs.block(1) + 1) * N]
    return StructureResponse(t=t, w=w, v=v, u=u, loop="ideal", history=history,
                             design_method=design.method, dof_labels=tuple(labels),
                             actuator_labels=tuple(s.actuator_labels), state=state,
                             singular=bool(singular))


def _history_forcing(fs, s, design, w0, v0, history
                     ) -> tuple[dict[int, np.ndarray], dict[Fraction, np.ndarray]]:
    """The forcing ``{k: g}`` of ``g t^(-k/m)/Gamma(1-k/m)`` that the history puts on the
    ideal loop, and the singular terms ``{e: c}`` of ``c t^-e/Gamma(1-e)`` in ``y``."""
    N, m = fs.N, fs.m
    G = np.asarray(design.gain)
    forcing: dict[int, np.ndarray] = {}
    y_sing: dict[Fraction, np.ndarray] = {}
    for i, c in enumerate(design.channels):
        jump = _jump(c.order, w0, v0, history)
        if jump is not None and (r := jump[1][s.dof_index(c.dof)]) != 0:
            k = int(jump[0] * m)
            forcing[k] = forcing.get(k, 0) - fs.B @ G[:, i] * r
            y_sing.setdefault(jump[0], np.zeros(len(design.channels)))[i] += r
    if s.is_viscoelastic and (jump := _jump(s.b, w0, v0, history)) is not None \
            and np.any(jump[1]):
        g = np.zeros(fs.size)
        g[:N] = -np.linalg.solve(s.M, s.K_V @ jump[1])
        k = int(jump[0] * m)
        forcing[k] = forcing.get(k, 0) + g
    return forcing, y_sing


def _mark_singular(u: np.ndarray, G: np.ndarray, u_sing: dict, y_sing: dict) -> bool:
    """Set ``u[0, j] = +-inf`` where the effort has a ``t^-a`` term at ``t = 0``."""
    if not u_sing:
        return False
    scale = max(float(np.max(np.abs(G))), 1e-300) * max(
        float(np.max(np.abs(c))) for c in y_sing.values())
    singular = False
    for j in range(G.shape[0]):
        live = [e for e in sorted(u_sing, reverse=True) if abs(u_sing[e][j]) > 1e-12 * scale]
        if live:
            u[0, j] = math.copysign(math.inf, u_sing[live[0]][j])
            singular = True
    return singular
