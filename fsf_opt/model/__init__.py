"""The structural model: FE matrices, builders, calibration, problem files, orders.

Stage 1 of the pipeline (``problem file -> Structure``); imports nothing above it
(docs/architecture.md).
"""
