"""The polish of every ``budget``-subset of the short list, in two phases (private).

On an FE beam two neighbouring sensor DOFs measure nearly the same thing, and the
polish on such a pair is ill-conditioned: on ``cantilever_beam:50`` the pair
(y25, y26) ran into the 500-iteration limit (about 190 s CPU, two thirds of the whole
design) with its best iterate at ``J/J_lqr = 1.100`` against the winner's 1.024, and
was then discarded as not converged anyway.  So the subsets are first polished with
at most :data:`FIRST_MAX_ITER` IPOPT iterations; a subset stopped by that limit is
re-polished with the full budget only if its best stabilising iterate is already
better than the best converged subset (or if none converged).  A subset whose
iterate at the limit is behind can in principle still overtake the winner; that is
the heuristic's bet, and ``--validate`` (full budget on every subset) checks it.
"""

from __future__ import annotations

import math

from fsf_opt.optimise.support import polish_subsets

#: IPOPT iteration limit of the first pass over the short-list subsets.
FIRST_MAX_ITER = 150


def polish_shortlist(problem, subsets, orders, **kwargs) -> list[dict]:
    """Rows of :func:`fsf_opt.optimise.support.polish_subsets` for ``subsets``
    (module docstring); ``kwargs`` are passed on (``min_decay``, ``J_lqr``, ...)."""

    rows = polish_subsets(problem, subsets, orders, max_iter=FIRST_MAX_ITER, **kwargs)
    best = min((r["ratio"] for r in rows if r["feasible"]), default=math.inf)
    redo = [i for i, r in enumerate(rows)
            if not r["feasible"] and r.get("status") == "Maximum_Iterations_Exceeded"
            and r.get("best_ratio", math.inf) < best]
    if redo:
        again = polish_subsets(problem, [subsets[i] for i in redo], orders, max_iter=None,
                               **kwargs)
        for i, row in zip(redo, again, strict=True):
            row["first_pass"] = {k: rows[i][k] for k in ("status", "best_ratio", "wall_s")}
            rows[i] = row
    for r in rows:
        r["first_pass_max_iter"] = FIRST_MAX_ITER
    return rows
