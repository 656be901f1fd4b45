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

Rounding is treated explicitly.

* ``A`` is **numerically singular** when
  :math:`\sigma_{\min}(A) \le 10\, n\, u\, \|A\|_F` (``u`` the unit
  round-off): then a matrix within rounding distance of ``A`` has the
  eigenvalue 0, so the test says *not asymptotically stable*; the eigenvalues of
  smallest modulus (those within their error radius of 0, at least one) are
  reported as numerically zero.  Conversely, when
  :math:`\sigma_{\min}(A)` exceeds that level, 0 is not an eigenvalue of any
  such nearby matrix.  This catches double integrators and Jordan blocks at 0
  under similarity transforms, whose computed eigenvalues are of size
  :math:`u^{1/k}` with an arbitrary argument.
* Each computed eigenvalue gets an error radius
  :math:`r_i = \min(\kappa_i, (nu)^{-1/2})\, n u \|A\|_F` with
  :math:`\kappa_i = 1/|y_i^H x_i|` its condition number (unit left/right
  eigenvectors): a first-order bound on the effect of the backward error of the
  QR algorithm, capped at the size of the perturbation of a double eigenvalue.
  A non-zero eigenvalue whose distance to the sector boundary is below
  :math:`r_i` is flagged *uncertain*, on either side: the reason says that the
  test is not reliable there (on the stable side no certificate is expected to
  verify; on the unstable side the loop may be marginally stable).

References
----------
D. Matignon, "Stability results for fractional differential equations with
applications to control processing", Computational Engineering in Systems
Applications, IMACS/IEEE-SMC, Lille, 1996, pp. 963-968.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from fsf_opt._validate import as_square_matrix, check_order

from ._balance import Balanced, balance

__all__ = ["EigenReport", "Spectrum", "analyse", "eigen_test", "sector_distance", "spectrum"]

_U = np.finfo(np.float64).eps / 2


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
        Every eigenvalue strictly outside the closed sector and none numerically zero.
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


def _fmt(z: complex) -> str:
    return f"{z.real:.4g}{z.imag:+.4g}j"


@dataclass(frozen=True)
class Spectrum:
    """Eigen-decomposition of a balanced, scaled matrix ``A_s`` (reused by the modal check)."""

    w: np.ndarray
    vl: np.ndarray
    vr: np.ndarray
    kappa: np.ndarray


def spectrum(As: np.ndarray) -> Spectrum:
    """Eigenvalues, unit left/right eigenvectors and condition numbers ``1/|y^H x|``."""
    w, vl, vr = sla.eig(As, left=True, right=True, check_finite=False)
    s = np.abs(np.einsum("ij,ij->j", vl.conj(), vr))
    kappa = 1.0 / np.maximum(s, np.finfo(float).tiny)
    return Spectrum(w=w, vl=vl, vr=vr, kappa=kappa)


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
    (exactly similar to ``c A``, :mod:`verification._balance`; LAPACK balances
    the same way inside ``xGEEV``) and divided by ``c``, which is exact.
    """
    bal = balance(A)
    As = bal.mats[0]
    spec = spectrum(As)
    return _report(As, bal.c, q, spec, zero_tol), bal, spec


def _report(
    As: np.ndarray, c: float, q: float, spec: Spectrum, zero_tol: float | None
) -> EigenReport:
    n = As.shape[0]
    w = spec.w / c
    fro = float(np.linalg.norm(As, "fro"))
    radius = np.minimum(spec.kappa, 1.0 / np.sqrt(n * _U)) * (n * _U * fro) / c
    if zero_tol is None:
        sigma_min = float(np.linalg.svd(As, compute_uv=False)[-1])
        singular = sigma_min <= 10 * n * _U * fro
        is_zero = (np.abs(w) <= radius) & singular
        if singular and not np.any(is_zero):
            is_zero = np.abs(w) <= np.min(np.abs(w)) * (1 + 1e-12)
    else:
        is_zero = np.abs(w) <= float(zero_tol)
    beta = q * np.pi / 2
    psi = np.where(is_zero, 0.0, np.abs(np.angle(w)))
    dist = np.where(is_zero, 0.0, sector_distance(w, q))
    offending = is_zero | (psi <= beta)
    rho = float(np.max(np.abs(w)))
    margin_rad = float(np.min(psi) - beta)
    dmin = float(np.min(dist))
    distance_margin = dmin / rho if rho > 0 else 0.0
    uncertain = (~is_zero) & (np.abs(dist) <= radius)
    stable = not bool(np.any(offending))
    order_idx = np.argsort(dist[offending])
    unstable = w[offending][order_idx]
    k = int(np.argmin(dist))
    if stable:
        reason = (
            f"all {n} eigenvalues satisfy |arg lambda| > {q:g}*pi/2; the closest, "
            f"{_fmt(w[k])}, has angular margin {psi[k] - beta:.3g} rad and relative "
            f"distance {distance_margin:.3g} to the unstable sector"
        )
        if np.any(uncertain):
            reason += (
                f"; {int(np.count_nonzero(uncertain))} eigenvalue(s) lie within their "
                "rounding-error radius of the sector, so the test is not reliable there"
            )
    else:
        nz = int(np.count_nonzero(is_zero))
        reason = (
            f"{int(np.count_nonzero(offending))} of {n} eigenvalues lie in the unstable "
            f"sector |arg lambda| <= {q:g}*pi/2"
        )
        if nz:
            reason += f" ({nz} numerically zero)"
        reason += f"; the worst is {_fmt(unstable[0])}"
        if np.any(uncertain & offending):
            reason += (
                f"; {int(np.count_nonzero(uncertain & offending))} of them lie within their "
                "rounding-error radius of the boundary, so the test is not reliable there"
            )
    for arr in (w, radius, unstable):
        arr.setflags(write=False)
    unc = w[uncertain]
    unc.setflags(write=False)
    return EigenReport(
        order=q,
        eigenvalues=w,
        stable=stable,
        margin_rad=margin_rad,
        distance_margin=distance_margin,
        spectral_radius=rho,
        unstable_eigenvalues=unstable,
        n_zero=int(np.count_nonzero(is_zero)),
        uncertain_eigenvalues=unc,
        error_radius=radius,
        reason=reason,
    )
