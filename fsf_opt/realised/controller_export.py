"""Export of a discrete controller: ``controller.json`` and a C header ``controller.h``.

``controller.json`` (key ``format = "fsf-opt controller 1"``) holds the rate, the
method, the channel map (input ``y[i]`` is the measured displacement or velocity of a
DOF, in the model's units), the whole controller as one state-space system
``x[k+1] = A x[k] + B y[k]``, ``u[k] = C x[k] + D y[k]`` (``C = -G* Cy``,
``D = -G* Dy``), the gain ``G*`` and, per channel, its own discrete filter and its
second-order sections (``[b0, b1, b2, 1, a1, a2]`` rows, scipy ``sos`` convention)
or its FIR taps (Grunwald-Letnikov).

``controller.h`` defines the coefficients (17 significant digits, so that the C
doubles equal the Python ones) and a reference implementation with a static state::

    void fsf_controller_reset(void);
    void fsf_controller_step(const double *y, double *u);

which evaluates, per channel, ``ych = C_i x_i + D_i y_i`` and the state update, then
``u = -G* ych``.  Include it in exactly one C file.  Both files are written
atomically.

The header is data-safe: nothing read from a file reaches it as code.  Numbers are
printed from finite Python floats (:func:`c_double`, ``repr``: the shortest text that
reads back as the same double) and sizes from non-negative ints (:func:`c_int`), C names
are checked identifiers, and free text (the problem name and method in the title
comment) keeps only the characters ``[A-Za-z0-9 _.,:;+=()-]``, every other one becoming
``_`` (:func:`comment_text`), so no ``*/``, newline, backslash or ``??`` trigraph can
occur in it.  ``controller.json`` holds the exact names (JSON-escaped).
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np

from fsf_opt._errors import InputError
from fsf_opt._io import json_bytes, write_artefacts
from fsf_opt.model.orders import format_order
from fsf_opt.realised.discrete import METHODS, DiscreteController, band_warning

__all__ = ["c_double", "c_header", "c_int", "comment_text", "controller_dict",
           "controller_files", "write_controller"]

FORMAT = "fsf-opt controller 1"
#: Longest free text written into a comment of the header (characters).
MAX_COMMENT_CHARS = 120

_UNSAFE = re.compile(r"[^A-Za-z0-9 _.,:;+=()-]")
_C_DOUBLE = re.compile(r"-?[0-9]+(\.[0-9]*)?(e[+-]?[0-9]+)?")
_C_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


def comment_text(text: object) -> str:
    """``text`` fit for a C comment: every character outside ``[A-Za-z0-9 _.,:;+=()-]``
    becomes ``_``, and at most :data:`MAX_COMMENT_CHARS` are kept."""
    safe = _UNSAFE.sub("_", str(text))
    return safe if len(safe) <= MAX_COMMENT_CHARS else safe[:MAX_COMMENT_CHARS - 3] + "..."


def c_double(x: object) -> str:
    """A finite number as a C double literal that reads back as the same double.

    Raises
    ------
    InputError
        If ``x`` is not finite (the controller would not compile or would run NaN).
    """
    v = float(x)  # type: ignore[arg-type]
    if not math.isfinite(v):
        raise InputError(f"a controller coefficient is {v}; the discrete controller is not "
                         "finite (check `--rate` and the design's gain)")
    text = repr(v)
    if not _C_DOUBLE.fullmatch(text):  # repr of a finite float always matches
        raise InputError(f"cannot write the number {text!r} as a C double")
    return text


def c_int(n: object) -> str:
    """A non-negative integer (a size or an index) as C text."""
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 0:
        raise InputError(f"a size in the C header must be a non-negative integer; got {n!r}")
    return str(int(n))


def _name(name: str) -> str:
    if not _C_NAME.fullmatch(name):
        raise InputError(f"{name!r} is not a C identifier")
    return name



def controller_dict(ctrl: DiscreteController, *, problem, design, delay: bool = False) -> dict:
    """The ``controller.json`` content (module docstring)."""
    s = problem.structure
    chans = []
    for i, c in enumerate(ctrl.channels):
        chans.append({
            "index": i, "dof": c.dof, "order": format_order(design.channels[i].order),
            "signal": c.signal, "kind": c.kind, "n_states": c.n_states,
            "A": c.A, "B": c.B, "C": c.C, "D": c.D,
            "sos": None if c.sos is None else c.sos, "taps": None if c.taps is None else c.taps,
        })
    inputs = [{"index": i, "dof": c.dof, "signal": c.signal,
               "unit": "model length unit" if c.signal == "displacement"
               else "model length unit per second"} for i, c in enumerate(ctrl.channels)]
    warn = band_warning(ctrl.rate, ctrl.band)
    return {
        "format": FORMAT, "problem": design.problem, "design_method": design.method,
        "rate_hz": ctrl.rate, "period_s": 1.0 / ctrl.rate, "method": ctrl.method,
        "memory_samples": ctrl.memory,
        "memory_s": None if ctrl.memory is None else ctrl.memory / ctrl.rate,
        "band_rad_s": list(ctrl.band), "sections": ctrl.sections,
        "rolloff": None if getattr(problem, "rolloff", None) is None
        else problem.rolloff.to_json(),
        "computation_delay_samples": 1 if delay else 0,
        "equations": "x[k+1] = A x[k] + B y[k]; u[k] = C x[k] + D y[k]; u = -G* ych",
        "inputs": inputs,
        "outputs": [{"index": j, "actuator": a, "unit": "model force unit"}
                    for j, a in enumerate(s.actuator_labels)],
        "gain": ctrl.gain,
        "state_space": {"n_states": ctrl.n_states, "A": ctrl.A, "B": ctrl.B, "C": ctrl.C,
                        "D": ctrl.D},
        "channels": chans,
        "warnings": [warn] if warn else [],
    }


def _array(name: str, values: np.ndarray) -> str:
    flat = np.asarray(values, dtype=np.float64).ravel()
    if flat.size == 0:
        return f"static const double {_name(name)}[1] = {{0.0}};"
    body = ",\n    ".join(", ".join(c_double(v) for v in flat[i:i + 4])
                          for i in range(0, flat.size, 4))
    return f"static const double {_name(name)}[{c_int(flat.size)}] = {{\n    {body}\n}};"


def _channel_code(index: int, c, start: int) -> list[str]:
    """C statements of one channel: ``ych[i]`` and the update of its states."""
    i, n, offset = c_int(index), c_int(c.n_states), c_int(start)
    if c.kind == "gain":
        return [f"    ych[{i}] = {c_double(c.D[0, 0])} * y[{i}];  /* pass-through */"]
    x = f"fsf_x + {offset}"
    if c.kind == "fir":
        return [f"    {{   /* channel {i}: Grunwald-Letnikov FIR, {n} past samples */",
                f"        double *x = {x};",
                f"        double acc = fsf_taps_{i}[0] * y[{i}];",
                f"        for (int j = 0; j < {n}; ++j) acc += fsf_taps_{i}[j + 1] * x[j];",
                f"        ych[{i}] = acc;",
                f"        for (int j = {n} - 1; j > 0; --j) x[j] = x[j - 1];",
                f"        x[0] = y[{i}];",
                "    }"]
    return [f"    {{   /* channel {i}: discretised Oustaloup filter, {n} states */",
            f"        double *x = {x};",
            f"        double xn[{n}];",
            f"        double acc = fsf_D_{i} * y[{i}];",
            f"        for (int j = 0; j < {n}; ++j) acc += fsf_C_{i}[j] * x[j];",
            f"        ych[{i}] = acc;",
            f"        for (int r = 0; r < {n}; ++r) {{",
            f"            double s = fsf_B_{i}[r] * y[{i}];",
            f"            for (int j = 0; j < {n}; ++j) s += fsf_A_{i}[r * {n} + j] * x[j];",
            "            xn[r] = s;",
            "        }",
            f"        for (int r = 0; r < {n}; ++r) x[r] = xn[r];",
            "    }"]


def c_header(ctrl: DiscreteController, *, title: str = "") -> str:
    """The text of ``controller.h`` (module docstring); ``title`` passes
    :func:`comment_text`."""
    if ctrl.method not in METHODS:
        raise InputError(f"`--method` must be one of {', '.join(METHODS)}; got "
                         f"{ctrl.method!r}")
    p, m, n = (c_int(v) for v in (len(ctrl.channels), ctrl.gain.shape[0], ctrl.n_states))
    head = [f"/* {comment_text(title or 'fsf-opt discrete controller')}",
            " * Generated by fsf-opt implement.",
            f" * Rate {c_double(ctrl.rate)} Hz, method {ctrl.method}"
            + (f", memory {c_int(ctrl.memory)} samples" if ctrl.memory else "") + ".",
            " * y[i]: measured signal of channel i (see controller.json \"inputs\");",
            " * u[j]: actuator command, u = -G* ych.  Include in exactly one C file. */",
            "#ifndef FSF_CONTROLLER_H", "#define FSF_CONTROLLER_H", "",
            f"#define FSF_N_INPUTS {p}", f"#define FSF_N_OUTPUTS {m}",
            f"#define FSF_N_STATES {n}", f"#define FSF_RATE_HZ {c_double(ctrl.rate)}", ""]
    body, code, offset = [], [], 0
    for i, c in enumerate(ctrl.channels):
        if c.kind == "ss":  # the C names below are built from int indices only
            body += [_array(f"fsf_A_{i}", c.A), _array(f"fsf_B_{i}", c.B),
                     _array(f"fsf_C_{i}", c.C), f"static const double fsf_D_{i} = "
                     f"{c_double(c.D[0, 0])};",
                     f"/* channel {i} as {c_int(c.sos.shape[0])} second-order sections "
                     "[b0 b1 b2 1 a1 a2] (alternative form, same filter) */",
                     _array(f"fsf_sos_{i}", c.sos)]
        elif c.kind == "fir":
            body.append(_array(f"fsf_taps_{i}", c.taps))
        code += _channel_code(i, c, offset)
        offset += c.n_states
    body.append(_array("fsf_G", ctrl.gain))
    size = c_int(max(ctrl.n_states, 1))
    body.append(f"static double fsf_x[{size}];")
    step = ["", "void fsf_controller_reset(void)", "{",
            f"    for (int i = 0; i < {size}; ++i) fsf_x[i] = 0.0;", "}", "",
            "void fsf_controller_step(const double *y, double *u)", "{",
            f"    double ych[{p}];", *code,
            f"    for (int j = 0; j < {m}; ++j) {{", "        double acc = 0.0;",
            f"        for (int i = 0; i < {p}; ++i) acc -= fsf_G[j * {p} + i] * ych[i];",
            "        u[j] = acc;", "    }", "}", "", "#endif /* FSF_CONTROLLER_H */", ""]
    return "\n".join(head + body + step)


def controller_files(ctrl: DiscreteController, *, problem, design, delay: bool = False
                     ) -> dict[str, bytes | str]:
    """``{"controller.json": ..., "controller.h": ...}``, ready for
    :func:`fsf_opt._io.write_artefacts`."""
    data = controller_dict(ctrl, problem=problem, design=design, delay=delay)
    title = f"fsf-opt controller: {design.problem} ({design.method})"
    return {"controller.json": json_bytes(data), "controller.h": c_header(ctrl, title=title)}


def write_controller(ctrl: DiscreteController, out_dir: str | Path, *, problem, design,
                     delay: bool = False) -> dict[str, Path]:
    """Write ``controller.json`` and ``controller.h`` into ``out_dir``, replaced together."""
    paths = write_artefacts(out_dir, controller_files(ctrl, problem=problem, design=design,
                                                      delay=delay))
    return {"json": paths["controller.json"], "header": paths["controller.h"]}
