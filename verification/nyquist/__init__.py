"""The modal Nyquist count of a loop too large for an eigenproblem: the loop in
modal coordinates (``ModalLoop``, ``modal_data``, ``modal_loop``), the bounds on a
frequency segment, the proved winding number (``winding``) and the certificate
(``nyquist_certificate``, routed above the ``NYQUIST_*_STATES`` thresholds).
"""

from ._nyquist import initial_grid as initial_grid
from ._nyquist import winding as winding
from ._nyquist_bounds import SLACK as SLACK
from ._nyquist_bounds import ModalLoop as ModalLoop
from ._nyquist_bounds import U as U
from ._nyquist_bounds import channel_values as channel_values
from ._nyquist_bounds import channel_variation as channel_variation
from ._nyquist_cert import NYQUIST_IDEAL_STATES as NYQUIST_IDEAL_STATES
from ._nyquist_cert import NYQUIST_REALISED_STATES as NYQUIST_REALISED_STATES
from ._nyquist_cert import channel_rows as channel_rows
from ._nyquist_cert import modal_data as modal_data
from ._nyquist_cert import modal_loop as modal_loop
from ._nyquist_cert import not_applicable as not_applicable
from ._nyquist_cert import nyquist_certificate as nyquist_certificate

__all__ = [
    "channel_rows",
    "channel_values",
    "channel_variation",
    "initial_grid",
    "modal_data",
    "modal_loop",
    "ModalLoop",
    "not_applicable",
    "nyquist_certificate",
    "NYQUIST_IDEAL_STATES",
    "NYQUIST_REALISED_STATES",
    "SLACK",
    "U",
    "winding",
]
