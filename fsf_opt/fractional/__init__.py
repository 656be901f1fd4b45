"""The commensurate fractional system: expanded equations, principal-sheet modes,
``D^a e^{zt}``, designs (channels and gain) and the exact ideal-loop response.

Stage 2 of the pipeline (``Structure -> FractionalSystem``; docs/architecture.md).
"""
