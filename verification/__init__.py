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
"""

from ._certificate import Certificate
from ._certify import certify
from ._eigen import EigenReport, eigen_test
from ._lti import certify_lti
from ._robust import certify_common

__all__ = ["Certificate", "EigenReport", "certify", "certify_common", "certify_lti", "eigen_test"]
