"""The realised closed loop with identical channel filters merged (a minimal controller).

Channels of one fractional order share one Oustaloup filter ``(Af, Bf, Cf, Df)`` (the same
band, sections and roll-off): ``D^(1/2)`` of a displacement and ``D^(3/2)`` (order 1/2 of
the velocity) of any sensor all use the order-1/2 filter.  The controller only sees them
through ``u = -G* y``, so with ``k`` channels ``i`` of one filter and ``m`` actuators the
``m`` combinations

.. math:: \\eta_j = \\sum_i G^*_{ji} x_{f,i}, \\qquad
          \\eta_j' = A_f \\eta_j + B_f \\sum_i G^*_{ji} v_i

(``v_i`` the signal channel ``i`` filters) carry everything the loop needs: the map
``Pi: (x, x_f) -> (x, eta)`` intertwines the two closed loops (``Pi A_full = A_merged Pi``),
its kernel is invariant with the dynamics ``I (x) Af`` there, hence

.. math:: \\operatorname{eig}(A_{full}) \\subseteq \\operatorname{eig}(A_{merged})
          \\cup \\operatorname{eig}(A_f).

The merged loop has ``k - m`` fewer filters per group, and none of the ``k - m``-fold
eigenvalues ``eig(Af)`` that no parameter moves (they defeat a Gershgorin isolation of the
realised loop: :mod:`verification.box`).  ``Af`` is lower triangular (a cascade
of first-order sections, and the roll-off's lags) with negative diagonal, so the dropped
eigenvalues are exactly its diagonal: real, negative, damping ratio 1.
:func:`merged_loop` checks that and returns them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fsf_opt._errors import SolverError

__all__ = ["MergedLoop", "merged_loop"]


@dataclass(frozen=True, kw_only=True)
class MergedLoop:
    """The merged realised closed loop.

    Attributes
    ----------
    A : ndarray, shape (n, n)
        ``x' = A x`` with ``x = [plant; unmerged filter states; eta]``.
    U : ndarray, shape (m, n)
        The control ``u = U x``.
    n_plant : int
        Plant states (the first ones, as in the full loop).
    plant : Plant
        The realised plant (:func:`fsf_opt.realised.plant.realised_plant`) it was built on.
    dropped : ndarray
        The eigenvalues of the full loop that the merge removes (each group's filter
        poles, ``k - m`` times); real and negative.
    """

    A: np.ndarray
    U: np.ndarray
    n_plant: int
    dropped: np.ndarray
    plant: object


def _groups(filters) -> list[list[int]]:
    """Channel indices grouped by identical filter (states > 0), in first-seen order."""
    groups: list[list[int]] = []
    for i, f in enumerate(filters):
        if f.n_states == 0:
            continue
        for g in groups:
            h = filters[g[0]]      # the signal may differ: each channel has its input row
            if all(np.array_equal(getattr(h, k), getattr(f, k)) for k in "ABCD"):
                g.append(i)
                break
        else:
            groups.append([i])
    return groups


def merged_loop(problem, channels, gain) -> MergedLoop:
    """The realised closed loop of ``channels`` and ``gain`` with identical filters merged
    (module docstring); a group is merged only if it has more channels than actuators.

    Raises
    ------
    SolverError
        A filter that is not lower triangular with a negative diagonal (then the dropped
        eigenvalues would not be known exactly).
    """
    from fsf_opt.realised.context import context
    from fsf_opt.realised.realisation import DISPLACEMENT, channel_filter

    plant = context(problem).plant
    G = np.asarray(gain, dtype=np.float64)
    m = G.shape[0]
    Cd, Cv = plant.measurement_rows(problem, channels)
    filters = [channel_filter(float(c.order), band=problem.band, sections=problem.sections,
                              rolloff=getattr(problem, "rolloff", None)) for c in channels]
    cin = np.array([Cd[i] if f.input == DISPLACEMENT else Cv[i] for i, f in enumerate(filters)])
    merge = [g for g in _groups(filters) if len(g) > m]
    merged = {i for g in merge for i in g}
    # blocks: (filter, input rows (r x n_p), output map onto u (m x r)) per filter state set
    blocks = [(filters[i], cin[i][None, :], G[:, i:i + 1]) for i, f in enumerate(filters)
              if f.n_states and i not in merged]
    dropped = []
    for g in merge:
        f = filters[g[0]]
        _check_triangular(f.A)
        for j in range(m):                      # eta_j, driven by sum_i G_ji v_i
            e = np.zeros((m, 1))
            e[j, 0] = 1.0
            blocks.append((f, (G[j, g] @ cin[g])[None, :], e))
        dropped.extend(np.repeat(np.diag(f.A), len(g) - m))
    n_p = plant.n
    n = n_p + sum(f.n_states for f, _, _ in blocks)
    U = np.zeros((m, n))
    U[:, :n_p] = -G @ (np.array([f.D[0, 0] for f in filters])[:, None] * cin)
    A = np.zeros((n, n))
    i0 = n_p
    for f, rows, out in blocks:
        i1 = i0 + f.n_states
        A[i0:i1, i0:i1] = f.A
        A[i0:i1, :n_p] = f.B @ rows
        U[:, i0:i1] = -out @ f.C
        i0 = i1
    A[:n_p, :n_p] = plant.A
    A[:n_p] += plant.B @ U
    return MergedLoop(A=A, U=U, n_plant=n_p, dropped=np.array(dropped, dtype=np.float64),
                      plant=plant)


def _check_triangular(Af: np.ndarray) -> None:
    if np.any(np.triu(Af, 1) != 0.0) or not np.all(np.diag(Af) < 0.0):
        raise SolverError("a channel filter is not lower triangular with negative poles; "
                          "its merged copies' eigenvalues would not be known exactly")
