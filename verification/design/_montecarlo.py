"""Monte-Carlo robustness of a design: the exact eigen test at random parameter samples.

Each sample scales ``M``, ``K`` and ``K_V`` by factors drawn uniformly in
``[1 - p/100, 1 + p/100]`` (:mod:`fsf_opt.model.perturb`); the ideal loop of the fixed
design is rebuilt and tested (Matignon).  Samples carry their own seeds, spawned
from one seed, and run through :func:`fsf_opt.optimise.sweep.run_sweep`, so a Dask run
gives exactly the serial result.  This is sampled evidence, not a certificate,
and the result says so.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fsf_opt.fractional.design import Design
from fsf_opt.model.problem import Problem


@dataclass(frozen=True, kw_only=True)
class MonteCarloResult:
    """Outcome of :func:`monte_carlo_robustness`."""

    pct: float
    samples: int
    seed: int
    n_stable: int
    worst_margin_rad: float
    worst_scaling: dict
    margins: tuple[float, ...]

    @property
    def fraction_stable(self) -> float:
        return self.n_stable / self.samples if self.samples else float("nan")

    def to_dict(self) -> dict:
        return {"pct": self.pct, "samples": self.samples, "seed": self.seed,
                "n_stable": self.n_stable, "fraction_stable": self.fraction_stable,
                "worst_margin_rad": self.worst_margin_rad, "worst_scaling": self.worst_scaling,
                "evidence": "sampled eigen tests (not a certificate)"}


def _sample_margin(task: tuple) -> tuple[float, dict]:
    problem, design, pct, seed = task
    from fsf_opt.fractional.design import ideal_loop_matrix
    from fsf_opt.model.perturb import sample_scalings, scaled_problem

    from ..eigen import eigen_test

    scaling = sample_scalings(problem, pct, 1, seed)[0]
    A, m = ideal_loop_matrix(scaled_problem(problem, scaling), design)
    rep = eigen_test(A, 1.0 / m)
    margin = float(rep.margin_rad)
    return (margin if rep.stable else min(margin, 0.0)), {k: float(v) for k, v in scaling.items()}


def monte_carlo_robustness(problem: Problem, design: Design, pct: float, *, samples: int = 200,
                           seed: int = 0, scheduler: str | None = None,
                           progress=None) -> MonteCarloResult:
    """Eigen test of the ideal loop at ``samples`` random scalings (see module docstring)."""
    from fsf_opt._errors import InputError
    from fsf_opt.model.perturb import polytope_vertices
    from fsf_opt.optimise.sweep import run_sweep, task_seeds

    polytope_vertices(problem, pct)  # validates pct
    if not isinstance(samples, int) or samples < 1:
        raise InputError(f"`samples` must be an integer >= 1; got {samples!r}")
    tasks = [(problem, design, pct, s) for s in task_seeds(seed, samples)]
    out = run_sweep(_sample_margin, tasks, scheduler=scheduler, progress=progress)
    margins = np.array([m for m, _ in out])
    worst = int(np.argmin(margins))
    return MonteCarloResult(pct=float(pct), samples=samples, seed=seed,
                            n_stable=int(np.sum(margins > 0)),
                            worst_margin_rad=float(margins[worst]),
                            worst_scaling=out[worst][1], margins=tuple(margins.tolist()))
