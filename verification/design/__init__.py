"""Whole-design checks: ``certify_design`` (ideal, realised and sampled loops,
vertices, the box, the truth model, damping) and its ``DesignCertificate``; the route
of each loop, the findings, the damping floor, the truth model at nominal parameters,
Monte Carlo robustness.  Public as :mod:`verification.design` (the report is
:mod:`verification.report`).
"""

from ._design import LOOPS as LOOPS
from ._design import DesignCertificate as DesignCertificate
from ._design import certify_design as certify_design
from ._design import damping_floor as damping_floor
from ._findings import nearest_modes as nearest_modes
from ._montecarlo import MonteCarloResult as MonteCarloResult
from ._montecarlo import monte_carlo_robustness as monte_carlo_robustness
from ._truth_nominal import truth_nominal as truth_nominal
from ._truth_nominal import truth_nominal_findings as truth_nominal_findings

__all__ = [
    "certify_design",
    "damping_floor",
    "DesignCertificate",
    "LOOPS",
    "monte_carlo_robustness",
    "MonteCarloResult",
    "nearest_modes",
    "truth_nominal",
    "truth_nominal_findings",
]
