"""The optimised design: the CasADi/IPOPT output-feedback NLP, channel selection,
the ideal-loop margin constraint, Dask sweeps, and ``make_design`` for every method.

Stage 3 of the pipeline (``FractionalSystem -> Design``, optimised; docs/architecture.md).
"""
