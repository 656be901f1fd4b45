"""Parameter perturbations of a problem: the robustness polytope of docs/conventions.md.

Mass, stiffness and (if present) ``K_V`` are each scaled by a factor in
``[1 - p/100, 1 + p/100]``.  :func:`polytope_vertices` lists the ``2^k`` corner
scalings; :func:`sample_scalings` draws seeded uniform samples inside the box.
The design (channels and gain) is kept; only the plant changes.
"""

from __future__ import annotations

import itertools
from dataclasses import replace

import numpy as np

from fsf_opt._errors import InputError
from fsf_opt.model.problem import Problem
from fsf_opt.model.structure import Structure


def parameter_names(problem: Problem) -> tuple[str, ...]:
    """The perturbed parameters: ``("M", "K")`` plus ``"K_V"`` for a viscoelastic model."""
    return ("M", "K", "K_V") if problem.structure.is_viscoelastic else ("M", "K")


def check_percentage(pct: float) -> float:
    """``pct`` as a float in ``[0, 100)`` (the ``--robust`` percentage)."""
    pct = float(pct)
    if not np.isfinite(pct) or not 0 <= pct < 100:
        raise InputError(f"`--robust` must be a percentage in [0, 100); got {pct!r}")
    return pct


def polytope_vertices(problem: Problem, pct: float) -> list[dict[str, float]]:
    """Every corner of the scaling box, as ``{"M": 1.05, "K": 0.95, ...}``."""
    pct = check_percentage(pct)
    names = parameter_names(problem)
    return [dict(zip(names, (1 + s * pct / 100 for s in signs), strict=True))
            for signs in itertools.product((-1.0, 1.0), repeat=len(names))]


def sample_scalings(problem: Problem, pct: float, count: int, seed: int
                    ) -> list[dict[str, float]]:
    """``count`` seeded uniform samples inside the scaling box."""
    pct = check_percentage(pct)
    names = parameter_names(problem)
    u = np.random.default_rng(seed).uniform(-1, 1, size=(count, len(names)))
    return [dict(zip(names, (1 + x * pct / 100 for x in row), strict=True)) for row in u]


def scaled_problem(problem: Problem, scaling: dict[str, float]) -> Problem:
    """The problem with ``M``, ``K`` (elastic and root springs) and ``K_V`` scaled."""
    s = problem.structure
    unknown = set(scaling) - {"M", "K", "K_V"}
    if unknown:
        raise InputError(f"unknown scaled parameter(s) {sorted(unknown)}; use M, K, K_V")
    fm, fk, fv = (float(scaling.get(k, 1.0)) for k in ("M", "K", "K_V"))
    if min(fm, fk, fv) <= 0:
        raise InputError("scalings must be positive")
    new = Structure(M=s.M * fm, K=s.K * fk, D=s.D, C=s.C,
                    K_V=None if s.K_V is None else s.K_V * fv, b=s.b,
                    dof_labels=s.dof_labels, actuator_labels=s.actuator_labels, name=s.name)
    return replace(problem, structure=new)
