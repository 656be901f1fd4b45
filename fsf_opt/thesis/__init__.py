"""The thesis baseline: LQR, the transforms ``Phi`` and ``G* = G Phi``, the equivalent
``C*``, ``K*``, the reduced-state transform, and the reproduction of every printed value.

Stage 3 of the pipeline (``FractionalSystem -> Design``, thesis method;
docs/architecture.md).
"""
