"""fsf-opt: fractional-order state feedback for flexible and viscoelastic structures.

Pipeline (docs/architecture.md)::

    problem file -> Structure -> FractionalSystem -> Design -> Certificate -> Report

Public API (imported lazily, so that ``import fsf_opt`` and ``fsf-opt --help``
stay fast).
"""

from __future__ import annotations

import importlib
from typing import Any

from ._errors import FsfError, InputError, NotStabilisableError, ProblemFileError, SolverError

__version__ = "0.1.0"

_LAZY = {
    "Structure": ".model.structure",
    "euler_bernoulli_beam": ".model.builders",
    "spring_mass_chain": ".model.builders",
    "calibrate": ".model.calibration",
    "Channel": ".fractional.expanded",
    "FractionalSystem": ".fractional.expanded",
    "expand": ".fractional.expanded",
    "expand_matrices": ".fractional.expanded",
    "principal_modes": ".fractional.modal",
    "Modes": ".fractional.modal",
    "lqr": ".thesis.lqr",
    "state_space": ".thesis.lqr",
    "transformation": ".thesis.transforms",
    "equivalent_damping": ".thesis.transforms",
    "Problem": ".model.problem",
    "load_problem": ".model.problem",
    "Design": ".fractional.design",
    "lqr_baseline": ".thesis.baseline",
    "reduced_baseline": ".thesis.baseline",
    "transform_baseline": ".thesis.baseline",
    "design_output_feedback": ".optimise.nlp",
    "optimise_design": ".optimise.design_search",
    "make_design": ".optimise.methods",
    "simulate_ideal": ".fractional.simulate",
    "simulate_realised": ".realised.simulate",
}

__all__ = ["FsfError", "InputError", "NotStabilisableError", "ProblemFileError", "SolverError",
           *_LAZY]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name], __name__), name)
    raise AttributeError(f"module 'fsf_opt' has no attribute {name!r}")
