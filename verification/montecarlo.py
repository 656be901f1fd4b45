"""Monte Carlo robustness of a design: the public path of
:func:`verification.design.monte_carlo_robustness` (the code lives in
``verification/design/_montecarlo.py``)."""

from .design import MonteCarloResult as MonteCarloResult
from .design import monte_carlo_robustness as monte_carlo_robustness

__all__ = ["MonteCarloResult", "monte_carlo_robustness"]
