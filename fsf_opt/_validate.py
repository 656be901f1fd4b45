"""Validation of public inputs, shared by :mod:`fsf_opt` and :mod:`verification`.

Checks run once, at a public boundary (never with ``assert``); private modules assume
validated ``float64`` arrays.  Every message names the argument as the caller wrote it.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from fsf_opt._errors import InputError


def _float_array(value: object, name: str, what: str) -> np.ndarray:
    """``value`` as a real ``float64`` array (a complex array with zero imaginary part is
    accepted), or raise :class:`InputError` naming ``name``."""
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError):  # ragged lists and the like
        raise InputError(f"`{name}` must be a {what}; got {type(value).__name__}") from None
    if arr.dtype == object:
        raise InputError(f"`{name}` must be a {what}; got a ragged or object array")
    if np.iscomplexobj(arr):
        if np.any(arr.imag != 0):
            raise InputError(f"`{name}` must be real; got a complex matrix")
        arr = arr.real
    if not (np.issubdtype(arr.dtype, np.number) or arr.dtype == bool):
        raise InputError(f"`{name}` must be numeric; got dtype {arr.dtype}")
    return np.array(arr, dtype=np.float64)


def _check_finite(arr: np.ndarray, name: str) -> np.ndarray:
    if not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))[0]
        count = int(np.count_nonzero(~np.isfinite(arr)))
        raise InputError(f"`{name}` must be finite; got {count} NaN or infinite entries "
                         f"(first at {tuple(int(i) for i in bad)}: {arr[tuple(bad)]})")
    return arr


def as_matrix(value: object, name: str, *, shape: tuple[int, int] | None = None,
              dtype: type = np.float64) -> np.ndarray:
    """Return ``value`` as a finite 2-D float64 array, or raise :class:`InputError`."""
    arr = _float_array(value, name, "numeric matrix").astype(dtype, copy=False)
    if arr.ndim != 2:
        raise InputError(f"`{name}` must be a 2-D matrix; got {arr.ndim} dimension(s)")
    if shape is not None and arr.shape != shape:
        raise InputError(f"`{name}` has the wrong shape; expected {shape} but found {arr.shape}")
    return _check_finite(arr, name)


def as_square_matrix(value: object, name: str = "A") -> np.ndarray:
    """Return ``value`` as a finite, real, square, non-empty ``float64`` array.

    Raises
    ------
    InputError
        If ``value`` is not a 2-D square array of finite real numbers.
    """
    arr = _float_array(value, name, "square real matrix")
    if arr.ndim != 2 or arr.shape[0] != arr.shape[1]:
        raise InputError(f"`{name}` must be square; got shape {arr.shape}")
    if arr.shape[0] == 0:
        raise InputError(f"`{name}` must be non-empty; got shape {arr.shape}")
    return _check_finite(arr, name)


def check_square(arr: np.ndarray, name: str) -> int:
    """Check that ``arr`` is square and return its size."""
    if arr.shape[0] != arr.shape[1]:
        raise InputError(f"`{name}` must be square; got shape {arr.shape}")
    return arr.shape[0]


def asymmetry(arr: np.ndarray) -> float:
    """Relative asymmetry ``max|A - A^T| / max(1, max|A|)``."""
    scale = max(1.0, float(np.max(np.abs(arr)))) if arr.size else 1.0
    return float(np.max(np.abs(arr - arr.T))) / scale if arr.size else 0.0


def check_symmetric(arr: np.ndarray, name: str, *, rtol: float = 1e-10) -> np.ndarray:
    """Raise unless ``arr`` is symmetric to ``rtol``; return its symmetric part."""
    asym = asymmetry(arr)
    if asym > rtol:
        raise InputError(f"`{name}` must be symmetric (max asymmetry {asym:.1e})")
    return 0.5 * (arr + arr.T)


def _cholesky_ok(arr: np.ndarray, shift: float) -> bool:
    """Whether ``arr + shift I`` has a Cholesky factor: an O(N^3/3) sufficient test that
    spares the eigenvalues (a failure falls back to ``eigvalsh``)."""
    try:
        np.linalg.cholesky(arr + shift * np.eye(arr.shape[0]))
    except np.linalg.LinAlgError:
        return False
    return True


def check_positive_definite(arr: np.ndarray, name: str) -> None:
    """Raise unless the symmetric matrix ``arr`` is positive definite."""
    if arr.size and _cholesky_ok(arr, -1e-12 * float(np.max(np.sum(np.abs(arr), axis=1)))):
        return  # shift by -1e-12 ||A||_inf >= 1e-12 lambda_max: the test below would pass
    eig = np.linalg.eigvalsh(arr)
    scale = max(float(np.max(np.abs(eig))), 1e-300)
    if eig[0] <= 1e-12 * scale:
        raise InputError(f"`{name}` must be positive definite (smallest eigenvalue "
                         f"{eig[0]:.3e})")


def check_positive_semidefinite(arr: np.ndarray, name: str) -> None:
    """Raise unless the symmetric matrix ``arr`` is positive semidefinite."""
    if arr.size == 0 or not np.any(arr):
        return
    if _cholesky_ok(arr, 1e-10 * float(np.max(np.abs(np.diag(arr))))):
        return  # shift by 1e-10 max|a_ii| <= 1e-10 lambda_max: the test below would pass
    eig = np.linalg.eigvalsh(arr)
    scale = max(float(np.max(np.abs(eig))), 1e-300)
    if eig[0] < -1e-10 * scale:
        raise InputError(f"`{name}` must be positive semidefinite (smallest eigenvalue "
                         f"{eig[0]:.3e})")


def check_finite_scalar(value: object, name: str, *, positive: bool = False,
                        nonnegative: bool = False) -> float:
    """Return ``value`` as a finite float, checking its sign if asked."""
    try:
        x = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise InputError(f"`{name}` must be a number; got {value!r}") from None
    if not np.isfinite(x):
        raise InputError(f"`{name}` must be finite; got {value!r}")
    if positive and x <= 0:
        raise InputError(f"`{name}` must be positive; got {x!r}")
    if nonnegative and x < 0:
        raise InputError(f"`{name}` must be non-negative; got {x!r}")
    return x


def check_positive(value: Any, name: str, *, upper: float | None = None) -> float:
    """Return ``value`` as a positive finite float (``< upper`` if given)."""
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise InputError(f"`{name}` must be a positive number; got {value!r}") from exc
    if not (np.isfinite(v) and v > 0):
        raise InputError(f"`{name}` must be a positive number; got {value!r}")
    if upper is not None and not v < upper:
        raise InputError(f"`{name}` must be smaller than {upper:g}; got {value!r}")
    return v


def check_interval(value: Any, name: str, *, low: float = -np.inf, high: float = np.inf,
                   low_open: bool = False, high_open: bool = False) -> float:
    """Return ``value`` as a finite float in the interval from ``low`` to ``high``.

    Raises
    ------
    InputError
        Naming ``name`` and the interval, if ``value`` is not a real number (booleans
        are refused) or lies outside it.
    """
    span = f"{'(' if low_open else '['}{low:g}, {high:g}{')' if high_open else ']'}"
    try:
        if isinstance(value, bool):
            raise TypeError
        x = float(value)
    except (TypeError, ValueError):
        raise InputError(f"`{name}` must be a real number in {span}; got {value!r}") from None
    above = x > low if low_open else x >= low
    below = x < high if high_open else x <= high
    if not (np.isfinite(x) and above and below):
        raise InputError(f"`{name}` must lie in {span}; got {value!r}")
    return x


def check_order(order: Any, *, low: float = 0.0, high: float = 2.0) -> float:
    """Return the commensurate order as a float in the open interval ``(low, high)``."""
    return check_interval(order, "order", low=low, high=high, low_open=True, high_open=True)


def check_options(options: Mapping[str, Any] | None, name: str = "solver_options") -> dict:
    """Return a copy of an optional mapping of solver options."""
    if options is None:
        return {}
    if not isinstance(options, Mapping):
        raise InputError(f"`{name}` must be a mapping or None; got {type(options).__name__}")
    return dict(options)


def check_weight(value: object, name: str, size: int, *, definite: bool) -> np.ndarray:
    if np.ndim(value) == 0:
        try:
            value = float(value) * np.eye(size)  # type: ignore[arg-type]
        except (TypeError, ValueError):
            raise InputError(f"`{name}` must be a number or a matrix; got {value!r}") from None
    arr = as_matrix(value, name, shape=(size, size))
    arr = check_symmetric(arr, name, rtol=1e-8)
    if definite:
        check_positive_definite(arr, name)
    else:
        check_positive_semidefinite(arr, name)
    return arr


def validate_plant(A: object, B: object, C: object | None, Q: object, R: object,
                   X0: object) -> tuple[np.ndarray, ...]:
    """Validated float64 ``(A, B, C, Q, R, X0)``; ``C = None`` means ``C = I``.

    ``R`` may be a scalar (meaning ``R * I``).  Shape messages follow
    python-control: "expected (n, n) but found (k, l)".

    Raises
    ------
    InputError
        Non-finite entries, wrong shapes, ``Q`` or ``X0`` not symmetric PSD, ``R``
        not symmetric PD.
    """
    A = as_matrix(A, "A")
    n = check_square(A, "A")
    if n == 0:
        raise InputError("`A` must have at least one state; got shape (0, 0)")
    B = as_matrix(B, "B")
    if B.shape[0] != n or B.shape[1] == 0:
        raise InputError(f"Incompatible dimensions of `B`; expected ({n}, m) with m >= 1 but "
                         f"found {B.shape}")
    m = B.shape[1]
    C = np.eye(n) if C is None else as_matrix(C, "C")
    if C.shape[1] != n or C.shape[0] == 0:
        raise InputError(f"Incompatible dimensions of `C`; expected (p, {n}) with p >= 1 but "
                         f"found {C.shape}")
    Q = check_weight(Q, "Q", n, definite=False)
    R = check_weight(R, "R", m, definite=True)
    X0 = check_weight(X0, "X0", n, definite=False)
    return A, B, C, Q, R, X0


def check_gain(F: object, m: int, p: int, name: str = "F") -> np.ndarray:
    """A finite ``(m, p)`` gain (a scalar for a SISO loop)."""
    if np.ndim(F) == 0 and m == p == 1:
        F = [[F]]
    return as_matrix(F, name, shape=(m, p))


#: Lowest and highest edge of an Oustaloup band, rad/s (the shipped problems use 0.01 to
#: 1e4; ``band = "auto"`` of the 200-element cantilever reaches 2.9e8).
MIN_BAND_EDGE, MAX_BAND_EDGE = 1e-6, 1e10
#: Widest Oustaloup band, in decades.  The filter's poles and zeros span the band, all in
#: one loop matrix; on two_dof the index ``J`` keeps an error bound up to 10 decades and
#: loses it at 11 (an honest one-line error), and beyond 12 decades the smallest poles
#: sit below the float64 resolution (``1e-16``) of the largest.
MAX_BAND_DECADES = 12.0


def check_band(value: object, name: str) -> tuple[float, float]:
    """Return an Oustaloup band ``(low, high)`` in rad/s, checked.

    Parameters
    ----------
    value
        A pair of real numbers (booleans are refused).
    name
        The field or option as the user wrote it (``realisation.band``, ``--band``).

    Raises
    ------
    InputError
        Unless ``MIN_BAND_EDGE <= low < high <= MAX_BAND_EDGE`` and
        ``log10(high / low) <= MAX_BAND_DECADES``; the message names ``name`` and the fix.
    """
    try:
        if isinstance(value, str | bytes) or len(value) != 2 or any(  # type: ignore[arg-type]
                isinstance(v, bool) for v in value):  # type: ignore[union-attr]
            raise TypeError
        lo, hi = (float(v) for v in value)  # type: ignore[union-attr]
    except (TypeError, ValueError, OverflowError):
        raise InputError(f"`{name}` must be [low, high] in rad/s with 0 < low < high; got "
                         f"{value!r}") from None
    if not (np.isfinite(lo) and np.isfinite(hi) and 0 < lo < hi):
        raise InputError(f"`{name}` must satisfy 0 < low < high (finite rad/s); got "
                         f"{value!r}")
    if lo < MIN_BAND_EDGE or hi > MAX_BAND_EDGE:
        raise InputError(f"`{name}` = [{lo:g}, {hi:g}] rad/s must lie within "
                         f"[{MIN_BAND_EDGE:g}, {MAX_BAND_EDGE:g}] rad/s; fix: a band around "
                         "the structure's modes (or auto)")
    decades = float(np.log10(hi / lo))
    if decades > MAX_BAND_DECADES * (1 + 1e-12):  # rounding of a band of exactly 12
        raise InputError(f"`{name}` = [{lo:g}, {hi:g}] rad/s spans {decades:.3g} decades, more "
                         f"than the {MAX_BAND_DECADES:g} an Oustaloup filter resolves in "
                         "float64; fix: a narrower band around the modes that matter")
    return lo, hi
