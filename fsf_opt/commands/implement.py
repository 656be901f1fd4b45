"""``fsf-opt implement DESIGN_JSON --rate HZ``: the controller that runs, and its certificate.

Writes ``controller.json`` and ``controller.h`` (:mod:`fsf_opt.realised.controller_export`)
for the design's realised controller discretised at ``--rate`` Hz
(:mod:`fsf_opt.realised.discrete`), certifies the sampled-data loop with the rate sweep
(:mod:`verification.sampled`) and, with ``--plot``, writes ``responses.png``: the
sampled-data loop against the continuous realised loop from a unit displacement of the
first channel's DOF.  Exit 0 when the sampled-data loop is certified, 1 otherwise (the
files are written either way), 2 on bad input.

The parser additions of this module (``implement`` and the sampled-data options of
``certify``) are made by :func:`add_arguments`, called from one place in
:func:`fsf_opt.commands.cli.build_parser`.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

__all__ = ["add_arguments", "run_implement"]

#: The discretisations (:data:`fsf_opt.realised.discrete.METHODS`, repeated here so that
#: building the parser does not import SciPy's signal module).
METHODS = ("tustin", "zoh", "foh", "backward", "gl")


def _sampled_flags(sp: argparse.ArgumentParser, method_flag: str) -> None:
    sp.add_argument("--rate", type=float, default=None, metavar="HZ",
                    help="sampling rate of the discrete controller, Hz")
    sp.add_argument(method_flag, dest="discretise", default="tustin", choices=METHODS,
                    help="discretisation: tustin (default), zoh, foh, backward, or gl "
                         "(Grunwald-Letnikov short memory)")
    sp.add_argument("--memory", type=int, default=None, metavar="N",
                    help="with gl: past samples per channel (default 200)")
    sp.add_argument("--delay", action="store_true",
                    help="model one sample of computation delay")


def add_arguments(sub) -> None:
    """Add ``implement`` and the ``certify --loop sampled`` options to ``sub``."""
    cert = sub.choices.get("certify")
    if cert is not None:
        for action in cert._actions:  # extend --loop with "sampled"
            if action.dest == "loop" and action.choices is not None:
                action.choices = [*action.choices, "sampled"]
        _sampled_flags(cert, "--discretise")
    sp = sub.add_parser("implement", help="discrete-time controller (controller.json, "
                        "controller.h) and the certificate of its sampled-data loop")
    sp.add_argument("design", help="path to design.json (or its directory)")
    _sampled_flags(sp, "--method")
    sp.add_argument("--out", default=None, help="output directory (default: next to the design)")
    sp.add_argument("--problem", default=None, help="override the problem named in the design")
    sp.add_argument("--plot", action="store_true",
                    help="also write responses.png (sampled-data vs continuous realised loop)")
    sp.add_argument("--no-sweep", action="store_true", help="skip the rate sweep")
    sp.add_argument("--scheduler", default=None, help="Dask scheduler for the rate sweep")
    sp.set_defaults(func=lambda args: run_implement(args))


def run_implement(args: argparse.Namespace) -> int:
    """CLI handler (module docstring)."""
    from fsf_opt._errors import InputError
    from fsf_opt._io import check_output_dir, stale_names, write_set
    from fsf_opt.commands._design_file import check_rate_for, read_design
    from fsf_opt.realised.discrete import check_rate

    if args.rate is None:
        raise InputError("`--rate` is required: the sampling rate of the controller in Hz")
    rate = check_rate(args.rate)
    t0, c0 = time.perf_counter(), time.process_time()
    design_file, design, _, problem = read_design(args.design, args.problem)
    out = check_output_dir(args.out or design_file.parent)
    # the input is read and checked: only now the discretisation and certificate modules
    # (scipy.signal, cvxpy), so that a bad design file is refused without their import cost
    from fsf_opt.realised.controller_export import controller_files
    from fsf_opt.realised.discrete import band_warning, discretise
    from verification.design import nearest_modes
    from verification.sampled import sampled_part

    rate = check_rate_for(problem, rate)
    ctrl = discretise(problem, design, rate, method=args.discretise, memory=args.memory)
    files = controller_files(ctrl, problem=problem, design=design, delay=args.delay)
    cert, _, text, _ = sampled_part(
        problem, design, rate, nearest=nearest_modes, method=args.discretise,
        memory=args.memory, delay=args.delay, scheduler=args.scheduler,
        sweep=not args.no_sweep)
    print(f"{problem.name} ({design.method}) at {rate:g} Hz, {args.discretise}: "
          f"{ctrl.n_states} controller states, sampled-data loop {cert.verdict.upper()}")
    print(f"  - {text}")
    warn = band_warning(rate, problem.band)
    if warn:
        print(f"fsf-opt: warning: {warn}", file=sys.stderr)
    if args.plot:
        with tempfile.TemporaryDirectory() as tmp:  # rendered aside, written with the set
            files["responses.png"] = _plot(problem, design, ctrl, args.delay,
                                           Path(tmp) / "responses.png").read_bytes()
    done = write_set(out, files, stale=stale_names(out, "implement", files))
    print(f"  {done.wrote_line()} "
          f"({time.perf_counter() - t0:.2f} s wall, {time.process_time() - c0:.2f} s CPU)")
    return 0 if cert.certified else 1


def _plot(problem, design, ctrl, delay: bool, path: Path) -> Path:
    """``responses.png``: sampled-data and continuous realised loop, unit displacement.
    Names from the problem file (its name, DOF and actuator labels) are drawn as plain
    text (no mathtext: a ``$`` in them is a dollar sign, not a formula that may not parse)."""
    import matplotlib
    import numpy as np

    from fsf_opt.realised.response_plot import plot_responses
    from fsf_opt.realised.sampled import sampled_loop, simulate_structure_sampled
    from fsf_opt.realised.simulate import simulate_structure_realised

    s = problem.structure
    w0 = np.zeros(s.n_dof)
    w0[s.dof_index(design.channels[0].dof)] = 1.0
    om = s.natural_frequencies()
    duration = float(min(40.0 * np.pi / max(om[0], 1e-3), 2000.0 / ctrl.rate * 50))
    loop = sampled_loop(problem, design, ctrl, delay=delay)
    samp = simulate_structure_sampled(problem, design, loop, w0, 0 * w0, duration)
    t = samp.t
    cont = simulate_structure_realised(problem, design, w0, 0 * w0, t)
    with matplotlib.rc_context({"text.parse_math": False}):
        return plot_responses({"realised (continuous)": cont,
                               f"sampled {ctrl.rate:g} Hz ({ctrl.method})": samp}, path,
                              reference="realised (continuous)",
                              title=f"{problem.name}: sampled-data vs continuous realised loop")
