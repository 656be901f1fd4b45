"""Shipped problem files (TOML), installed as package data."""

from __future__ import annotations

import sys
from pathlib import Path

from fsf_opt._errors import ProblemFileError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

PROBLEM_DIR = Path(__file__).resolve().parent


def shipped_problems() -> dict[str, Path]:
    """Return ``{name: path}`` of every shipped problem file, sorted by name."""
    return {p.stem: p for p in sorted(PROBLEM_DIR.glob("*.toml"))}


def problem_title(path: Path) -> str:
    """The ``title`` of a problem file (its stem if it has none), without building the
    problem: only the TOML syntax and the title's type are checked.

    Raises
    ------
    ProblemFileError
        If the file cannot be read, is not TOML, or its ``title`` is not a string.
    """
    try:
        data = tomllib.loads(path.read_bytes().decode("utf-8-sig"))
    except OSError as exc:
        raise ProblemFileError(f"cannot read problem file {str(path)!r}: "
                               f"{exc.strerror or exc}") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ProblemFileError(f"{path.name}: malformed TOML ({exc})") from None
    title = data.get("title", path.stem)
    if not isinstance(title, str):
        raise ProblemFileError(f"{path.name}: `title` must be a string; got {title!r}")
    return title
