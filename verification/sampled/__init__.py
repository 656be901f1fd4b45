"""The sampled-data (implemented) loop: the certificate of a discretised loop
(``certify_sampled``) and the certified sample-rate range of a design
(``sampled_part``).
"""

from ._rates import sampled_part as sampled_part
from ._sampled import certify_sampled as certify_sampled

__all__ = [
    "certify_sampled",
    "sampled_part",
]
