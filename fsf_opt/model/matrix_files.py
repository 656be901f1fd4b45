"""Matrices and labels of a ``kind = "matrices"`` structure read from files.

In a problem file each of ``M``, ``K``, ``D``, ``C`` and ``K_V`` is either an inline
matrix (a list of rows) or a file, given as a path string or as a table::

    M = "frame/M.mtx"                              # path relative to the problem file
    K = {file = "model.mat", variable = "Kg"}      # a variable of a .mat or .npz file

Formats, chosen by the extension: Matrix Market ``.mtx``, ``.mm`` (also ``.gz``,
``.bz2``; ``symmetric`` storage expanded), Harwell-Boeing ``.rb``, ``.hb``, ``.rua``,
``.rsa`` (assembled real; ``RSA`` stores one triangle and is expanded), MATLAB
``.mat`` up to v7, NumPy ``.npz`` (also ``scipy.sparse.save_npz``) and ``.npy``.
The ``variable`` of a ``.mat`` or ``.npz`` file defaults to the field name
(``"M"``, ``"K_V"``, ...), or to the only variable the file holds.

``dof_labels`` and ``actuator_labels`` are a list, a file or a ``{i}`` pattern
(:mod:`fsf_opt.model.labels`).

Before a file's entries are read its header is checked
(:mod:`fsf_opt.model.matrix_headers`): every declared dimension at most
:data:`~fsf_opt.model.limits.MAX_DOFS`, the shape agreeing with ``M``'s DOFs, no
``pattern`` file; after reading, no duplicate coordinate entries (they would be summed
silently) and every entry within :data:`~fsf_opt.model.limits.MAX_ENTRY`.

Files are read sparse (CSR) and validated with sparse operations (shapes,
finite entries, symmetry ``max|A - A^T|``, positive definiteness of ``M`` from a
symmetric sparse ``LDL^T`` factorisation); the matrices are handed to
:class:`~fsf_opt.model.structure.Structure` dense.  Every failure is a one-line
:class:`~fsf_opt._errors.ProblemFileError` naming the field and the fix.
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any

import numpy as np
import scipy.sparse as sp

from fsf_opt._errors import ProblemFileError
from fsf_opt.model.labels import read_labels
from fsf_opt.model.limits import check_entries, check_file_size, resolve_path
from fsf_opt.model.matrix_headers import (
    SPARSE_NPZ_KEYS,
    check_declared,
    declared_shape,
    hb_shape,
    open_counted,
    pick,
    text_limit,
)

MATRIX_FIELDS = ("M", "K", "D", "C", "K_V")
LABEL_FIELDS = ("dof_labels", "actuator_labels")
SYMMETRIC_FIELDS = ("M", "K", "C", "K_V")
SYMMETRY_RTOL = 1e-10
FORMATS = {".mtx": "mm", ".mm": "mm", ".mtx.gz": "mm", ".mm.gz": "mm", ".mtx.bz2": "mm",
           ".mm.bz2": "mm", ".rb": "hb", ".hb": "hb", ".rua": "hb", ".rsa": "hb",
           ".mat": "mat", ".npz": "npz", ".npy": "npy"}
__all__ = ["check_model", "check_symmetric", "count_nonpositive_eigenvalues", "read_labels",
           "read_matrix", "resolve_structure_files", "uses_files"]


def uses_files(sec: dict) -> bool:
    """Whether a ``[structure]`` table names any file (or a label pattern)."""
    return any(isinstance(sec.get(k), str | dict) for k in MATRIX_FIELDS + LABEL_FIELDS)


def resolve_structure_files(sec: dict, base_dir: str | Path) -> dict:
    """Replace the file-valued fields of a ``kind = "matrices"`` table by their content.

    Parameters
    ----------
    sec
        The ``[structure]`` table as parsed from TOML.
    base_dir
        Directory that relative paths are resolved against (the problem file's).

    Returns
    -------
    dict
        ``sec`` itself if it names no file (or is of another kind); otherwise a copy
        with ``M``, ``K``, ``D``, ``C``, ``K_V`` as validated dense float arrays and
        the labels as lists of strings.

    Raises
    ------
    ProblemFileError
        A missing, unreadable or malformed file, an unknown extension or variable,
        or a matrix of the wrong shape, with NaN/Inf entries, non-symmetric, or
        (``M``) not positive definite.
    """
    if sec.get("kind", "matrices") != "matrices" or not uses_files(sec):
        return sec
    base = Path(base_dir)
    mats: dict[str, Any] = {}
    where: dict[str, str] = {}
    for key in MATRIX_FIELDS:  # M first: its DOFs are checked against the others' headers
        if key in sec:
            mats[key], where[key] = read_matrix(sec[key], key, base, n_dof=_dofs(mats.get("M")))
    check_model(mats, where)
    out = dict(sec)
    for key, A in mats.items():
        out[key] = A.toarray() if sp.issparse(A) else np.asarray(A, dtype=float)
    sizes = {"dof_labels": mats["M"].shape[0] if "M" in mats else None,
             "actuator_labels": mats["D"].shape[1] if "D" in mats else None}
    for key in LABEL_FIELDS:
        if key in sec:
            out[key] = read_labels(sec[key], key, base, sizes[key])
    return out


def _dofs(M: Any) -> int | None:
    """The DOFs of a square non-empty ``M`` (``None`` otherwise: :func:`check_model` names
    what is wrong with it)."""
    if M is None or M.ndim != 2 or M.shape[0] != M.shape[1] or M.shape[0] == 0:
        return None
    return M.shape[0]


def _field(key: str, where: str = "") -> str:
    return f"`structure.{key}`" + (f" ({where})" if where and where != "inline" else "")


def _file_spec(spec: Any, key: str) -> tuple[str, str | None]:
    """``(file, variable)`` from a path string or a ``{file, variable}`` table."""
    if isinstance(spec, str):
        return spec, None
    extra = set(spec) - {"file", "variable"}
    if extra or not isinstance(spec.get("file"), str):
        raise ProblemFileError(f"{_field(key)} must be a matrix, a path or {{file = \"...\", "
                               f"variable = \"...\"}}; got the table keys {sorted(spec)}")
    var = spec.get("variable")
    if var is not None and not isinstance(var, str):
        raise ProblemFileError(f"{_field(key)}: `variable` must be a string; got {var!r}")
    return spec["file"], var


def _format(p: Path, key: str) -> str:
    low = p.name.lower()
    for suffix in sorted(FORMATS, key=len, reverse=True):
        if low.endswith(suffix):
            return FORMATS[suffix]
    raise ProblemFileError(f"{_field(key)}: unknown file type {p.name!r}; fix: use one of "
                           f"{', '.join(FORMATS)}")


def read_matrix(spec: Any, key: str, base_dir: str | Path, *,
                n_dof: int | None = None) -> tuple[Any, str]:
    """Read one matrix field: inline rows, a path or ``{file, variable}``.

    A file's declared shape is checked from its header before its entries are read
    (:func:`~fsf_opt.model.matrix_headers.check_declared`, against ``n_dof`` if given).

    Returns
    -------
    A, where
        A float ``numpy.ndarray`` or ``scipy.sparse`` CSR array, and a description
        of its source for messages (``"inline"`` or the file name).
    """
    if spec == "calibrate":
        raise ProblemFileError(f"{_field(key)} = \"calibrate\": only fields of kind \"chain\" "
                               "and \"beam\" can be calibrated")
    if not isinstance(spec, str | dict):
        try:
            A = np.array(spec, dtype=float)
        except (TypeError, ValueError, OverflowError):
            raise ProblemFileError(f"{_field(key)} must be a matrix of numbers (list of rows), "
                                   "a file path or {file = \"...\", variable = \"...\"}") from None
        check_declared(A.shape, key, _field(key), n_dof)
        return _as_2d(A, key, "inline"), "inline"
    name, var = _file_spec(spec, key)
    p = resolve_path(name, _field(key), Path(base_dir))
    fmt = _format(p, key)
    if var is not None and fmt not in ("mat", "npz"):
        raise ProblemFileError(f"{_field(key, name)}: `variable` applies to .mat and .npz files "
                               "only; fix: drop it")
    try:
        check_declared(declared_shape(fmt, p, var or key, var is not None), key,
                       _field(key, name), n_dof)
        A = _READERS[fmt](p, var or key, var is not None)
        if sp.issparse(A):
            _check_duplicates(A)
    except ProblemFileError as exc:
        msg = str(exc)
        raise ProblemFileError(msg if msg.startswith(_field(key, name))
                               else f"{_field(key, name)}: {msg}") from None
    except PermissionError:
        raise ProblemFileError(f"{_field(key, name)}: permission denied reading {p}; fix: make "
                               "the file readable (chmod a+r)") from None
    except OSError as exc:
        raise ProblemFileError(f"{_field(key, name)}: cannot read {p} ({exc.strerror or exc})") \
            from None
    except Exception as exc:  # noqa: BLE001 - third-party readers raise anything on bad input
        msg = " ".join(str(exc).split())[:160]
        raise ProblemFileError(f"{_field(key, name)}: not a valid {_FORMAT_NAMES[fmt]} file "
                               f"({type(exc).__name__}: {msg}); fix: check the file or its "
                               "extension") from None
    return _as_2d(A, key, name), name


def _check_duplicates(A: Any) -> None:
    """Refuse a sparse matrix that stores a position twice (converting it would sum the
    entries without a word)."""
    coo = A.tocoo() if hasattr(A, "tocoo") else sp.coo_array(A)
    if coo.nnz < 2:
        return
    keys = np.asarray(coo.row, dtype=np.int64) * A.shape[1] + np.asarray(coo.col, np.int64)
    order = np.argsort(keys, kind="stable")
    same = np.flatnonzero(np.diff(keys[order]) == 0)
    if same.size:
        k = order[same[0]]
        i, j = int(coo.row[k]) + 1, int(coo.col[k]) + 1
        raise ProblemFileError(f"the entry at (row {i}, column {j}) is given twice (it would "
                               "be summed); fix: store each position once (in a symmetric "
                               "file, one triangle only)")


def _as_2d(A: Any, key: str, where: str) -> Any:
    if sp.issparse(A):
        if np.iscomplexobj(A.data):
            raise ProblemFileError(f"{_field(key, where)} must be real; got complex entries")
        return sp.csr_array(A, dtype=float)
    A = np.asarray(A)
    if A.dtype == object or np.iscomplexobj(A) or not np.issubdtype(A.dtype, np.number):
        raise ProblemFileError(f"{_field(key, where)} must be a real numeric matrix; got dtype "
                               f"{A.dtype}")
    if key == "D" and A.ndim == 1:
        A = A.reshape(-1, 1)
    if A.ndim != 2:
        raise ProblemFileError(f"{_field(key, where)} must be a 2-D matrix; got {A.ndim} "
                               "dimension(s)")
    return A.astype(float)


def _read_mm(p: Path, var: str, explicit: bool) -> Any:
    import scipy.io

    entries = scipy.io.mminfo(p)[2]
    with open_counted(p, text_limit(entries)) as f:
        return scipy.io.mmread(f)


def _read_hb(p: Path, var: str, explicit: bool) -> Any:
    """Harwell-Boeing: scipy reads unsymmetric storage only; ``xSA`` files store one
    triangle, read as ``xUA`` and expanded ``A + A^T - diag(A)``."""
    import scipy.io

    rows, cols = hb_shape(p, var, explicit)
    check_file_size(p, text_limit(rows * cols + cols + 1), "the file")
    lines = p.read_text().splitlines(keepends=True)
    if len(lines) < 4 or len(lines[2]) < 3:
        raise ProblemFileError("not a valid Harwell-Boeing file (header shorter than 4 lines)")
    mxtype = lines[2][:3].upper()
    if mxtype[1] == "Z":
        raise ProblemFileError(f"Harwell-Boeing type {mxtype} is skew-symmetric; fix: store "
                               "the matrix as RUA or RSA")
    symmetric = mxtype[1] == "S"
    if symmetric:
        lines[2] = mxtype[0] + "U" + lines[2][2:]
    raw = scipy.io.hb_read(io.StringIO("".join(lines)))
    _check_duplicates(raw)  # before the conversion sums them
    A = sp.csr_array(raw)
    if symmetric:
        if sp.triu(A, 1).nnz and sp.tril(A, -1).nnz:
            raise ProblemFileError(f"Harwell-Boeing type {mxtype} must store one triangle only; "
                                   "this file has entries above and below the diagonal")
        A = sp.csr_array(A + A.T - sp.diags_array(A.diagonal()))
    return A


def _read_mat(p: Path, var: str, explicit: bool) -> Any:
    import scipy.io

    keys = [name for name, _, _ in scipy.io.whosmat(p) if not name.startswith("__")]
    name = pick(keys, var, explicit, ".mat file")
    return scipy.io.loadmat(p, variable_names=[name])[name]


def _read_npz(p: Path, var: str, explicit: bool) -> Any:
    with np.load(p, allow_pickle=False) as z:
        keys = list(z.files)
        if SPARSE_NPZ_KEYS <= set(keys) and var not in keys:
            return sp.load_npz(p)
        return z[pick(keys, var, explicit, ".npz archive")]


def _read_npy(p: Path, var: str, explicit: bool) -> Any:
    return np.load(p, allow_pickle=False)


_READERS = {"mm": _read_mm, "hb": _read_hb, "mat": _read_mat, "npz": _read_npz,
            "npy": _read_npy}
_FORMAT_NAMES = {"mm": "Matrix Market", "hb": "Harwell-Boeing", "mat": "MATLAB .mat",
                 "npz": "NumPy .npz", "npy": "NumPy .npy"}


def _absmax(A: Any) -> float:
    if sp.issparse(A):
        return float(abs(A).max()) if A.nnz else 0.0
    return float(np.max(np.abs(A))) if A.size else 0.0


def _check_finite(A: Any, key: str, where: str) -> None:
    vals = A.data if sp.issparse(A) else A
    if np.all(np.isfinite(vals)):
        return
    if sp.issparse(A):
        coo = sp.coo_array(A)
        k = int(np.flatnonzero(~np.isfinite(coo.data))[0])
        i, j, v = int(coo.row[k]), int(coo.col[k]), coo.data[k]
    else:
        i, j = (int(x) for x in np.argwhere(~np.isfinite(A))[0])
        v = A[i, j]
    raise ProblemFileError(f"{_field(key, where)} has the non-finite entry {v} at row {i + 1}, "
                           f"column {j + 1}; fix: every entry must be a finite number")


def check_symmetric(A: Any, key: str, where: str = "", rtol: float = SYMMETRY_RTOL) -> None:
    """Raise unless ``max|A - A^T| <= rtol * max(1, max|A|)`` (sparse-aware)."""
    asym = _absmax(A - A.T) / max(1.0, _absmax(A))
    if asym > rtol:
        raise ProblemFileError(f"{_field(key, where)} must be symmetric (relative asymmetry "
                               f"{asym:.1e}); fix: store both triangles consistently, or one "
                               "triangle with a symmetric header (Matrix Market `symmetric`, "
                               "Harwell-Boeing RSA)")


def count_nonpositive_eigenvalues(A: Any) -> int:
    """Number of eigenvalues ``<= 0`` of the symmetric matrix ``A`` (inertia).

    A sparse symmetric ``LDL^T`` (SuperLU with diagonal pivoting and a symmetric
    ordering) gives the inertia by Sylvester's law in milliseconds for thousands of
    DOFs; if SuperLU has to leave the diagonal, dense ``eigvalsh`` decides.
    """
    from scipy.sparse.linalg import splu

    try:
        lu = splu(sp.csc_array(A), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                  options={"SymmetricMode": True})
    except RuntimeError:  # exactly singular: at least one zero eigenvalue
        return 1
    if np.array_equal(lu.perm_r, lu.perm_c):
        piv = lu.U.diagonal()
        return int(np.sum(piv <= 1e-13 * max(float(np.max(np.abs(piv))), 1e-300)))
    eig = np.linalg.eigvalsh(A.toarray() if sp.issparse(A) else np.asarray(A))
    return int(np.sum(eig <= 1e-12 * max(float(np.max(np.abs(eig))), 1e-300)))


def check_model(mats: dict[str, Any], where: dict[str, str]) -> None:
    """Shapes, finiteness, symmetry of ``M``, ``K``, ``C``, ``K_V`` and ``M > 0``.

    Parameters
    ----------
    mats
        Field name -> matrix (dense or sparse); ``M``, ``K`` and ``D`` required.
    where
        Field name -> source description used in messages.
    """
    for key in ("M", "K", "D"):
        if key not in mats:
            raise ProblemFileError(f"missing field `structure.{key}`")
    for key, A in mats.items():
        _check_finite(A, key, where[key])
        check_entries(A, _field(key, where[key]))
    n, n2 = mats["M"].shape
    if n != n2 or n == 0:
        raise ProblemFileError(f"{_field('M', where['M'])} must be square with at least one DOF; "
                               f"got shape {mats['M'].shape}")
    for key in ("K", "C", "K_V"):
        if key in mats and mats[key].shape != (n, n):
            raise ProblemFileError(f"{_field(key, where[key])} must be {n}x{n} like `M`; got "
                                   f"shape {mats[key].shape}")
    D = mats["D"]
    if D.shape[0] != n or D.shape[1] < 1:
        hint = "; fix: transpose it" if D.shape[1] == n else ""
        raise ProblemFileError(f"{_field('D', where['D'])} must have one row per DOF, shape "
                               f"({n}, m >= 1); got {D.shape}{hint}")
    for key in SYMMETRIC_FIELDS:
        if key in mats:
            check_symmetric(mats[key], key, where[key])
    bad = count_nonpositive_eigenvalues(mats["M"])
    if bad:
        raise ProblemFileError(f"{_field('M', where['M'])} must be positive definite; {bad} of "
                               f"its {n} eigenvalues are <= 0; fix: check the mass matrix "
                               "(units, missing rotary inertia, constrained DOFs left in)")
