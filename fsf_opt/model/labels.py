"""DOF and actuator labels of a ``kind = "matrices"`` structure: a list, a file or a pattern.

``dof_labels`` and ``actuator_labels`` are a list, a file with one label per line
(``{file = "labels.txt"}`` or a path string; blank lines and ``#`` comments are
skipped) or a pattern with the 1-based index ``{i}``, e.g. ``"node{i}"`` or
``"n{i:03d}"``.  A label has at most
:data:`~fsf_opt.model.limits.MAX_LABEL_LENGTH` characters and a label file at most
:data:`~fsf_opt.model.limits.MAX_LABEL_FILE_BYTES` bytes; both, and the width of a
pattern, are checked before the labels are made.
"""

from __future__ import annotations

import re
import string
from pathlib import Path
from typing import Any

from fsf_opt._errors import InputError, ProblemFileError
from fsf_opt.model.limits import (
    MAX_LABEL_FILE_BYTES,
    MAX_LABEL_LENGTH,
    check_file_size,
    resolve_path,
)

_PATTERN_HELP = "use {i} (1-based index) only, e.g. \"node{i}\" or \"n{i:03d}\""


def _field(key: str, where: str = "") -> str:
    return f"`structure.{key}`" + (f" ({where})" if where else "")


def check_label_lengths(labels: list[str] | tuple[str, ...], what: str, *,
                        error: type[InputError] = ProblemFileError) -> None:
    """Raise unless every label has at most :data:`MAX_LABEL_LENGTH` characters (``what``:
    the field as the message names it)."""
    for k, lab in enumerate(labels):
        if len(lab) > MAX_LABEL_LENGTH:
            raise error(f"{what}: label {k + 1} has {len(lab)} characters, more "
                                   f"than the {MAX_LABEL_LENGTH} fsf-opt takes "
                                   "(MAX_LABEL_LENGTH); fix: shorter labels")


def _check_pattern(spec: str, key: str) -> None:
    """A pattern: short, only ``{i}`` fields, widths and precisions within the label limit."""
    if len(spec) > MAX_LABEL_LENGTH:
        raise ProblemFileError(f"{_field(key)}: the pattern has {len(spec)} characters, more "
                               f"than the {MAX_LABEL_LENGTH} a label may have")
    try:
        parts = list(string.Formatter().parse(spec))
    except ValueError as exc:
        raise ProblemFileError(f"{_field(key)}: bad pattern {spec!r} ({exc}); fix: "
                               f"{_PATTERN_HELP}") from None
    for _, name, fmt, conv in parts:
        if name is None:
            continue
        if name != "i" or conv is not None or "{" in (fmt or ""):
            raise ProblemFileError(f"{_field(key)}: bad pattern {spec!r} (a field other than "
                                   f"{{i}} or {{i:FORMAT}}); fix: {_PATTERN_HELP}")
        if any(int(d) > MAX_LABEL_LENGTH for d in re.findall(r"\d+", fmt or "")):
            raise ProblemFileError(f"{_field(key)}: the pattern {spec!r} asks for labels wider "
                                   f"than the {MAX_LABEL_LENGTH} characters a label may have "
                                   "(MAX_LABEL_LENGTH); fix: a smaller width")


def _from_pattern(spec: str, key: str, count: int | None) -> list[str]:
    if count is None:
        raise ProblemFileError(f"{_field(key)}: a pattern needs the matrices to count from")
    _check_pattern(spec, key)
    try:
        return [spec.format(i=i + 1) for i in range(count)]
    except (KeyError, IndexError, ValueError, TypeError) as exc:
        raise ProblemFileError(f"{_field(key)}: bad pattern {spec!r} ({exc}); fix: "
                               f"{_PATTERN_HELP}") from None


def _from_file(spec: str | dict, key: str, base_dir: Path) -> tuple[list[str], str]:
    if isinstance(spec, dict) and set(spec) != {"file"}:
        raise ProblemFileError(f"{_field(key)} must be a list, {{file = \"labels.txt\"}} or "
                               f"a pattern such as \"w{{i}}\"; got the keys {sorted(spec)}")
    where = spec if isinstance(spec, str) else str(spec["file"])
    p = resolve_path(where, _field(key), base_dir)
    check_file_size(p, MAX_LABEL_FILE_BYTES, _field(key, where))
    try:
        text = p.read_text(encoding="utf-8")
    except PermissionError:
        raise ProblemFileError(f"{_field(key, where)}: permission denied reading {p}; fix: "
                               "make the file readable (chmod a+r)") from None
    except UnicodeDecodeError:
        raise ProblemFileError(f"{_field(key, where)}: not a UTF-8 text file; fix: one label "
                               "per line") from None
    except OSError as exc:
        raise ProblemFileError(f"{_field(key, where)}: cannot read {p} "
                               f"({exc.strerror or exc})") from None
    labels = [ln.strip() for ln in text.splitlines()]
    return [ln for ln in labels if ln and not ln.startswith("#")], where


def read_labels(spec: Any, key: str, base_dir: str | Path, count: int | None) -> list[str]:
    """Labels from a list, a file (one per line) or a ``{i}`` pattern (1-based).

    Parameters
    ----------
    spec
        The TOML value: list, ``{file = "..."}``, a path string, or a pattern string
        containing ``{i``.
    key
        ``"dof_labels"`` or ``"actuator_labels"`` (for messages).
    base_dir
        Directory of the problem file.
    count
        The number of labels required (DOFs or actuators), if known.

    Raises
    ------
    ProblemFileError
        A bad pattern, a missing, non-regular, oversized or non-UTF-8 file, a label
        longer than :data:`MAX_LABEL_LENGTH`, or not ``count`` labels.
    """
    where = ""
    if isinstance(spec, list):
        labels = [str(x) for x in spec]
    elif isinstance(spec, str) and "{i" in spec:
        labels = _from_pattern(spec, key, count)
    elif isinstance(spec, str | dict):
        labels, where = _from_file(spec, key, Path(base_dir))
    else:
        raise ProblemFileError(f"{_field(key)} must be a list, {{file = \"labels.txt\"}} or a "
                               f"pattern such as \"w{{i}}\"; got {spec!r}")
    if count is not None and len(labels) != count:
        what = "DOFs" if key == "dof_labels" else "actuators (columns of `D`)"
        raise ProblemFileError(f"{_field(key, where)} has {len(labels)} labels but the model has "
                               f"{count} {what}; fix: give exactly one label per line/entry")
    check_label_lengths(labels, _field(key, where))
    return labels
