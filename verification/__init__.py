"""Stability certificates for commensurate fractional loops ``D^q z = A z``.

Public API (everything else is private):

* :func:`certify` -- eigen test plus a verified certificate (generic SDP or
  modal blocks with a perturbation bound) for ``0 < q < 2``;
* :func:`certify_lti` -- Lyapunov certificate and regional margins of an LTI loop;
* :func:`certify_common` -- common certificate over vertex matrices, plus eigen
  tests at vertices and seeded samples;
* :func:`eigen_test` -- the exact Matignon test;
* :class:`Certificate`, :class:`EigenReport` -- the results.

Importing this package is cheap: cvxpy is imported only when an SDP is solved.
See ``docs/conventions.md`` ("Certificates") for the conventions.

The code lives in rooms, one subpackage per concept, each with its public names in its
``__init__`` (docs/architecture.md): :mod:`~verification.eigen`, :mod:`~verification.lmi`,
:mod:`~verification.modal`, :mod:`~verification.box`, :mod:`~verification.nyquist`,
:mod:`~verification.lowrank`, :mod:`~verification.lti`, :mod:`~verification.sampled`,
:mod:`~verification.robust` and the whole-design checks :mod:`verification.design`; the
report is :mod:`verification.report`.
"""

from ._certificate import Certificate as Certificate
from ._certify import certify as certify
from ._robust import certify_common as certify_common
from .eigen import EigenReport as EigenReport
from .eigen import eigen_test as eigen_test
from .lti import certify_lti as certify_lti

__all__ = ["Certificate", "EigenReport", "certify", "certify_common", "certify_lti", "eigen_test"]
