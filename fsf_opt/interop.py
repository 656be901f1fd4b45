"""python-control interop, public entry point (implementation:
:mod:`fsf_opt.realised.interop`)."""

from fsf_opt.realised.interop import *  # noqa: F403
from fsf_opt.realised.interop import __all__  # noqa: F401
