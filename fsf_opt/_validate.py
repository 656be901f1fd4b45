"""Validation helpers used at the public boundaries (never ``assert``)."""

from __future__ import annotations

import numpy as np

from ._errors import InputError


def as_matrix(value: object, name: str, *, shape: tuple[int, int] | None = None,
              dtype: type = np.float64) -> np.ndarray:
    """Return ``value`` as a finite 2-D float64 array, or raise :class:`InputError`."""
    try:
        arr = np.array(value, dtype=dtype)
    except (TypeError, ValueError):
        raise InputError(f"`{name}` must be a numeric matrix; got {type(value).__name__}") from None
    if arr.ndim != 2:
        raise InputError(f"`{name}` must be a 2-D matrix; got {arr.ndim} dimension(s)")
    if shape is not None and arr.shape != shape:
        raise InputError(f"`{name}` has the wrong shape; expected {shape} but found {arr.shape}")
    if not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))[0]
        raise InputError(f"`{name}` must be finite; entry {tuple(int(i) for i in bad)} is "
                         f"{arr[tuple(bad)]}")
    return arr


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
