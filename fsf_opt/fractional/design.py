"""The :class:`Design` artefact: channels plus an output-feedback gain ``u = -G* y``.

A design is what every method produces (full-state LQR, reduced-state, thesis
transform, NLP) and what ``verification`` certifies.  Its JSON form,
``design.json``, is an interface other tools rely on (docs/conventions.md): keys
``problem``, ``method``, ``channels`` (``[{"dof", "order"}]``), ``gain``
(actuators x channels), ``objective`` (``J``, ``J_lqr``, ``ratio``) and ``solver``
(``status``, ``iterations``, ``wall_s``), plus ``base_order`` and ``info``.

A design file is input like any other: :meth:`Design.read` reads it within the limits of
:func:`fsf_opt._json_input.read_json_file` and :meth:`Design.from_dict` checks every field it
uses -- ``problem`` a name or path (at most :data:`MAX_PROBLEM_CHARS` characters, no
control character), ``method`` one of :data:`METHODS`, each channel once with a string
DOF and an order on the base grid, ``gain`` finite with ``|g| <= MAX_GAIN``,
``objective``/``solver``/``info`` JSON objects, and the recorded realisation
``objective.band``/``sections``/``rolloff`` -- with a one-line message naming the field.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field, replace
from fractions import Fraction
from pathlib import Path
from typing import Any

import numpy as np

from fsf_opt._errors import InputError, ProblemFileError
from fsf_opt._io import to_jsonable, write_json
from fsf_opt._json_input import read_json_file
from fsf_opt._validate import as_matrix, check_band
from fsf_opt.fractional.expanded import Channel, channels_from, expand
from fsf_opt.model.orders import format_order, parse_order
from fsf_opt.model.problem import Problem
from fsf_opt.model.problem_sections import MAX_SECTIONS
from fsf_opt.model.rolloff import parse_rolloff

METHODS = ("lqr", "reduced", "transform", "nlp", "nlp-robust", "user")
#: Largest accepted gain entry in a design file: beyond it the closed-loop matrices
#: overflow in double precision (and no physical actuator follows such a gain).
MAX_GAIN = 1e12
#: Longest ``problem`` field of a design file (characters; the POSIX ``PATH_MAX``).
MAX_PROBLEM_CHARS = 4096

_CONTROL = re.compile(r"[\x00-\x1f\x7f]")


@dataclass(frozen=True, kw_only=True)
class Design:
    """Channels and gain of an output-feedback design.

    Attributes
    ----------
    problem
        Problem name (a shipped name or a path).
    method
        One of :data:`METHODS`.
    channels
        The fed-back channels ``y``.
    gain
        ``G*``, shape ``(n_inputs, len(channels))``; ``u = -G* y``.
    base_order
        Base order ``1/n`` of the ideal fractional loop.
    objective
        ``{"J", "J_lqr", "ratio"}`` on the realised loop, or empty if not evaluated.
    solver
        ``{"status", "iterations", "wall_s", ...}``.
    info
        Method-specific diagnostics (condition numbers, retained modes, ...).
    """

    problem: str
    method: str
    channels: tuple[Channel, ...]
    gain: np.ndarray
    base_order: Fraction = Fraction(1, 2)
    objective: dict = field(default_factory=dict)
    solver: dict = field(default_factory=dict)
    info: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise ProblemFileError(f"`method` must be one of {', '.join(METHODS)}; got "
                                   f"{self.method!r}")
        chans = channels_from(self.channels)
        if not chans:
            raise ProblemFileError("`channels` must list at least one channel")
        G = as_matrix(self.gain, "gain")
        if G.shape[1] != len(chans):
            raise ProblemFileError(f"`gain` must have one column per channel ({len(chans)}); "
                                   f"got shape {G.shape}")
        G.setflags(write=False)
        object.__setattr__(self, "channels", chans)
        object.__setattr__(self, "gain", G)
        object.__setattr__(self, "base_order", parse_order(self.base_order, name="base_order"))

    def with_(self, **changes: Any) -> Design:
        """A copy with some fields replaced."""
        return replace(self, **changes)

    def to_dict(self) -> dict:
        """The ``design.json`` content."""
        return to_jsonable({
            "problem": self.problem,
            "method": self.method,
            "base_order": format_order(self.base_order),
            "channels": [c.to_dict() for c in self.channels],
            "gain": self.gain,
            "objective": self.objective,
            "solver": self.solver,
            "info": self.info,
        })

    def write(self, out_dir: str | Path) -> Path:
        """Write ``out_dir/design.json`` atomically and return its path."""
        return write_json(Path(out_dir) / "design.json", self.to_dict())

    @classmethod
    def from_dict(cls, data: Any) -> Design:
        """Read a design from its JSON form (clear error naming the bad field)."""
        if not isinstance(data, dict):
            raise ProblemFileError("a design must be a JSON object")
        for key in ("problem", "method", "channels", "gain"):
            if key not in data:
                raise ProblemFileError(f"design is missing the field `{key}`")
        for key in ("problem", "method"):
            if not isinstance(data[key], str):
                raise ProblemFileError(f"`{key}` must be a string; got {_kind(data[key])}")
        if not 0 < len(data["problem"]) <= MAX_PROBLEM_CHARS or _CONTROL.search(data["problem"]):
            raise ProblemFileError(f"`problem` must be a shipped problem name or the path of a "
                                   f"problem file: 1 to {MAX_PROBLEM_CHARS} characters, no "
                                   f"control character; got {_kind(data['problem'])}")
        if not isinstance(data["channels"], list):
            raise ProblemFileError("`channels` must be a list of {\"dof\", \"order\"} objects")
        for i, c in enumerate(data["channels"]):
            if isinstance(c, dict) and not isinstance(c.get("dof"), str):
                raise ProblemFileError(f"`channels[{i}].dof` must be a DOF label (a string); "
                                       f"got {_kind(c.get('dof'))}")
        try:
            gain = np.array(data["gain"], dtype=float)
        except (TypeError, ValueError, OverflowError):
            raise ProblemFileError("`gain` must be a matrix of numbers (actuators x channels)") \
                from None
        if gain.ndim == 1:
            gain = gain.reshape(1, -1)
        if gain.size and not np.max(np.abs(gain)) <= MAX_GAIN:
            raise ProblemFileError(f"`gain` entries must be finite with |g| <= {MAX_GAIN:g}; "
                                   f"got {np.max(np.abs(gain)):g}")
        base = parse_order(data.get("base_order", "1/2"), name="base_order")
        if base == 0:
            raise ProblemFileError("`base_order` must be 1/n with n >= 1; got 0")
        chans = channels_from(data["channels"])
        _check_on_grid(chans, base, "`base_order`")
        seen: dict[Channel, int] = {}
        for i, c in enumerate(chans):  # so that the channels are bounded by the model
            if seen.setdefault(c, i) != i:
                raise ProblemFileError(f"`channels[{i}]` repeats `channels[{seen[c]}]` "
                                       f"({c}); list every channel once")
        sections = {key: _table(data.get(key), key) for key in ("objective", "solver", "info")}
        _check_realisation(sections["objective"])
        return cls(problem=data["problem"], method=data["method"],
                   channels=chans, gain=gain,
                   base_order=data.get("base_order", "1/2"), **sections)

    @classmethod
    def read(cls, path: str | Path) -> Design:
        """Read ``design.json`` (or ``path/design.json`` for a directory) with the limits
        of :func:`fsf_opt._json_input.read_json_file`.

        Raises
        ------
        ProblemFileError
            Missing, unreadable, not a regular file, too large or too deep, malformed, or
            a bad field; the one-line message starts with the file's path.
        """
        p = design_path(path)
        data = read_json_file(p, "design file")
        try:
            return cls.from_dict(data)
        except InputError as exc:
            raise type(exc)(f"{p}: {exc}") from None


def design_path(path: str | Path) -> Path:
    """The design file named by ``path``: ``path`` itself, or ``path/design.json`` when
    ``path`` is a directory."""
    p = Path(path)
    return p / "design.json" if p.is_dir() else p


def _kind(value: Any) -> str:
    """How a bad JSON value is described in a message: its text when short, else its
    type."""
    if isinstance(value, dict | list) and len(value) > 8:
        return f"a JSON {'object' if isinstance(value, dict) else 'array'} of {len(value)} items"
    if value is None:
        return "null"
    try:
        text = repr(value)
    except ValueError:  # an int too long to print
        return "a number"
    return text if len(text) <= 60 else f"{text[:57]}..."


def _table(value: Any, key: str) -> dict:
    """A design section that must be a JSON object (``null`` or absent: empty)."""
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise ProblemFileError(f"`{key}` must be a JSON object {{...}}; got {_kind(value)}")
    return dict(value)


def _check_realisation(objective: dict) -> None:
    """The realisation recorded in ``objective``: ``band`` ``[low, high]`` rad/s with
    ``0 < low < high`` finite and within the limits of
    :func:`fsf_opt._validate.check_band`, ``sections`` an integer in
    ``[1, MAX_SECTIONS]``, ``rolloff`` a roll-off
    (:func:`fsf_opt.model.rolloff.parse_rolloff`)."""
    band = objective.get("band")
    if band is not None:
        ok = isinstance(band, list) and len(band) == 2 and all(
            isinstance(b, int | float) and not isinstance(b, bool) for b in band)
        if not (ok and math.isfinite(band[0]) and math.isfinite(band[1])
                and 0 < band[0] < band[1]):
            raise ProblemFileError("`objective.band` must be [low, high] rad/s with "
                                   f"0 < low < high (finite numbers); got {_kind(band)}")
        check_band(band, "objective.band")  # the limits of a problem file's band
    sections = objective.get("sections")
    if sections is not None and (isinstance(sections, bool) or not isinstance(sections, int)
                                 or not 1 <= sections <= MAX_SECTIONS):
        raise ProblemFileError(f"`objective.sections` must be an integer in "
                               f"[1, {MAX_SECTIONS}]; got {_kind(sections)}")
    if "rolloff" in objective:
        parse_rolloff(objective["rolloff"], "objective.rolloff")


def _check_on_grid(channels, base: Fraction, what: str, tail: str = "") -> None:
    for i, c in enumerate(channels):
        if (c.order / base).denominator != 1 or not c.order < 2:
            b = format_order(base)
            raise ProblemFileError(f"design `channels[{i}].order` {format_order(c.order)} is "
                                   f"off the base grid {{0, {b}, ..., 2 - {b}}} of {what} {b}"
                                   f"{tail}")


def check_design_fits(problem: Problem, design: Design) -> None:
    """The one order rule (docs/cli.md, "Orders"): a design's ``base_order`` is its problem's
    ``1/n`` (``fractional.n``) and every channel order is a multiple of it.

    Raises
    ------
    InputError
        Naming the design field and the problem's base order.
    """
    base = Fraction(1, problem.n)
    if design.base_order != base:
        raise InputError(f"design `base_order` {format_order(design.base_order)} is not the "
                         f"base order 1/{problem.n} of problem {problem.name!r} "
                         f"(`fractional.n` = {problem.n})")
    _check_on_grid(design.channels, base, "the base order",
                   f" of problem {problem.name!r} (`fractional.n` = {problem.n})")


def ideal_loop_matrix(problem: Problem, design: Design) -> tuple[np.ndarray, int]:
    """``(A - B G* C_y, m)``: the ideal closed loop on the full model, base order ``1/m``."""
    check_design_fits(problem, design)
    fs = expand(problem.structure, problem.n, extra_orders=[c.order for c in design.channels])
    for c in design.channels:
        problem.structure.dof_index(c.dof)
    gain = np.asarray(design.gain, dtype=float)
    if gain.shape != (problem.structure.n_inputs, len(design.channels)):
        raise InputError(
            f"design `gain` must have shape ({problem.structure.n_inputs}, "
            f"{len(design.channels)}) for this problem; got {gain.shape}"
        )
    return fs.closed(gain, design.channels), fs.m
