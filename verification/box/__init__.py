"""Robust stability over a parameter box: the affine loops of the box
(``AffineLoop``, ``loops_for``), the eigenvalue-inclusion bounds (first and second
order, Taylor), grouped isolation, the frequency-pencil exclusion of a segment, the
branch and bound (``prove_box``, ``required_angle``) and the sampled worst case
(``worst_case``, ``angle_margin``).
"""

from ._affine_loop import AffineLoop as AffineLoop
from ._affine_loop import loops_for as loops_for
from ._robust_box import prove_box as prove_box
from ._robust_box import required_angle as required_angle
from ._worst_case import angle_margin as angle_margin
from ._worst_case import worst_case as worst_case

__all__ = [
    "AffineLoop",
    "angle_margin",
    "loops_for",
    "prove_box",
    "required_angle",
    "worst_case",
]
