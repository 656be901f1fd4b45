"""JSON input files (``design.json``, earlier ``bench.json`` manifests) read with limits.

:func:`read_json_file` reads only regular files (a FIFO or a device would block or never
end), opened without blocking and checked on the open descriptor, at most
:data:`MAX_JSON_BYTES` bytes, nested at most :data:`MAX_JSON_DEPTH` deep (measured without
recursion), integers of more than :data:`MAX_INT_DIGITS` digits read as floats (``inf``
beyond the double range, which the field checks then reject).
"""

from __future__ import annotations

import errno
import json
import os
import re
import stat
from pathlib import Path
from typing import Any

import numpy as np

from fsf_opt._errors import ProblemFileError

#: Largest JSON input file read (bytes); a design.json is a few kilobytes.
MAX_JSON_BYTES = 64 * 2**20
#: Deepest nesting of arrays and objects accepted in a JSON input file.
MAX_JSON_DEPTH = 64
#: Longest JSON integer (digits) read as an ``int``; longer ones are read as floats.
MAX_INT_DIGITS = 300

_JSON_STRING = re.compile(r'"[^"\\]*(?:\\.[^"\\]*)*"')
_NOT_BRACKETS = bytes(b for b in range(256) if b not in b"[]{}")
_DEPTH_CHUNK = 1 << 20



def os_reason(exc: OSError) -> str:
    """The reason an :class:`OSError` gives, in words for a one-line message."""
    if exc.errno == errno.ELOOP:
        return "it is a symlink loop"
    if exc.errno == errno.ENAMETOOLONG:
        return "a name in it is too long"
    return exc.strerror or str(exc)


def _json_int(text: str) -> int | float:
    return int(text) if len(text) <= MAX_INT_DIGITS else float(text)


def json_depth(text: str) -> int:
    """Deepest nesting of ``[`` and ``{`` in JSON ``text``, without recursion (brackets
    inside strings do not count)."""
    marks = np.frombuffer(_JSON_STRING.sub("", text).encode().translate(None, _NOT_BRACKETS),
                          dtype=np.uint8)
    depth = deepest = 0
    for i in range(0, marks.size, _DEPTH_CHUNK):
        part = marks[i:i + _DEPTH_CHUNK]
        run = depth + np.cumsum(np.where((part == ord("[")) | (part == ord("{")), 1, -1))
        deepest, depth = max(deepest, int(run.max())), int(run[-1])
    return deepest


def read_bounded(path: str | os.PathLike, what: str, limit: int | None = None) -> bytes:
    """The bytes of the regular file ``path``: opened without blocking (a FIFO opened for
    reading would wait for a writer), checked on the open descriptor, read up to ``limit``
    bytes (default :data:`MAX_JSON_BYTES`).

    Raises
    ------
    ProblemFileError
        One line naming the file and ``what`` it is: missing, unreadable, a directory,
        not a regular file, or larger than ``limit``.
    """
    limit = MAX_JSON_BYTES if limit is None else limit
    path = Path(path)
    name = f"{path}: the {what}"
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_NOCTTY | os.O_CLOEXEC)
    except FileNotFoundError:
        raise ProblemFileError(f"{name} does not exist") from None
    except OSError as exc:
        raise ProblemFileError(f"{name} cannot be read: {os_reason(exc)}") from None
    try:
        info = os.fstat(fd)
        if stat.S_ISDIR(info.st_mode):
            raise ProblemFileError(f"{name} is a directory; give the path of a JSON file")
        if not stat.S_ISREG(info.st_mode):
            raise ProblemFileError(f"{name} is not a regular file (a FIFO, device or "
                                   "socket); give the path of a JSON file")
    except BaseException:
        os.close(fd)
        raise
    too_large = f"{name} has more than {limit} bytes, the most read for it"
    with os.fdopen(fd, "rb") as fh:
        if info.st_size > limit:
            raise ProblemFileError(too_large)
        try:
            data = fh.read(limit + 1)
        except OSError as exc:
            raise ProblemFileError(f"{name} cannot be read: {os_reason(exc)}") from None
    if len(data) > limit:
        raise ProblemFileError(too_large)
    return data


def read_json_file(path: str | os.PathLike, what: str = "JSON file",
                   limit: int | None = None) -> Any:
    """Parse a JSON input file within the limits of the module docstring.

    Parameters
    ----------
    path
        The file.
    what
        How messages name it (``"design file"``).
    limit
        Most bytes read (default :data:`MAX_JSON_BYTES`).

    Returns
    -------
    Any
        The parsed value (a UTF-8 byte-order mark is allowed; ``NaN`` and ``Infinity``
        are read as floats).

    Raises
    ------
    ProblemFileError
        One line naming the file: missing, unreadable, not a regular file, too large,
        not UTF-8, malformed JSON or nested deeper than :data:`MAX_JSON_DEPTH`.
    """
    p = Path(path)
    raw = read_bounded(p, what, limit)
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise ProblemFileError(f"{p}: malformed JSON (not UTF-8 text: {exc.reason} at byte "
                         f"{exc.start})") from None
    depth = json_depth(text)
    if depth > MAX_JSON_DEPTH:
        raise ProblemFileError(f"{p}: arrays and objects nested {depth} deep; at most "
                         f"{MAX_JSON_DEPTH} levels are read")
    try:
        return json.loads(text, parse_int=_json_int)
    except json.JSONDecodeError as exc:
        raise ProblemFileError(f"{p}: malformed JSON ({exc})") from None
    except (RecursionError, ValueError) as exc:  # a depth the scan missed, an odd number
        raise ProblemFileError(f"{p}: malformed JSON ({type(exc).__name__})") from None


