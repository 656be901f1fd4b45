"""The LMI certificates of ``D^q z = A z``: the forms and blocks of the matrix
inequality (``lmi_blocks``, ``default_form``), its solution by an SDP solver
(``solve_lmi``; cvxpy is imported only then) and the numpy re-check (``recheck``).
"""

from ._lmi import default_form as default_form
from ._lmi import lmi_blocks as lmi_blocks
from ._sdp import recheck as recheck
from ._sdp import solve_lmi as solve_lmi

__all__ = [
    "default_form",
    "lmi_blocks",
    "recheck",
    "solve_lmi",
]
