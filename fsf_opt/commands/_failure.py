"""The CLI's last line of defence: an error no command turned into a message.

:func:`report` prints one line for an exception that reached the CLI and returns the
exit status: ``2`` when it was raised while reading the user's input (a problem or
matrix file, a design file) or when memory ran out, ``1`` for an internal failure, with a
hint to rerun with ``--debug`` (with which the CLI prints the full traceback first) and
report it.
"""

from __future__ import annotations

import argparse
import sys
import traceback
from types import TracebackType

__all__ = ["report"]

#: Exceptions that a malformed input provokes (oversized numbers, wrong types, text
#: that is not text, nesting or sizes beyond the interpreter's limits).
_BAD_INPUT = (ValueError, TypeError, OverflowError, RecursionError, MemoryError, UnicodeError,
              KeyError, IndexError)
#: The modules that read the user's input: ``{module: (kind of input, functions)}``, with
#: ``None`` for every function of a module that only reads.
_READERS = {"fsf_opt.model": ("problem", None), "problems": ("problem", None),
            "tomllib": ("problem", None), "tomli": ("problem", None),
            "fsf_opt.fractional.design": ("design", ("read", "from_dict", "__post_init__")),
            "fsf_opt._io": ("design", ("read_json", "read_design", "read_bytes")),
            "json": ("design", None)}
#: Longest message printed (an exception may carry a whole array).
_MAX_CHARS = 300


def report(exc: BaseException, args: argparse.Namespace | None) -> int:
    """Print the one-line message of ``exc`` and return the exit status (2: bad input,
    1: internal failure); ``args`` are the parsed arguments (naming the input files)."""
    what = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
    kind = _reader(exc.__traceback__)
    if isinstance(exc, _BAD_INPUT) and kind:
        where = _input_file(args, kind)
        _print(f"cannot read {where!r}: {what}" if where else f"bad input: {what}")
        return 2
    if isinstance(exc, MemoryError):  # a model or an input too large for this machine
        _print(f"out of memory ({what}): the input is too large for this machine")
        return 2
    _print(f"{what} (internal error; rerun with --debug for the traceback and report it)")
    return 1


def _print(message: str) -> None:
    text = " ".join(message.split())
    if len(text) > _MAX_CHARS:
        text = text[:_MAX_CHARS - 3] + "..."
    print(f"fsf-opt: error: {text}", file=sys.stderr)


def _reader(tb: TracebackType | None) -> str | None:
    """``"problem"`` or ``"design"`` when the first frame below the CLI's commands reads
    that input, else ``None`` (the error arose in a computation)."""
    for frame, _ in traceback.walk_tb(tb):
        module = str(frame.f_globals.get("__name__", ""))
        if module.startswith("fsf_opt.commands") or module == "__main__":
            continue
        for prefix, (kind, functions) in _READERS.items():
            if module == prefix or module.startswith(prefix + "."):
                return kind if functions is None or frame.f_code.co_name in functions else None
        return None
    return None


def _input_file(args: argparse.Namespace | None, kind: str | None) -> str | None:
    """The file the user named for that kind of input (``None`` if not on the command
    line, e.g. the problem named inside a design file)."""
    value = getattr(args, kind or "", None)
    if kind == "problem" and value is None:
        value = getattr(args, "problems", None)  # bench PROBLEM...
    if isinstance(value, list):
        value = value[0] if len(value) == 1 else None
    return value if isinstance(value, str) and value else None
