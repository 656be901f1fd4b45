"""The ``fsf-opt`` command line (docs/conventions.md, "Interfaces").

``main(argv) -> int``: one subparser per command, each handler returns the exit
status.  Exit 0 on success, 1 when ``certify`` does not certify (or
``reproduce`` finds a mismatch) and on an internal failure, 2 on bad input with a
one-line message (argument errors included), 130 after SIGINT (Ctrl-C) and 143 after
SIGTERM.

Building the parser imports nothing heavy (no numpy, SciPy, CasADi, CVXPY, Dask or
Matplotlib): each command imports what it needs, so ``--help``, ``--version`` and
``problems`` answer at once and a bad argument is reported before any import.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence
from pathlib import Path

from fsf_opt._errors import FsfError, InputError


def _cmd_problems(args: argparse.Namespace) -> int:
    from problems import problem_title, shipped_problems

    for name, path in shipped_problems().items():
        try:  # the title only: listing the problems builds no model
            title = problem_title(path)
        except FsfError as exc:  # a broken shipped file is reported, not hidden
            title = f"(cannot be read: {exc})"
        print(f"{name:<24} {title}")
    return 0


def _cmd_reproduce(args: argparse.Namespace) -> int:
    import json
    import time

    from fsf_opt.thesis.reproduce import format_table, reproduce

    t0 = time.perf_counter()
    rows = reproduce()
    if args.json:
        print(json.dumps([r.to_dict() for r in rows], indent=1))
    else:
        print(format_table(rows))
        print(f"({time.perf_counter() - t0:.2f} s)")
    return 0 if all(r.ok is not False for r in rows) else 1


def _cmd_figure2(args: argparse.Namespace) -> int:
    import tempfile

    from fsf_opt._io import check_output_dir, write_artefacts
    from fsf_opt.thesis.figure2 import plot_figure2

    out = check_output_dir(args.out)
    with tempfile.TemporaryDirectory() as tmp:  # rendered aside, then moved in atomically
        png = plot_figure2(Path(tmp) / "figure2.png").read_bytes()
    path = write_artefacts(out, {"figure2.png": png})["figure2.png"]
    print(f"wrote {path}")
    return 0


def _cmd_design(args: argparse.Namespace) -> int:
    from fsf_opt.commands.design import run_design

    return run_design(args)


def _robust_pct(text: str) -> float | str:
    """``--robust PCT``: a number (the percentage); bare ``--robust``: ``"problem"``."""
    if text == "problem":
        return text
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"PCT must be a number; got {text!r}") from None


def _cmd_certify(args: argparse.Namespace) -> int:
    from fsf_opt.commands.certify import run_certify

    return run_certify(args)


def _cmd_bench(args: argparse.Namespace) -> int:
    from fsf_opt.commands.bench import run_bench

    return run_bench(args)


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line (the usage only with ``--help``)."""

    def error(self, message: str):
        """Print ``PROG: error: MESSAGE (see PROG --help)`` and exit with status 2."""
        text = " ".join(message.split())
        head, sep, tail = text.partition(": expected one argument")
        if sep and head.startswith("argument --") and not tail:  # e.g. --band -1,100
            option = head.removeprefix("argument ").split("/")[0]
            text += f"; a value that begins with '-' is written {option}=VALUE"
        self.exit(2, f"{self.prog}: error: {text} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser (exposed for the docs checks and tests)."""
    p = _Parser(prog="fsf-opt", description="Design and verify fractional-order "
                "state feedback for flexible and viscoelastic structures.")
    from fsf_opt import __version__

    p.add_argument("--version", action="version", version=f"fsf-opt {__version__}")
    p.add_argument("--debug", action="store_true",
                   help="print the full traceback of an error (also after the command)")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--quiet", action="store_true", help="no progress output on stderr")
    common.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                        help="print the full traceback of an error")
    sub = _WithParents(sub, [common])
    sp = sub.add_parser("problems", help="list the shipped problems")
    sp.set_defaults(func=_cmd_problems)
    sp = sub.add_parser("reproduce", help="every thesis quantity beside the computed value")
    sp.add_argument("--json", action="store_true", help="print a JSON list instead of a table")
    sp.set_defaults(func=_cmd_reproduce)
    sp = sub.add_parser("figure2", help="regenerate thesis Figure 2 (PNG)")
    sp.add_argument("--out", default=".", help="output directory (default: .)")
    sp.set_defaults(func=_cmd_figure2)
    _add_design(sub)
    _add_certify(sub)
    _add_bench(sub)
    # `implement` and `certify --loop sampled --rate HZ` (fsf_opt.commands.implement)
    from fsf_opt.commands.implement import add_arguments as _add_implement

    _add_implement(sub)
    from fsf_opt.commands.loads import add_arguments as _add_loads

    _add_loads(sub)
    return p


def _add_design(sub) -> None:
    """The ``design`` subparser."""
    sp = sub.add_parser("design", help="design a gain for a problem, write design.json")
    sp.add_argument("problem", help="shipped problem name or path to a .toml file")
    sp.add_argument("--method", default="nlp",
                    choices=["lqr", "reduced", "transform", "nlp", "nlp-robust"])
    sp.add_argument("--out", default=None, help="output directory (default: ./out/PROBLEM-METHOD)")
    sp.add_argument("--budget", type=int, default=None, help="number of sensor DOFs (nlp)")
    sp.add_argument("--min-margin", type=float, default=0.0,
                    help="minimum decay rate of the realised loop, 1/s (nlp)")
    sp.add_argument("--min-ideal-margin", type=float, default=None,
                    help="minimum ideal-loop angular margin, rad (nlp; default: stable, "
                         "above 1e-9 rad, with 1e-7 imposed only if the unconstrained "
                         "optimum misses that)")
    sp.add_argument("--validate", action="store_true",
                    help="nlp: also enumerate every sensor subset and report the gap")
    sp.add_argument("--robust", type=_robust_pct, nargs="?", const="problem", default=None,
                    metavar="PCT",
                    help="nlp: robust design (damping floor on scenarios of the problem's "
                         "[uncertainty] box, or of +-PCT %% on M, K, K_V, until the box "
                         "certificate passes)")
    sp.add_argument("--objective", choices=("nominal", "mean"), default=None,
                    help="with --robust: minimise the nominal J (default) or its mean over "
                         "the box scenarios")
    sp.add_argument("--min-damping", type=float, default=None, metavar="ZETA",
                    help="with --robust: required damping ratio (default: [uncertainty] "
                         "min_damping, else 1e-4)")
    sp.add_argument("--band", default=None, metavar="LOW,HIGH|auto",
                    help="Oustaloup band in rad/s instead of the problem file's; auto: a "
                         "decade below the first to a decade above the highest FE mode "
                         "(without --sections: the file's sections per decade)")
    sp.add_argument("--sections", type=int, default=None,
                    help="Oustaloup sections per channel instead of the problem file's")
    sp.add_argument("--rolloff", default=None, metavar="W[,ORDER]|none",
                    help="low-pass of ORDER lags, corners a factor 2 apart centred on W, after "
                         "every channel filter (W in rad/s, "
                         "ORDER 1-4, default 1) instead of the problem file's; none: without")
    sp.add_argument("--scheduler", default=None,
                    help="Dask scheduler for subset sweeps: threads (default), processes, "
                         "serial, or tcp://HOST:PORT")
    sp.add_argument("--index", choices=("initial", "disturbance"), default="initial",
                    help="J of a random initial state (default) or J_d = E[z'z] under the "
                         "[disturbance] load, outputs of [outputs] (docs/loads.md)")
    sp.set_defaults(func=_cmd_design)


def _add_certify(sub) -> None:
    """The ``certify`` subparser."""
    sp = sub.add_parser("certify", help="certify the closed loop of a design.json")
    sp.add_argument("design", help="path to design.json (or its directory)")
    sp.add_argument("--loop", default="ideal", choices=["ideal", "realised", "both"])
    sp.add_argument("--robust", type=_robust_pct, nargs="?", const="problem", default=None,
                    metavar="PCT",
                    help="prove robustness over the problem's [uncertainty] box (no PCT) or "
                         "over +-PCT %% on mass, stiffness and K_V")
    sp.add_argument("--min-damping", type=float, default=None, metavar="ZETA",
                    help="required damping ratio of every closed-loop pole (default: "
                         "[uncertainty] min_damping, else 1e-4); below it: MARGINAL")
    sp.add_argument("--out", default=None, help="output directory (default: next to the design)")
    sp.add_argument("--problem", default=None, help="override the problem named in the design")
    sp.add_argument("--samples", type=int, default=200,
                    help="with --robust: Monte-Carlo samples, 1 to 100000 (default 200)")
    sp.add_argument("--seed", type=int, default=0, help="with --robust: sample seed (default 0)")
    sp.add_argument("--robust-cpu", type=float, default=60.0, metavar="S",
                    help="with --robust: CPU seconds of the box proof per loop, 1 to 36000 "
                         "(default 60)")
    sp.add_argument("--scheduler", default=None,
                    help="Dask scheduler for the samples: threads (default), processes, serial, "
                         "or a scheduler address tcp://HOST:PORT")
    sp.set_defaults(func=_cmd_certify)


def _add_bench(sub) -> None:
    """The ``bench`` subparser."""
    sp = sub.add_parser("bench", help="baseline vs optimised vs full-state LQR table")
    sp.add_argument("problems", nargs="*", help="problems (default: the thesis problems)")
    sp.add_argument("--out", default="bench", help="output directory (default: ./bench)")
    sp.add_argument("--scale", action="store_true",
                    help="time design and certification against model size on the families")
    sp.add_argument("--sizes", default=None,
                    help="with --scale: 1 to 50 comma-separated sizes within each family's "
                         "[family.min, family.max] (default: a built-in ladder)")
    sp.add_argument("--nlp-max-dof", type=int, default=None,
                    help="with --scale: time the NLP design up to this many DOFs "
                         "(default 110; 402 reaches cantilever_beam:200)")
    sp.add_argument("--scheduler", default=None,
                    help="Dask scheduler of the nlp subset sweeps: threads (default), "
                         "processes, serial, or an address tcp://HOST:PORT")
    sp.add_argument("--index", choices=("initial", "disturbance"), default="initial",
                    help="the index every method optimises and J/J_lqr reports (design --index)")
    sp.set_defaults(func=_cmd_bench)


class _WithParents:
    """``add_subparsers()`` whose every subparser inherits the common options."""

    def __init__(self, sub, parents):
        self._sub, self._parents = sub, parents

    def add_parser(self, name, **kwargs):
        return self._sub.add_parser(name, parents=self._parents, **kwargs)

    @property
    def choices(self) -> dict:
        """The subparsers made so far, by name."""
        return self._sub.choices


def run() -> None:
    """The console entry point (``fsf-opt``, ``python -m fsf_opt``): ``sys.exit(main())``.

    Until a command starts, SIGINT and SIGTERM end the process at once (nothing can have
    been written; :func:`fsf_opt._interrupt.exit_at_once`); stdout and stderr print any
    character, escaped where their encoding lacks it (an ASCII-only terminal and a path
    with an umlaut).  After a stop by a signal (status 130 or 143, nothing written) the
    process leaves at once with ``os._exit``: the worker threads of a sweep may still be
    stopping their IPOPT solves, and joining them at interpreter exit both delays the stop
    and, rarely, let a late ``KeyboardInterrupt`` turn status 130 into death by SIGINT."""
    from fsf_opt._interrupt import exit_at_once, ignore_stops

    exit_at_once()
    for stream in (sys.stdout, sys.stderr):
        if hasattr(stream, "reconfigure"):
            stream.reconfigure(errors="backslashreplace")
    code = main()
    ignore_stops()  # the result is out: a late signal must not turn it into a stop
    if code in (130, 143):
        for stream in (sys.stdout, sys.stderr):
            stream.flush()
        os._exit(code)
    sys.exit(code)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; return the exit status."""
    from fsf_opt._interrupt import stop_handlers, stop_status

    try:
        with stop_handlers():
            return _parse_and_run(argv)
    except KeyboardInterrupt as exc:  # the first signal: stop at once, earlier results untouched
        status, message = stop_status(exc)
        print(message, file=sys.stderr)
        return status


def _parse_and_run(argv: Sequence[str] | None) -> int:
    parser = build_parser()
    try:
        args, extra = parser.parse_known_args(argv)
        if extra:  # reported by the command's parser, which knows its options
            sub = next(a for a in parser._actions if a.dest == "command")
            (sub.choices.get(args.command) or parser).error(
                f"unrecognized arguments: {' '.join(extra)}")
    except SystemExit as exc:  # argparse: 0 for --help, 2 for usage errors
        return int(exc.code or 0)
    if not getattr(args, "func", None):
        parser.print_help()
        return 0
    return _run(args)


def _run(args: argparse.Namespace) -> int:
    from fsf_opt._interrupt import raise_if_requested

    try:
        if args.func is _cmd_problems:  # a few TOML titles: no numerics
            return int(args.func(args))
        # numpy's and SciPy's BLAS loaded first: threadpoolctl limits the loaded libraries
        import numpy  # noqa: F401
        import scipy.linalg  # noqa: F401

        from fsf_opt.optimise.selection import blas_threads

        # single-threaded BLAS: 5-20x faster on the 10-400-state matrices fsf-opt solves,
        # and it leaves the cores to Dask (fsf_opt.optimise.selection.blas_threads)
        with blas_threads(1):
            return int(args.func(args))
    except BrokenPipeError:  # output piped into `head`
        return 0
    except Exception as exc:
        raise_if_requested()  # whatever a signal provoked (a solver's RuntimeError) is a stop
        if getattr(args, "debug", False):
            import traceback

            traceback.print_exception(exc, file=sys.stderr)
        if isinstance(exc, FsfError | OSError):
            return _known_error(exc)
        from fsf_opt.commands._failure import report

        return report(exc, args)


def _known_error(exc: BaseException) -> int:
    """The one line and status of a deliberate error or of an unforeseen ``OSError``."""
    if isinstance(exc, FsfError):
        msg = " ".join(str(exc).split())
        print(f"fsf-opt: error: {msg}", file=sys.stderr)
        # bad input (or a malformed file) is status 2; a solver failure is status 1
        return 2 if isinstance(exc, InputError) or not isinstance(exc, RuntimeError) else 1
    # a file the checks could not foresee (races, full disk)
    where = f"{exc.filename}: " if getattr(exc, "filename", None) else ""
    print(f"fsf-opt: error: {where}{getattr(exc, 'strerror', None) or exc}", file=sys.stderr)
    return 2
