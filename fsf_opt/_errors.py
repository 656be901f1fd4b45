"""Exception hierarchy of fsf-opt.

Every error that fsf-opt raises on purpose derives from :class:`FsfError`, and
also from the builtin that describes it (``ValueError`` for bad input,
``RuntimeError`` for solver failures), so callers may catch either.  The CLI
catches :class:`FsfError` and prints its one-line message; the exit status is 2
for bad input (:class:`InputError`, :class:`ProblemFileError`) and 1 for a solver
failure (:class:`SolverError`, :class:`NotStabilisableError`).
"""

from __future__ import annotations


class FsfError(Exception):
    """Base class of every deliberate fsf-opt error."""


class InputError(FsfError, ValueError):
    """Bad input: wrong shape, NaN, non-symmetric or indefinite matrix, bad file.

    The message names the offending field and, where possible, the fix.
    """


class ProblemFileError(InputError):
    """A problem, design or certificate file that cannot be read or is malformed."""


class SolverError(FsfError, RuntimeError):
    """A numerical solver (CARE, IPOPT, Clarabel, eigen-solver) failed."""


class NotStabilisableError(SolverError):
    """The LQR problem has no stabilising solution (pair not stabilisable/detectable)."""
