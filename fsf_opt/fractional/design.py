"""The :class:`Design` artefact: channels plus an output-feedback gain ``u = -G* y``.

A design is what every method produces (full-state LQR, reduced-state, thesis
transform, NLP) and what ``verification`` certifies.  Its JSON form,
``design.json``, is an interface other tools rely on (docs/conventions.md): keys
``problem``, ``method``, ``channels`` (``[{"dof", "order"}]``), ``gain``
(actuators x channels), ``objective`` (``J``, ``J_lqr``, ``ratio``) and ``solver``
(``status``, ``iterations``, ``wall_s``), plus ``base_order`` and ``info``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field, replace
from fractions import Fraction
from pathlib import Path
from typing import Any

import numpy as np

from fsf_opt._errors import InputError, ProblemFileError
from fsf_opt._io import to_jsonable, write_json
from fsf_opt._validate import as_matrix
from fsf_opt.fractional.expanded import Channel, channels_from, expand
from fsf_opt.model.orders import format_order, parse_order
from fsf_opt.model.problem import Problem

METHODS = ("lqr", "reduced", "transform", "nlp", "nlp-robust", "user")
#: Largest accepted gain entry in a design file: beyond it the closed-loop matrices
#: overflow in double precision (and no physical actuator follows such a gain).
MAX_GAIN = 1e12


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
        if not isinstance(data["channels"], list):
            raise ProblemFileError("`channels` must be a list of {\"dof\", \"order\"} objects")
        try:
            gain = np.array(data["gain"], dtype=float)
        except (TypeError, ValueError):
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
        _check_on_grid(channels_from(data["channels"]), base, "`base_order`")
        return cls(problem=str(data["problem"]), method=str(data["method"]),
                   channels=channels_from(data["channels"]), gain=gain,
                   base_order=data.get("base_order", "1/2"),
                   objective=dict(data.get("objective") or {}),
                   solver=dict(data.get("solver") or {}), info=dict(data.get("info") or {}))

    @classmethod
    def read(cls, path: str | Path) -> Design:
        """Read ``design.json`` (``ProblemFileError`` if missing or malformed)."""
        p = Path(path)
        if p.is_dir():
            p = p / "design.json"
        try:
            data = json.loads(p.read_text(encoding="utf-8-sig"))
        except FileNotFoundError:
            raise ProblemFileError(f"design file {str(p)!r} does not exist") from None
        except OSError as exc:
            raise ProblemFileError(f"cannot read design file {str(p)!r}: "
                                   f"{exc.strerror or exc}") from None
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise ProblemFileError(f"{p.name}: malformed JSON ({exc})") from None
        return cls.from_dict(data)


def _check_on_grid(channels, base: Fraction, what: str, tail: str = "") -> None:
    for i, c in enumerate(channels):
        if (c.order / base).denominator != 1 or not c.order < 2:
            b = format_order(base)
            raise ProblemFileError(f"design `channels[{i}].order` {format_order(c.order)} is "
                                   f"off the base grid {{0, {b}, ..., 2 - {b}}} of {what} {b}"
                                   f"{tail}")


def check_design_fits(problem: Problem, design: Design) -> None:
    """The one order rule (README, "Orders"): a design's ``base_order`` is its problem's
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
