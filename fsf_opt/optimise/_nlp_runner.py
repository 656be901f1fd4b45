"""IPOPT solves of an :class:`~fsf_opt.optimise._nlp_problem.NlpProblem`, keeping the
best stabilising iterate, with barrier continuation and restarts."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from fsf_opt._interrupt import inside_solver
from fsf_opt.optimise._callbacks import build_solver
from fsf_opt.optimise._nlp_problem import NlpProblem

SUCCESS_STATUSES = frozenset({"Solve_Succeeded", "Solved_To_Acceptable_Level"})
"""IPOPT return statuses accepted as converged."""

_RESTARTABLE = frozenset({"Restoration_Failed", "Error_In_Step_Computation",
                          "Search_Direction_Becomes_Too_Small", "Invalid_Number_Detected",
                          "Diverging_Iterates"})


class IpoptRunner:
    """Runs IPOPT solves on a problem, keeping the best stabilising iterate."""

    def __init__(self, ipopt_opts, progress, max_restarts):
        self.ipopt_opts = ipopt_opts
        self.progress = progress
        self.max_restarts = max_restarts
        self.iterations = 0
        self.n_restarts = 0
        self._calls = 0

    def solve(self, problem: NlpProblem, z0: np.ndarray, mus=(0.0,),
              options: Mapping[str, object] | None = None) -> tuple[np.ndarray, str]:
        """Solve from ``z0`` for each barrier weight in ``mus`` in turn (warm-started);
        return the final point and the last IPOPT status."""
        best = {"z": z0, "f": None}

        def on_iteration(x):
            self._calls += 1
            f, J = problem.value(x)
            if np.isfinite(f) and (best["f"] is None or f <= best["f"]) and problem.feasible(x):
                best["z"], best["f"] = x.copy(), f
            if self.progress is not None and np.isfinite(J):
                self.progress(self._calls, float(J))

        base = dict(self.ipopt_opts)
        if options:
            base.update(options)
        z = z0
        status = "Not_Run"
        bounds = {} if problem.constraint is None else {
            "lbg": np.asarray(problem.constraint.lower, dtype=np.float64), "ubg": np.inf}
        for mu in mus:
            problem.mu = mu
            best["z"], best["f"] = z, problem.value(z)[0]
            if not problem.feasible(z):
                best["f"] = np.inf
            opts = dict(base)
            if mu > 0:  # a barrier subproblem needs no more accuracy than its own bias
                opts["tol"] = max(float(opts["tol"]), mu)
                opts["acceptable_tol"] = max(float(opts["acceptable_tol"]), 10 * mu)
            with inside_solver():  # CasADi turns a SIGINT while it builds into RuntimeError
                solver, keep = build_solver(problem, opts, on_iteration)
            for attempt in range(self.max_restarts + 1):
                with inside_solver():  # a SIGINT stops IPOPT, then raises here
                    sol = solver(x0=z, **bounds)
                stats = solver.stats()
                status = str(stats.get("return_status", "Unknown"))
                self.iterations += int(stats.get("iter_count", 0))
                z_end = np.asarray(sol["x"]).ravel()
                f_end = problem.value(z_end)[0]
                better = np.isfinite(f_end) and f_end <= best["f"] and problem.feasible(z_end)
                z = z_end if better or best["f"] == np.inf else best["z"]
                if status in SUCCESS_STATUSES or status not in _RESTARTABLE:
                    break
                if attempt < self.max_restarts:
                    self.n_restarts += 1
            del solver, keep
        return z, status
