"""The Lyapunov certificate and regional margins of an LTI loop, the realised
(integer-order) loop of a design (``certify_lti``).
"""

from ._lti import certify_lti as certify_lti

__all__ = [
    "certify_lti",
]
