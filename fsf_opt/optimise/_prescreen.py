"""Pre-screening of a long candidate list before the DOF selection (private).

The group-sparsity continuation of :mod:`fsf_opt.optimise.selection` works on the
realised loop of *all* candidates: on ``cantilever_beam:200`` (201 candidate DOFs, four
orders) that screening loop has 1312 states, each index evaluation a real Schur form
of it (1.5 s), and the first continuation level alone ran for more than four minutes.
Above :data:`PRESCREEN_ABOVE` candidates the list is therefore first cut to
:data:`PRESCREEN_KEEP` DOFs by a greedy group projection of the full-state LQR gain:

* ``K`` is the LQR gain of the screening plant (modes above the screening cut
  truncated, the same CARE the screening loop uses, solved once) and ``Sigma`` the
  Gramian of its closed loop, ``(A - BK) Sigma + Sigma (A - BK)' + X0 = 0``;
* a set ``S`` of DOFs measures ``y_S = C_S x`` (displacement and velocity of each DOF,
  which span the information of its fractional channels); the part of the LQR
  control a static gain on ``y_S`` reproduces is ``c(S) = trace(K Sigma C_S'
  (C_S Sigma C_S')^+ C_S Sigma K') / trace(K Sigma K')`` (the weighted least-squares
  projection of :mod:`fsf_opt.optimise._nlp_start`);
* DOFs are added one at a time, each time the one that raises ``c(S)`` most (greedy
  forward selection, as orthogonal matching pursuit on groups).

The continuation then ranks the kept DOFs on the realised loop as before; the
pre-screen is a heuristic (recorded in ``info["selection"]["prescreen"]``), like the
continuation itself, and the final choice is still the exact comparison of the polished
subsets of the short list.
"""

from __future__ import annotations

import numpy as np

from fsf_opt.fractional.expanded import Channel

__all__ = ["PRESCREEN_ABOVE", "PRESCREEN_KEEP", "prescreen"]

#: Candidate lists longer than this are pre-screened.
PRESCREEN_ABOVE = 64
#: DOFs kept by the pre-screen.
PRESCREEN_KEEP = 24


def _captured(G: np.ndarray, b: np.ndarray) -> float:
    """``trace(b G^+ b')`` for a PSD ``G`` (eigenvalues below 1e-12 of the largest cut)."""
    w, V = np.linalg.eigh(0.5 * (G + G.T))
    good = w > 1e-12 * max(float(w[-1]), 1e-300)
    bV = b @ V[:, good]
    return float(np.sum(bV * bV / w[good][None, :]))


def _plant_lqr(problem, plant, keep):
    """``(A, B, K, X0)`` of the (truncated) plant and its LQR gain (cached CARE)."""
    from types import SimpleNamespace

    from fsf_opt.model.problem import initial_covariance
    from fsf_opt.optimise.selection import _truncated_lqr
    from fsf_opt.realised.evaluate import lqr_plant

    Q, X0 = plant.weight(problem.Q), plant.covariance(initial_covariance(problem))
    if keep is None:
        return plant.A, plant.B, lqr_plant(problem).K, X0
    loop = SimpleNamespace(plant=plant, A=plant.A, B=plant.B, Q=Q, R=problem.R, X0=X0)
    ix = np.ix_(keep, keep)
    return plant.A[ix], plant.B[keep], _truncated_lqr(problem, loop, keep).K, X0[ix]


def prescreen(problem, candidates, *, keep: int = PRESCREEN_KEEP,
              max_frequency: float | None = None) -> tuple[tuple[str, ...], dict]:
    """The ``keep`` candidates chosen by the greedy LQR-gain projection (module
    docstring), in the order of ``candidates``, and a record of the choice.

    Parameters
    ----------
    problem : Problem
    candidates : sequence of str
        Candidate sensor DOFs.
    keep : int
        DOFs to keep (all of them if there are not more).
    max_frequency : float, optional
        Plant modes above it (rad/s) are truncated, as in the screening loop.
    """
    from fsf_opt._linalg import lyap_from_schur, real_schur
    from fsf_opt.optimise.selection import _kept_states
    from fsf_opt.realised.context import context

    cands = tuple(candidates)
    if len(cands) <= keep:
        return cands, {"applied": False}
    plant = context(problem).plant
    states = _kept_states(plant, plant.n, max_frequency)
    A, B, K, X0 = _plant_lqr(problem, plant, states)
    T, U = real_schur(A - B @ K)
    Sigma = lyap_from_schur(T, U, X0, adjoint=False)
    Cd, Cv = plant.measurement_rows(problem, [Channel(d, 0) for d in cands])
    C = np.empty((2 * len(cands), plant.n))
    C[0::2], C[1::2] = Cd, Cv
    if states is not None:
        C = C[:, states]
    SC = Sigma @ C.T
    G, KS = C @ SC, K @ SC
    total = float(np.sum(K * (K @ Sigma)))
    chosen: list[int] = []
    path = []
    for _ in range(keep):
        best, best_c = -1, -np.inf
        for i in range(len(cands)):
            if i in chosen:
                continue
            rows = np.array([r for j in chosen + [i] for r in (2 * j, 2 * j + 1)])
            c = _captured(G[np.ix_(rows, rows)], KS[:, rows])
            if c > best_c:
                best, best_c = i, c
        chosen.append(best)
        path.append({"dof": cands[best], "captured": best_c / total if total > 0 else 1.0})
    kept = tuple(cands[i] for i in sorted(chosen))
    return kept, {"applied": True, "candidates": len(cands), "kept": list(kept),
                  "method": "greedy group projection of the LQR gain (Gramian-weighted)",
                  "path": path}
