"""The frequency-domain low-rank box proof of beam-like truth models: the low-rank
loop (``lowrank_loop``; ``not_applicable`` says why a problem has none), its bounds
and cells, and the proof (``prove_lowrank``).  Built on the modal Nyquist count.
"""

from ._lowrank_model import lowrank_loop as lowrank_loop
from ._lowrank_model import not_applicable as not_applicable
from ._lowrank_proof import prove_lowrank as prove_lowrank

__all__ = [
    "lowrank_loop",
    "not_applicable",
    "prove_lowrank",
]
