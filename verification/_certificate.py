"""The :class:`Certificate` returned by every check of :mod:`verification`.

A certificate records the exact eigenvalue test (Matignon 1996), the check that
decided the verdict, and the numeric re-check values with their thresholds, so
that a reader can see *why* a loop is called certified, unstable or inconclusive.

Verdict rule (``docs/conventions.md``, "Certificates"):

* ``"certified"`` -- the eigen test says stable **and** a certificate (LMI,
  Lyapunov matrix, or modal blocks with a perturbation bound) passed its numpy
  re-check;
* ``"unstable"`` -- the eigen test says unstable (whatever an LMI solver said);
* ``"inconclusive"`` -- the eigen test says stable but no certificate verified,
  or the eigen test cannot decide (``eigen_decided`` False: some eigenvalues
  cannot be told from 0 or from the sector boundary within their rounding-error
  radius, and none is resolvably unstable).

The rule is enforced at construction, so no code path can build a certificate
that says "certified" for an eigen-unstable loop.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from fsf_opt._errors import InputError

__all__ = ["Certificate", "VERDICTS", "verdict_from", "json_safe"]

VERDICTS = ("certified", "unstable", "inconclusive")


def verdict_from(stable: bool, verified: bool, decided: bool = True) -> str:
    """Combine the eigen test and the certificate re-check into a verdict.

    ``decided=False`` (the eigen test cannot tell, e.g. an eigenvalue that cannot
    be told from 0) gives ``"inconclusive"`` whatever the re-check said.
    """
    if not decided:
        return "inconclusive"
    if not stable:
        return "unstable"
    return "certified" if verified else "inconclusive"


def json_safe(value: Any) -> Any:
    """Convert ``value`` to plain JSON types.

    Complex numbers become ``{"re": ..., "im": ...}``, arrays become lists,
    numpy scalars become Python scalars and non-finite floats become ``None``
    (strict JSON has no NaN or infinity).
    """
    if isinstance(value, Mapping):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, np.ndarray):
        return [json_safe(v) for v in value.tolist()]
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (complex, np.complexfloating)):
        return {"re": json_safe(float(value.real)), "im": json_safe(float(value.imag))}
    if isinstance(value, (float, np.floating)):
        v = float(value)
        return v if math.isfinite(v) else None
    if value is None or isinstance(value, str):
        return value
    return str(value)


def _frozen_complex(values: Any, name: str) -> np.ndarray:
    arr = np.array(values if values is not None else [], dtype=np.complex128).reshape(-1)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, kw_only=True)
class Certificate:
    """Stability certificate of ``D^order z = A z`` (or of an LTI loop, order 1).

    Parameters
    ----------
    order : float
        Commensurate order ``q`` in ``(0, 2)``; 1 for an ordinary LTI loop.
    verdict : {"certified", "unstable", "inconclusive"}
        See the module docstring; must agree with ``stable`` and ``certified``.
    stable : bool
        Result of the exact eigenvalue test: every eigenvalue satisfies
        ``|arg lambda| > order*pi/2`` (Matignon 1996), none is numerically zero.
    certified : bool
        True iff ``stable`` and a certificate passed its numpy re-check.
    margin_rad : float
        Angular margin ``min |arg lambda| - order*pi/2`` in radians (negative
        when unstable).  Misleading near a real eigenvalue at 0; see
        ``distance_margin``.
    distance_margin : float
        Signed Euclidean distance of the spectrum to the closed unstable sector
        ``|arg lambda| <= order*pi/2``, divided by the spectral radius (positive
        outside the sector, negative inside, 0 for an eigenvalue at 0).
    eigenvalues, unstable_eigenvalues : complex arrays
        The spectrum and its offending part.
    method : str
        The check that decided, e.g. ``"generic SDP"``, ``"modal blocks +
        perturbation bound"``, ``"Lyapunov equation"``, ``"eigen test"``.
    solver_status : str or None
        Status string of the numerical solver, if one was used.
    reason : str
        A plain-language sentence explaining the verdict.
    checks : dict
        Numeric re-check values and their thresholds.
    wall_s : float
        Wall-clock seconds spent.
    loop : str
        Which loop this is about ("ideal", "realised", ...); set by the caller.
    details : dict
        Further JSON-safe data (regional margins, robustness evidence, ...).
    margin_error_rad : float
        Error bound of ``margin_rad`` from the eigenvalue error radii (NaN if
        unknown).
    eigen_decided : bool
        False when the eigen test cannot decide (``stable`` is then False and
        the verdict ``"inconclusive"``).
    margin_enclosure : (float, float) or None
        Rigorous enclosure ``[lo, hi]`` of the angular margin when the verified
        layer (:mod:`verification.eigen._verified`) decided, else None.
    X : ndarray or None
        The verified certificate matrix for the *original* ``A`` when one was
        formed (realified ``[[Xr, -Xi], [Xi, Xr]]`` for ``0 < order < 1``); not
        serialised by :meth:`to_dict`.

    Raises
    ------
    InputError
        If the verdict disagrees with ``stable`` / ``certified``.
    """

    order: float
    verdict: str
    stable: bool
    certified: bool
    margin_rad: float
    distance_margin: float
    eigenvalues: np.ndarray = field(default_factory=lambda: np.zeros(0, complex))
    unstable_eigenvalues: np.ndarray = field(default_factory=lambda: np.zeros(0, complex))
    method: str = "eigen test"
    solver_status: str | None = None
    reason: str = ""
    checks: dict = field(default_factory=dict)
    wall_s: float = 0.0
    loop: str = "ideal"
    details: dict = field(default_factory=dict)
    margin_error_rad: float = float("nan")
    eigen_decided: bool = True
    margin_enclosure: tuple[float, float] | None = None
    X: np.ndarray | None = field(default=None, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.verdict not in VERDICTS:
            raise InputError(f"`verdict` must be one of {VERDICTS}; got {self.verdict!r}")
        stable, certified = bool(self.stable), bool(self.certified)
        decided = bool(self.eigen_decided)
        if certified and not stable:
            raise InputError("`certified` cannot be True when the eigen test says unstable")
        if stable and not decided:
            raise InputError("`stable` cannot be True when the eigen test is undecided")
        expected = verdict_from(stable, certified, decided)
        if self.verdict != expected:
            raise InputError(
                f"`verdict` {self.verdict!r} contradicts stable={stable}, "
                f"certified={certified}, eigen_decided={decided} (expected {expected!r})"
            )
        if not isinstance(self.loop, str) or not self.loop:
            raise InputError(f"`loop` must be a non-empty string; got {self.loop!r}")
        set_ = object.__setattr__
        set_(self, "stable", stable)
        set_(self, "certified", certified)
        set_(self, "order", float(self.order))
        set_(self, "margin_rad", float(self.margin_rad))
        set_(self, "distance_margin", float(self.distance_margin))
        set_(self, "margin_error_rad", float(self.margin_error_rad))
        set_(self, "eigen_decided", decided)
        set_(self, "wall_s", float(self.wall_s))
        set_(self, "eigenvalues", _frozen_complex(self.eigenvalues, "eigenvalues"))
        set_(
            self,
            "unstable_eigenvalues",
            _frozen_complex(self.unstable_eigenvalues, "unstable_eigenvalues"),
        )
        set_(self, "checks", dict(self.checks))
        set_(self, "details", dict(self.details))
        if self.margin_enclosure is not None:
            lo, hi = (float(v) for v in self.margin_enclosure)
            if not lo <= hi:
                raise InputError(f"`margin_enclosure` must satisfy lo <= hi; got {lo}, {hi}")
            set_(self, "margin_enclosure", (lo, hi))
        if self.X is not None:
            x = np.array(self.X, dtype=np.float64)
            x.setflags(write=False)
            set_(self, "X", x)

    def to_dict(self) -> dict:
        """Return a JSON-safe dictionary (complex numbers as ``{"re", "im"}``).

        The certificate matrix ``X`` is left out (it can be large); everything
        else, including ``checks`` and ``details``, is converted by
        :func:`json_safe`.
        """
        return {
            "loop": self.loop,
            "order": self.order,
            "verdict": self.verdict,
            "stable": self.stable,
            "certified": self.certified,
            "margin_rad": json_safe(self.margin_rad),
            "distance_margin": json_safe(self.distance_margin),
            "margin_error_rad": json_safe(self.margin_error_rad),
            "eigen_decided": self.eigen_decided,
            "margin_enclosure": json_safe(self.margin_enclosure),
            "unstable_eigenvalues": json_safe(self.unstable_eigenvalues),
            "eigenvalues": json_safe(self.eigenvalues),
            "method": self.method,
            "solver_status": self.solver_status,
            "reason": self.reason,
            "checks": json_safe(self.checks),
            "details": json_safe(self.details),
            "wall_s": json_safe(self.wall_s),
        }
