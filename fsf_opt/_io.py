"""Output of fsf-opt: atomic artefact sets and the output-directory check (JSON input files
are read by :mod:`fsf_opt._json_input`).

Every command checks its output directory with :func:`check_output_dir` before it
computes anything, renders its artefacts to bytes, and writes them with
:func:`write_artefacts`: each file goes to a temporary name first and all of them
are renamed into place last, so a failure at any point leaves either the complete
old set or the complete new set.  Files are created with the user's umask (0644
under the usual umask 022), not the 0600 of :func:`tempfile.mkstemp`.

A folder holds one consistent set: files of an earlier run that the new set makes stale
(the certificate and controller of an older design, the response plots of an older bench;
:data:`ARTEFACTS`, :data:`STALE_AFTER`) are removed in the same replacement, and restored
with the rest if it fails.  Only names of the sets fsf-opt writes are ever removed.
"""

from __future__ import annotations

import fnmatch
import json
import os
import shutil
import stat
import tempfile
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from fsf_opt._errors import InputError, ProblemFileError
from fsf_opt._json_input import os_reason as _os_reason
from fsf_opt._json_input import read_json_file

#: Longest file or directory name accepted in an output path (POSIX ``NAME_MAX``).
NAME_MAX = 255
#: The files each command writes into its folder (names or :mod:`fnmatch` patterns).
ARTEFACTS: dict[str, tuple[str, ...]] = {
    "design": ("design.json",),
    "certify": ("certificate.json", "certificate.md", "poles.png"),
    "implement": ("controller.json", "controller.h", "responses.png"),
    "bench": ("bench.md", "bench.csv", "bench.json", "bench.png", "responses_*.png",
              "loads_*.png"),
    "scale": ("scale.md", "scale.json", "scale.png"),
    "loads": ("loads.json", "loads.md", "loads.png"),
}
#: What a new set of a command makes stale in its folder: a new design invalidates the
#: certificate, the controller and the load time histories made from the old one
#: (``certify``, ``implement`` and ``loads`` write next to the design by default); a
#: controller without ``--plot`` the plot of an older one; a bench's response plots are
#: its own (:func:`stale_names`: those an older ``bench.json`` names and the new set lacks).
STALE_AFTER: dict[str, tuple[str, ...]] = {
    "design": ARTEFACTS["certify"] + ARTEFACTS["implement"] + ARTEFACTS["loads"],
    "implement": ("responses.png",),
    "bench": ("responses_*.png",),
}
#: Largest earlier ``bench.json`` read to find the response plots it wrote.
MAX_MANIFEST_BYTES = 64 << 20


def to_jsonable(obj: Any) -> Any:
    """Convert numpy arrays/scalars and complex numbers to JSON-safe values."""
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, complex | np.complexfloating):
        return {"re": float(obj.real), "im": float(obj.imag)}
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.floating | float):
        x = float(obj)
        return x if np.isfinite(x) else (None if np.isnan(x) else ("inf" if x > 0 else "-inf"))
    if isinstance(obj, np.bool_):
        return bool(obj)
    return obj


def json_bytes(obj: Any) -> bytes:
    """``obj`` as indented JSON (numpy values converted), UTF-8 encoded."""
    return (json.dumps(to_jsonable(obj), indent=2) + "\n").encode()


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def check_output_dir(path: str | os.PathLike, option: str = "--out") -> Path:
    """Check, without writing anything, that ``path`` can be used as an output directory.

    It must be an existing writable directory, or creatable: its nearest existing
    ancestor is a writable directory, no component is longer than
    :data:`NAME_MAX` characters and no symlink in it loops.

    Parameters
    ----------
    path
        The directory.
    option
        How the user gave it (named in the message).

    Returns
    -------
    pathlib.Path
        ``path``.

    Raises
    ------
    InputError
        With a one-line message naming ``option``, the path and what is wrong.
    """
    p = Path(path)
    where = f"`{option}` {str(p)!r}"
    for part in p.parts:
        if len(os.fsencode(part)) > NAME_MAX:
            raise InputError(f"{where}: the name {part[:20]}... has {len(part)} characters; "
                             f"at most {NAME_MAX} are allowed")
    probe = p
    while True:
        try:
            probe.stat()
        except (FileNotFoundError, NotADirectoryError):
            if probe.is_symlink():
                raise InputError(f"{where}: {str(probe)!r} is a dangling symlink") from None
            if probe.parent == probe:
                raise InputError(f"{where}: no existing parent directory") from None
            probe = probe.parent
            continue
        except OSError as exc:
            raise InputError(f"{where}: {_os_reason(exc)}") from None
        break
    if not os.path.isdir(probe):
        what = "is a file, not a directory" if probe == p else f"has the file {str(probe)!r} " \
                                                               "as a parent"
        raise InputError(f"{where} {what}")
    try:  # os.access is not enough (root, read-only mounts): try a temporary file
        fd, tmp = tempfile.mkstemp(prefix=".fsf-opt-probe.", dir=probe)
        os.close(fd)
        os.unlink(tmp)
    except OSError as exc:
        raise InputError(f"{where}: cannot write into {str(probe)!r} "
                         f"({_os_reason(exc)})") from None
    return p


def _temp_in(directory: Path, name: str, data: bytes, mode: int) -> str:
    fd, tmp = tempfile.mkstemp(prefix=f".{name}.", suffix=".tmp", dir=directory)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.chmod(tmp, mode)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return tmp


def _backup(target: Path) -> str | None:
    """A hard link (or copy) of an existing ``target``, to restore it on failure."""
    if not target.exists():
        return None
    fd, bak = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".bak", dir=target.parent)
    os.close(fd)
    os.unlink(bak)
    try:
        os.link(target, bak)
    except OSError:
        shutil.copy2(target, bak)
    return bak


@dataclass(frozen=True)
class ArtefactSet:
    """What :func:`write_set` did: the files written and the stale ones removed."""

    written: dict[str, Path]
    removed: list[Path] = field(default_factory=list)

    def wrote_line(self) -> str:
        """``wrote A, B, C`` (every file written), then ``; removed stale ...`` if any."""
        line = "wrote " + ", ".join(str(p) for p in self.written.values())
        if self.removed:
            line += "; removed stale " + ", ".join(p.name for p in self.removed) + \
                " (of an earlier run)"
        return line


def _known_artefact(name: str) -> bool:
    patterns = {p for names in ARTEFACTS.values() for p in names}
    return any(fnmatch.fnmatchcase(name, p) for p in patterns)


def _regular_file(path: Path) -> bool:
    try:
        return stat.S_ISREG(os.lstat(path).st_mode)
    except OSError:
        return False


def stale_names(out_dir: str | os.PathLike, command: str, new: Iterable[str]) -> list[str]:
    """Files in ``out_dir`` that a new set of ``command`` (file names ``new``) makes stale.

    The fixed names of :data:`STALE_AFTER` that exist as regular files; for a pattern
    (``responses_*.png`` of ``bench``), only the matching names that the folder's earlier
    ``bench.json`` lists as written by it, so that a user's own file is never taken for
    one of ours.  Nothing when the folder does not exist.
    """
    out, keep = Path(out_dir), set(new)
    names: list[str] = []
    for pattern in STALE_AFTER.get(command, ()):
        if any(c in pattern for c in "*?["):
            candidates = [n for n in _listed_plots(out / "bench.json")
                          if fnmatch.fnmatchcase(n, pattern)]
        else:
            candidates = [pattern]
        names += [n for n in candidates if n not in keep and n not in names
                  and _regular_file(out / n)]
    return names


def _listed_plots(manifest: Path) -> list[str]:
    """The ``responses_png`` names an earlier ``bench.json`` lists (plain names only;
    nothing when it is missing, too large or unreadable)."""
    try:
        if not _regular_file(manifest):
            return []
        rows = read_json_file(manifest, "earlier bench.json", MAX_MANIFEST_BYTES)["rows"]
        names = [r.get("responses_png") for r in rows if isinstance(r, dict)]
    except (ProblemFileError, KeyError, TypeError):
        return []
    return [n for n in names if isinstance(n, str) and n == os.path.basename(n)
            and n not in ("", ".", "..")]


def write_set(out_dir: str | os.PathLike, files: Mapping[str, bytes | str], *,
              stale: Iterable[str] = ()) -> ArtefactSet:
    """Write a set of files into ``out_dir`` so that they are replaced together, and remove
    the ``stale`` files of an earlier run in the same replacement.

    Every file is written to a temporary name in ``out_dir`` first; only when all
    of them are written are they renamed into place, and then the stale files removed.
    If a rename or a removal fails, the files already replaced or removed are restored,
    so ``out_dir`` holds either the complete old set or the complete new set.

    Parameters
    ----------
    out_dir
        The directory (created, with its parents, if missing).
    files
        ``{file name: content}``; ``str`` content is UTF-8 encoded.
    stale
        Names of files in ``out_dir`` to remove (:func:`stale_names`); a name that is not
        one of fsf-opt's artefacts (:data:`ARTEFACTS`), that is in ``files`` or that is not
        a regular file is left alone.

    Returns
    -------
    ArtefactSet
        The written paths by file name, and the paths removed.

    Raises
    ------
    InputError
        When the directory or a file cannot be written (nothing is replaced).
    """
    out = Path(out_dir)
    mode = 0o666 & ~_umask()
    temps: dict[str, str] = {}
    done: list[tuple[Path, str | None, bool]] = []  # target, its backup, replaced yet
    removed: list[Path] = []
    try:
        out.mkdir(parents=True, exist_ok=True)
        for name, data in files.items():
            raw = data.encode() if isinstance(data, str) else bytes(data)
            temps[name] = _temp_in(out, name, raw, mode)
        for name, tmp in temps.items():
            target = out / name
            done.append((target, _backup(target), False))
            os.replace(tmp, target)
            done[-1] = (target, done[-1][1], True)
        for name in dict.fromkeys(stale):
            target = out / name
            if name in files or os.path.basename(name) != name or not _known_artefact(name) \
                    or not _regular_file(target):
                continue
            done.append((target, _backup(target), False))
            target.unlink()
            done[-1] = (target, done[-1][1], True)
            removed.append(target)
    except BaseException as exc:
        for target, bak, replaced in reversed(done):
            if replaced and bak is None:
                target.unlink(missing_ok=True)
            elif replaced:
                os.replace(bak, target)
            elif bak is not None:
                Path(bak).unlink(missing_ok=True)
        for tmp in temps.values():
            Path(tmp).unlink(missing_ok=True)
        if isinstance(exc, OSError):
            raise InputError(f"cannot write into {str(out)!r}: {_os_reason(exc)}") from None
        raise
    for _, bak, _ in done:
        if bak is not None:
            Path(bak).unlink(missing_ok=True)
    return ArtefactSet({name: out / name for name in files}, removed)


def write_artefacts(out_dir: str | os.PathLike, files: Mapping[str, bytes | str], *,
                    stale: Iterable[str] = ()) -> dict[str, Path]:
    """:func:`write_set`, returning only the written paths by file name."""
    return write_set(out_dir, files, stale=stale).written


def write_atomic(path: str | os.PathLike, data: bytes | str) -> Path:
    """Write ``data`` to ``path`` via a temporary file and ``os.replace``."""
    path = Path(path)
    return write_artefacts(path.parent, {path.name: data})[path.name]


def write_json(path: str | os.PathLike, obj: Any) -> Path:
    """Write ``obj`` as indented JSON, atomically."""
    return write_atomic(path, json_bytes(obj))
