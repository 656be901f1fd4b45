"""Time responses, public entry point: the ideal fractional loop solved exactly (matrix
Mittag-Leffler function), the realised loop as an LTI system, and response plots.

The implementations live in the pipeline's rooms (docs/architecture.md):
:mod:`fsf_opt.fractional.simulate` (``E_q(A t^q) z0``),
:mod:`fsf_opt.fractional.structure_response` (initial states and history terms of a
structure), :mod:`fsf_opt.realised.simulate` and :mod:`fsf_opt.realised.response_plot`.
"""

from fsf_opt.fractional.responses import HISTORIES, StructureResponse, TimeResponse
from fsf_opt.fractional.simulate import CONDITION_LIMIT, simulate_ideal
from fsf_opt.fractional.structure_response import initial_state, simulate_structure_ideal
from fsf_opt.realised.response_plot import plot_responses
from fsf_opt.realised.simulate import simulate_realised, simulate_structure_realised

__all__ = [
    "CONDITION_LIMIT",
    "HISTORIES",
    "StructureResponse",
    "TimeResponse",
    "initial_state",
    "plot_responses",
    "simulate_ideal",
    "simulate_realised",
    "simulate_structure_ideal",
    "simulate_structure_realised",
]
