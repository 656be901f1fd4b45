"""The modal block certificate: the Schur basis and its clusters, one small LMI per
block, and the residual bound that carries the blocks back to the full matrix
(``modal_certificate``).
"""

from ._modal import modal_certificate as modal_certificate

__all__ = [
    "modal_certificate",
]
