"""The declared size of a matrix file, read from its header before its entries.

:func:`declared_shape` reads only the header of a Matrix Market, Harwell-Boeing, MATLAB
``.mat`` or NumPy ``.npy``/``.npz`` file; :func:`check_declared` checks it against
:data:`~fsf_opt.model.limits.MAX_DOFS` and against the DOF count of ``M`` (when known)
before a byte of the entries is read or a matrix allocated.  A Matrix Market or
Harwell-Boeing ``pattern`` file (positions without values) is refused here too: read as
numbers it would be a matrix of ones.
"""

from __future__ import annotations

import bz2
import gzip
import io
import math
import zipfile
from pathlib import Path
from typing import IO

from fsf_opt._errors import ProblemFileError
from fsf_opt.model.limits import MAX_BYTES_PER_ENTRY, MAX_DOFS, MAX_HEADER_BYTES, check_dofs

#: Keys of a ``scipy.sparse.save_npz`` archive.
SPARSE_NPZ_KEYS = {"format", "shape", "data", "indices", "indptr"}
_PATTERN = ("a `pattern` file holds the positions of the entries but not their values; "
            "fix: write the matrix with its values (Matrix Market field `real`, "
            "Harwell-Boeing type RSA or RUA)")


def pick(keys: list[str], var: str, explicit: bool, what: str) -> str:
    """The variable ``var`` of a ``.mat`` or ``.npz`` file, or its only variable."""
    if var in keys:
        return var
    if not explicit and len(keys) == 1:
        return keys[0]
    held = ", ".join(keys) or "nothing"
    raise ProblemFileError(f"unknown variable {var!r} in the {what} (it holds: {held}); fix: "
                           "{file = \"...\", variable = \"NAME\"}")


def _mm_shape(p: Path, var: str, explicit: bool) -> tuple[int, ...]:
    import scipy.io

    rows, cols, entries, _, field, _ = scipy.io.mminfo(p)
    if field == "pattern":
        raise ProblemFileError(_PATTERN)
    if entries > rows * cols:
        raise ProblemFileError(f"the header declares {entries} entries in a {rows} x {cols} "
                               "matrix")
    return rows, cols


def hb_shape(p: Path, var: str, explicit: bool) -> tuple[int, ...]:
    with open(p, encoding="ascii", errors="replace") as f:
        lines = [f.readline(256) for _ in range(3)]
    if len(lines[2]) < 3:
        raise ProblemFileError("not a valid Harwell-Boeing file (header shorter than 4 lines)")
    if lines[2][0].upper() == "P":
        raise ProblemFileError(f"Harwell-Boeing type {lines[2][:3].upper()}: {_PATTERN}")
    try:
        rows, cols, entries = (int(x) for x in lines[2][3:].split()[:3])
    except ValueError:
        raise ProblemFileError("not a valid Harwell-Boeing file (the third header line must "
                               "give the type and the numbers of rows, columns and "
                               "entries)") from None
    if min(rows, cols, entries) < 0 or entries > rows * cols:
        raise ProblemFileError(f"the header declares {entries} entries in a {rows} x {cols} "
                               "matrix")
    return rows, cols


def _mat_shape(p: Path, var: str, explicit: bool) -> tuple[int, ...]:
    import scipy.io

    try:
        info = {name: shape for name, shape, _ in scipy.io.whosmat(p)}
    except NotImplementedError:
        raise ProblemFileError("MATLAB v7.3 (HDF5) files are not supported; fix: save with "
                               "save(..., '-v7')") from None
    return tuple(info[pick([k for k in info if not k.startswith("__")], var, explicit,
                           ".mat file")])


def npy_header(f: IO[bytes]) -> tuple[int, ...]:
    """The shape in the header of an open ``.npy`` stream (the data are not read)."""
    from numpy.lib import format as npf

    version = npf.read_magic(f)
    read = npf.read_array_header_1_0 if version == (1, 0) else npf.read_array_header_2_0
    return tuple(int(d) for d in read(f)[0])


def _npy_shape(p: Path, var: str, explicit: bool) -> tuple[int, ...]:
    with open(p, "rb") as f:
        return npy_header(f)


def _member_shape(z: zipfile.ZipFile, key: str) -> tuple[int, ...]:
    name = key + ".npy" if key + ".npy" in z.namelist() else key
    with z.open(name) as f:
        return npy_header(f)


def _npz_shape(p: Path, var: str, explicit: bool) -> tuple[int, ...]:
    with zipfile.ZipFile(p) as z:
        keys = [n[:-4] if n.endswith(".npy") else n for n in z.namelist()]
        if SPARSE_NPZ_KEYS <= set(keys) and var not in keys:
            if math.prod(_member_shape(z, "shape")) != 2:
                raise ProblemFileError("the `shape` of a sparse .npz archive must hold two "
                                       "numbers")
            from numpy.lib import format as npf

            with z.open("shape.npy" if "shape.npy" in z.namelist() else "shape") as f:
                shape = tuple(int(d) for d in npf.read_array(f, allow_pickle=False))
            _check_sparse_members(z, keys, shape)
            return shape
        return _member_shape(z, pick(keys, var, explicit, ".npz archive"))


def _check_sparse_members(z: zipfile.ZipFile, keys: list[str], shape: tuple[int, ...]) -> None:
    """The index and value arrays of a sparse archive hold at most one entry per position."""
    if len(shape) != 2 or min(shape) < 0 or max(shape) > MAX_DOFS:
        return  # check_declared names the shape
    most = shape[0] * shape[1] + shape[0] + shape[1] + 1
    for key in set(keys) - {"format", "shape"}:
        size = math.prod(_member_shape(z, key))
        if size > most:
            raise ProblemFileError(f"the sparse archive's `{key}` declares {size} numbers for a "
                                   f"{shape[0]} x {shape[1]} matrix")


class _Counted(io.RawIOBase):
    """A binary stream that refuses to deliver more than ``limit`` bytes."""

    def __init__(self, raw: IO[bytes], limit: int, name: str) -> None:
        self.raw, self.left, self.name = raw, limit, name

    def readable(self) -> bool:
        return True

    def readinto(self, buf) -> int:  # noqa: ANN001 - a writable buffer
        n = self.raw.readinto(buf)
        self.left -= n or 0
        if self.left < 0:
            raise ProblemFileError(f"the file holds more than the {MAX_BYTES_PER_ENTRY} bytes "
                                   "per declared entry fsf-opt reads (MAX_BYTES_PER_ENTRY); "
                                   "fix: check that the header's entry count is right")
        return n

    def close(self) -> None:
        self.raw.close()
        super().close()


def text_limit(entries: int) -> int:
    """Most bytes a text matrix file declaring ``entries`` entries may hold."""
    return MAX_HEADER_BYTES + MAX_BYTES_PER_ENTRY * max(int(entries), 0)


def open_counted(p: Path, limit: int) -> IO[bytes]:
    """``p`` opened for reading (``.gz`` and ``.bz2`` decompressed), refusing to deliver
    more than ``limit`` bytes."""
    low = p.name.lower()
    opener = gzip.open if low.endswith(".gz") else bz2.open if low.endswith(".bz2") else open
    return io.BufferedReader(_Counted(opener(p, "rb"), limit, p.name))


#: Header readers by format: ``(path, variable, explicit) -> declared shape``.
HEADERS = {"mm": _mm_shape, "hb": hb_shape, "mat": _mat_shape, "npz": _npz_shape,
           "npy": _npy_shape}


def declared_shape(fmt: str, p: Path, var: str, explicit: bool) -> tuple[int, ...]:
    """The shape a file of format ``fmt`` declares in its header (entries unread)."""
    return HEADERS[fmt](p, var, explicit)


def check_declared(shape: tuple[int, ...], key: str, label: str, n_dof: int | None) -> None:
    """Raise unless a declared ``shape`` is within :data:`MAX_DOFS` and, with ``n_dof`` (the
    DOFs of ``M``) known, fits field ``key`` (``label``: the field as messages name it)."""
    dims = " x ".join(str(d) for d in shape) or "scalar"
    for d in shape:
        check_dofs(d, f"{label} declares a {dims} matrix")
    if len(shape) > 2 and math.prod(shape[2:]) > 1:
        raise ProblemFileError(f"{label} must be a 2-D matrix; got shape {shape}")
    if n_dof is None or not shape:
        return
    if key == "D":
        if shape[0] != n_dof:
            hint = "; fix: transpose it" if len(shape) > 1 and shape[1] == n_dof else ""
            raise ProblemFileError(f"{label} must have one row per DOF, shape ({n_dof}, m >= 1)"
                                   f"; got {shape}{hint}")
    elif tuple(shape[:2]) != (n_dof, n_dof):
        raise ProblemFileError(f"{label} must be {n_dof}x{n_dof} like `M`; got shape {shape}")
