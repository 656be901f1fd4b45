r"""Exact eigenvalue test for commensurate fractional systems (Matignon 1996).

The system :math:`D^q z = A z` with :math:`0 < q < 2` is asymptotically stable
if and only if every eigenvalue of ``A`` satisfies
:math:`|\arg\lambda| > q\pi/2` (Matignon 1996).  An eigenvalue at 0 lies on the
boundary of the unstable sector, so it makes the system not asymptotically
stable.

Two margins are reported:

* the **angular margin** :math:`\min_i |\arg\lambda_i| - q\pi/2` (radians);
  it is scale-free but misleading near a real eigenvalue at 0, whose argument
  jumps between 0 and :math:`\pi` under rounding;
* the **distance margin**: the signed Euclidean distance of the spectrum to the
  closed sector :math:`S_q = \{z : |\arg z| \le q\pi/2\} \cup \{0\}`,
  positive outside, negative inside, divided by the spectral radius
  :math:`\rho(A)`.  Dividing by :math:`\rho(A)` (not by :math:`\|A\|`) keeps the
  margin invariant under similarity transforms and positive scaling of ``A``.
  For an eigenvalue :math:`\lambda = r e^{i\psi}` and
  :math:`x = \big||\psi| - q\pi/2\big|`, the distance is
  :math:`r \sin x` if :math:`x \le \pi/2` and :math:`r` otherwise.

Rounding is treated explicitly; the test has three outcomes (``stable``;
unstable; undecided, ``decided`` False, reported as ``"inconclusive"`` by
:func:`verification.certify`).

* ``A`` is pre-conditioned exactly (:mod:`verification.eigen._balance`: power-of-two
  scaling from the largest entry, balancing only where it lowers the norm), so
  the test is invariant under scaling of ``A``.
* The strongly connected components of the non-zero pattern give an exact
  block-triangular form; each diagonal block is analysed alone (the spectrum
  is the union), with the backward error :math:`\epsilon = n u \|A_s\|_F` of
  the whole matrix (:mod:`verification.eigen._radii`).
* Each computed eigenvalue gets an error radius: :math:`\kappa_i \epsilon` with
  :math:`\kappa_i = 1/|y_i^H x_i|` (first order) for an isolated eigenvalue; for
  a cluster of ``k`` interacting eigenvalues of diameter ``D`` (near-Jordan
  blocks), :math:`\min(D + k \max\kappa_j\epsilon, D + s_k)` with the Hoelder
  spread :math:`s_k = 2 (10\epsilon)^{1/k} \|A_s\|_F^{1-1/k}`
  (:func:`verification.eigen._radii.error_radii`).
* An eigenvalue whose disc contains 0 cannot be told from 0.  It makes the
  system unstable only if it is resolvably zero *and* ``A_s`` is proved exactly
  singular (rank over the rationals,
  :func:`verification.eigen._verified.exactly_singular`): resolvably zero means
  computed exactly 0, or part of a small cluster (2 to 4) within rounding of a
  defective zero of a numerically singular block (a double integrator under a
  similarity transform).  Otherwise it leaves the test undecided.
* When the power-of-two scaling cannot be kept exact (entries spanning more
  than the binary64 range, :mod:`verification.eigen._balance`), the test is
  undecided: the matrix it would judge is not similar to ``A``.
* A non-zero eigenvalue inside the sector is unstable if its disc lies inside
  (or it is computed exactly on the boundary); if its disc crosses the
  boundary the test is undecided.  Eigenvalues within their radius of the
  boundary are flagged *uncertain* on either side.
* ``margin_error_rad`` bounds the error of ``margin_rad``: the argument of an
  eigenvalue ``w`` with radius ``r < |w|`` is known to :math:`\arcsin(r/|w|)`,
  otherwise to :math:`\pi`.

References
----------
D. Matignon, "Stability results for fractional differential equations with
applications to control processing", Computational Engineering in Systems
Applications, IMACS/IEEE-SMC, Lille, 1996, pp. 963-968.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from fsf_opt._validate import as_square_matrix, check_order

from ._balance import Balanced, balance
from ._radii import Spectrum, decoupled, spectrum
from ._verified import exactly_singular

__all__ = ["EigenReport", "Spectrum", "analyse", "eigen_test", "sector_distance", "spectrum"]


def sector_distance(eigenvalues: np.ndarray, order: float) -> np.ndarray:
    """Signed Euclidean distance of each eigenvalue to the closed unstable sector.

    Parameters
    ----------
    eigenvalues : complex array
    order : float
        Commensurate order ``q`` in ``(0, 2)``; the sector is ``|arg z| <= q*pi/2``.

    Returns
    -------
    ndarray
        Positive outside the sector (stable side), negative inside, 0 at 0.
    """
    lam = np.asarray(eigenvalues, dtype=np.complex128)
    beta = order * np.pi / 2
    r = np.abs(lam)
    psi = np.abs(np.angle(lam))
    x = np.abs(psi - beta)
    dist = np.where(x <= np.pi / 2, r * np.sin(np.minimum(x, np.pi / 2)), r)
    return np.where(psi > beta, dist, -dist) * (r > 0)


@dataclass(frozen=True, kw_only=True)
class EigenReport:
    """Result of the Matignon eigenvalue test.

    Attributes
    ----------
    order : float
    eigenvalues : complex ndarray
    stable : bool
        Every eigenvalue strictly outside the closed sector and none numerically
        zero or undecided.
    margin_rad : float
        ``min |arg lambda| - order*pi/2`` (numerically zero eigenvalues count with
        argument 0).
    distance_margin : float
        Minimum signed distance to the sector divided by ``spectral_radius``.
    spectral_radius : float
    unstable_eigenvalues : complex ndarray
        Eigenvalues in the closed sector or numerically zero.
    n_zero : int
        Number of numerically zero eigenvalues.
    uncertain_eigenvalues : complex ndarray
        Non-zero eigenvalues (on either side) whose distance to the sector
        boundary is below their error radius.
    error_radius : ndarray
        First-order rounding-error radius of each eigenvalue.
    reason : str
        One plain-language sentence.
    """

    order: float
    eigenvalues: np.ndarray
    stable: bool
    margin_rad: float
    distance_margin: float
    spectral_radius: float
    unstable_eigenvalues: np.ndarray
    n_zero: int
    uncertain_eigenvalues: np.ndarray
    error_radius: np.ndarray
    reason: str
    decided: bool = True
    margin_error_rad: float = float("nan")


def _fmt(z: complex) -> str:
    return f"{z.real:.4g}{z.imag:+.4g}j"


def eigen_test(A, order: float, *, zero_tol: float | None = None) -> EigenReport:
    """Matignon stability test of ``D^order z = A z``.

    Parameters
    ----------
    A : (n, n) array_like
        Real state matrix.
    order : float
        Commensurate order ``q``, ``0 < q < 2``.
    zero_tol : float, optional
        Absolute modulus at or below which an eigenvalue counts as zero.  By
        default the singular-value rule of the module docstring is used.

    Returns
    -------
    EigenReport

    Raises
    ------
    InputError
        If ``A`` is not a finite real square matrix or ``order`` is not in (0, 2).

    References
    ----------
    Matignon (1996), see the module docstring.
    """
    A = as_square_matrix(A)
    q = check_order(order)
    return analyse(A, q, zero_tol=zero_tol)[0]


def analyse(
    A: np.ndarray, q: float, *, zero_tol: float | None = None
) -> tuple[EigenReport, Balanced, Spectrum]:
    """Eigen test of validated ``A``; also return the balancing and the spectrum.

    The eigenvalues are computed for the balanced, power-of-two scaled ``A_s``
    (exactly similar to ``c A``, :mod:`verification.eigen._balance`; LAPACK balances
    the same way inside ``xGEEV``) and divided by ``c``, which is exact.
    """
    bal = balance(A)
    As = bal.mats[0]
    spec = spectrum(As)
    rep = _report(As, bal.c, q, spec, zero_tol)
    if not bal.spectral:
        rep = replace(rep, decided=False, stable=False, reason=(
            f"the eigen test cannot decide: {bal.reason}"))
    return rep, bal, spec


def _angle_error(w: np.ndarray, radius: np.ndarray) -> np.ndarray:
    """Largest change of ``arg`` within the disc ``|z - w| <= radius`` (pi if it holds 0)."""
    r = np.abs(w)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(r > radius, radius / np.where(r > 0, r, 1.0), 1.0)
    return np.where(r > radius, np.arcsin(np.clip(ratio, 0.0, 1.0)), np.pi)


def _margin_error(psi: np.ndarray, err: np.ndarray) -> float:
    """Error bound of ``min(psi)``: the true minimum lies in ``[lo, hi]``."""
    m = float(np.min(psi))
    lo = float(np.min(np.maximum(psi - err, 0.0)))
    hi = float(np.min(np.minimum(psi + err, np.pi)))
    return min(max(m - lo, hi - m), np.pi)


def _reason(
    n: int, q: float, w: np.ndarray, cls: dict[str, np.ndarray], k: int, margins: tuple
) -> str:
    """One plain-language sentence for the report (``cls``: boolean class masks).

    ``margins`` is ``(psi_k, distance_margin, margin_error_rad, worst)`` with
    ``worst`` the most offending eigenvalue (or None).
    """
    psi_k, dm, err, worst = margins
    cnt = {key: int(np.count_nonzero(val)) for key, val in cls.items()}
    beta = q * np.pi / 2
    if cnt["zero"] or cnt["sure_off"]:
        text = (
            f"{cnt['off']} of {n} eigenvalues lie in the unstable sector "
            f"|arg lambda| <= {q:g}*pi/2"
        )
        if cnt["zero"]:
            text += f" ({cnt['zero']} numerically zero)"
        text += f"; the worst is {_fmt(worst)}"
        if cnt["unsure_off"] + cnt["near"]:
            text += (
                f"; {cnt['unsure_off'] + cnt['near']} of them lie within their "
                "rounding-error radius of the boundary, so the test is not reliable there"
            )
        return text
    if cnt["near"] or cnt["unsure_off"]:
        parts = []
        if cnt["near"]:
            parts.append(
                f"{cnt['near']} eigenvalue(s) cannot be told from 0 within their "
                "rounding-error radius (argument unknown)"
            )
        if cnt["unsure_off"]:
            parts.append(
                f"{cnt['unsure_off']} eigenvalue(s) lie in the sector |arg lambda| <= "
                f"{q:g}*pi/2 but within their rounding-error radius of its boundary"
            )
        return (
            "the eigen test cannot decide: " + " and ".join(parts)
            + "; the test is not reliable there, and no other eigenvalue is unstable"
        )
    text = (
        f"all {n} eigenvalues satisfy |arg lambda| > {q:g}*pi/2; the closest, "
        f"{_fmt(w[k])}, has angular margin {psi_k - beta:.3g} rad (+- {err:.2g}) and "
        f"relative distance {dm:.3g} to the unstable sector"
    )
    if cnt["uncertain"]:
        text += (
            f"; {cnt['uncertain']} eigenvalue(s) lie within their "
            "rounding-error radius of the sector, so the test is not reliable there"
        )
    return text


def _report(
    As: np.ndarray, c: float, q: float, spec: Spectrum, zero_tol: float | None
) -> EigenReport:
    n = As.shape[0]
    ws, radius, zero, near = decoupled(As, spec)
    if zero_tol is not None:
        with np.errstate(over="ignore"):
            zero = np.abs(ws) / c <= float(zero_tol)
        near = np.zeros(n, dtype=bool)
    elif np.any(zero) and not exactly_singular(As):
        # a zero eigenvalue is a verdict only when proved: A_s exactly singular
        zero, near = np.zeros(n, dtype=bool), near | zero
    beta = q * np.pi / 2
    unres = zero | near
    psi = np.where(unres, 0.0, np.abs(np.angle(ws)))
    dist = np.where(unres, 0.0, sector_distance(ws, q))
    err = np.where(zero, 0.0, _angle_error(ws, radius))
    point_off = ~unres & (psi <= beta)
    # resolvably inside the sector, or computed exactly on its boundary (structural,
    # e.g. an undamped oscillator at order 1)
    sure_off = point_off & ((dist < -radius) | (psi == beta))
    cls = {
        "zero": zero,
        "near": near,
        "sure_off": sure_off,
        "unsure_off": point_off & ~sure_off,
        "uncertain": ~unres & (np.abs(dist) <= radius),
        "off": unres | point_off,
    }
    decided = bool(np.any(zero) or np.any(cls["sure_off"])) or not (
        np.any(near) or np.any(cls["unsure_off"])
    )
    stable = decided and not bool(np.any(cls["off"]))
    rho_s = float(np.max(np.abs(ws)))
    dmin = float(np.min(dist))
    distance_margin = dmin / rho_s if rho_s > 0 else 0.0
    margin_err = _margin_error(psi, err)
    k = int(np.argmin(dist))
    w = ws / c
    off = cls["off"]
    unstable = w[off][np.argsort(dist[off], kind="stable")]
    worst = unstable[0] if unstable.size else None
    reason = _reason(n, q, w, cls, k, (psi[k], distance_margin, margin_err, worst))
    rad = radius / c
    unc = w[cls["uncertain"]]
    for arr in (w, rad, unstable, unc):
        arr.setflags(write=False)
    return EigenReport(
        order=q,
        eigenvalues=w,
        stable=stable,
        margin_rad=float(np.min(psi) - beta),
        distance_margin=distance_margin,
        spectral_radius=rho_s / c,
        unstable_eigenvalues=unstable,
        n_zero=int(np.count_nonzero(unres)),
        uncertain_eigenvalues=unc,
        error_radius=rad,
        reason=reason,
        decided=decided,
        margin_error_rad=margin_err,
    )
