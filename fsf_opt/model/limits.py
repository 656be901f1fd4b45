"""Size limits of the inputs a problem file can declare, checked before anything is allocated.

Every limit below is checked where the size is first known -- the header of a matrix
file, the ``elements`` or ``count`` of a builder, a label pattern, a file's size on disk
-- so that a file declaring a huge model is refused in milliseconds with a one-line
message that names the field and the limit, instead of running out of memory later.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path
from typing import Any

import numpy as np

from fsf_opt._errors import InputError, ProblemFileError

#: Most DOFs (rows of ``M``) of a structure, and most columns of ``D``.  The model is
#: held dense: loading the 2040-DOF ``frame`` peaks at about 0.5 GB (about 100 bytes per
#: ``N^2``: ``M``, ``K``, ``C``, ``Q`` of size ``2N`` and an eigen-decomposition), so
#: 5000 DOFs need about 2.6 GB to load and a 10000-state CARE to design.
MAX_DOFS = 5000
#: Largest magnitude of a matrix entry (``M``, ``K``, ``D``, ``C``, ``K_V``): the product
#: of two entries summed over ``MAX_DOFS`` terms, ``5000 * 1e300``, stays below the
#: float64 maximum ``1.8e308``, so forming ``M^-1 K``, ``Q`` or a mode shape cannot
#: overflow to ``inf``.
MAX_ENTRY = 1e150
#: Longest DOF or actuator label, in characters (the shipped labels have at most 12).
MAX_LABEL_LENGTH = 200
#: Largest label file (one label a line): ``MAX_DOFS`` labels of ``MAX_LABEL_LENGTH``
#: characters are 1 MB; comments are allowed, so eight times that.
MAX_LABEL_FILE_BYTES = 8 * 2**20
#: Largest problem (TOML) file: the shipped ones have about 2 kB; an inline 500-DOF
#: matrix is about 5 MB.
MAX_PROBLEM_FILE_BYTES = 16 * 2**20
#: Most bytes a text matrix file (Matrix Market, Harwell-Boeing) may hold per entry its
#: header declares (a line ``5000 5000 -1.2345678901234567e+123`` has 36), plus
#: :data:`MAX_HEADER_BYTES` for its header and comments; read through a counting stream,
#: so a compressed file is held to the same bound after decompression.
MAX_BYTES_PER_ENTRY = 128
#: Most bytes of the header and comments of a text matrix file.
MAX_HEADER_BYTES = 2**20
#: Most matrix entries an ``[uncertainty]`` box may hold (every parameter stores dense
#: ``N x N`` derivative matrices): 5e7 float64 numbers, 400 MB.
MAX_BOX_ENTRIES = 50_000_000


def check_dofs(count: int, what: str, *, error: type[InputError] = ProblemFileError) -> None:
    """Raise unless ``count`` (a number of DOFs or actuators) is at most :data:`MAX_DOFS`.

    ``what`` names the field and what it counts, e.g. ``"`structure.M` (M.mtx) declares
    1000000 rows"``; the message adds the limit and the fix.
    """
    if count > MAX_DOFS:
        raise error(f"{what}, more than the {MAX_DOFS} DOFs fsf-opt takes "
                               f"(MAX_DOFS); fix: reduce the model (e.g. a Guyan or modal "
                               "reduction, or fewer elements)")


def check_entries(A: Any, what: str, *, error: type[InputError] = ProblemFileError) -> None:
    """Raise unless every entry of ``A`` (dense or ``scipy.sparse``) has ``|a| <=``
    :data:`MAX_ENTRY` (``what``: the field, e.g. ``"`structure.K`"``); the message names
    the first offending entry."""
    import scipy.sparse as sp

    vals = A.data if sp.issparse(A) else np.asarray(A)
    if vals.size == 0 or not float(np.max(np.abs(vals))) > MAX_ENTRY:
        return
    if sp.issparse(A):
        coo = sp.coo_array(A)
        k = int(np.flatnonzero(np.abs(coo.data) > MAX_ENTRY)[0])
        i, j, v = int(coo.row[k]), int(coo.col[k]), float(coo.data[k])
    else:
        i, j = (int(x) for x in np.argwhere(np.abs(vals) > MAX_ENTRY)[0])
        v = float(vals[i, j])
    raise error(f"{what} has the entry {v:.6g} at row {i + 1}, column {j + 1}, "
                           f"beyond the {MAX_ENTRY:g} fsf-opt takes (MAX_ENTRY); fix: change "
                           "the units (e.g. kN/mm instead of N/m)")


def check_file_size(path: Path, limit: int, what: str) -> None:
    """Raise unless ``path`` is a regular file of at most ``limit`` bytes (``what``: the
    field or file as the message names it)."""
    try:
        st = os.stat(path)
    except OSError as exc:
        raise ProblemFileError(f"{what}: cannot read {path} ({exc.strerror or exc})") from None
    if not stat.S_ISREG(st.st_mode):
        raise ProblemFileError(f"{what}: {path} is not a regular file (a FIFO, device or "
                               "directory); fix: give a path to a file")
    if st.st_size > limit:
        raise ProblemFileError(f"{what}: {path} has {st.st_size} bytes, more than the "
                               f"{limit} bytes fsf-opt reads; fix: check the file")



def resolve_path(name: str, what: str, base: Path) -> Path:
    """``name`` (relative to ``base``, the problem file's folder) as an existing regular
    file; ``what`` names the field in messages.  A FIFO or device is refused before it is
    opened (reading one would block or never end)."""
    p = Path(name).expanduser()
    p = p if p.is_absolute() else base / p
    if not p.exists():
        raise ProblemFileError(f"{what}: file {name!r} not found (looked for {p}); fix: "
                               "give a path relative to the problem file's directory")
    if not p.is_file():
        raise ProblemFileError(f"{what}: {name!r} is not a regular file ({p}: a FIFO, device "
                               "or directory); fix: give a path to a file")
    return p
