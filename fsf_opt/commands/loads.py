"""``fsf-opt loads DESIGN [DESIGN ...]``: time histories of designs under the problem's load.

Each design's realised loop and the uncontrolled structure are driven by one record:
a synthetic one drawn from the ``[disturbance]`` spectrum (fixed ``--seed``, an amplitude
envelope, :func:`fsf_opt.realised.ground_motion.synthetic_record`) or a user file
(``--record FILE``: two columns, time and acceleration).  Reported per design: the peak
and RMS of every output and absolute acceleration as a ratio to the uncontrolled
structure, the peak control force, the stationary RMS ratios (Lyapunov) and the verdicts
recorded in ``design.json``.  Writes ``loads.json``, ``loads.md`` and ``loads.png``.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import TYPE_CHECKING

from fsf_opt._errors import InputError

if TYPE_CHECKING:  # the parser is built without numpy (`fsf-opt --help` stays instant)
    import numpy as np


def add_arguments(sub) -> None:
    """The ``loads`` subparser."""
    sp = sub.add_parser("loads", help="time histories of designs under the problem's "
                        "[disturbance] load (peak and RMS ratios, plot)")
    sp.add_argument("designs", nargs="+", help="design.json files (or their directories)")
    sp.add_argument("--record", default=None, metavar="FILE",
                    help="two columns, time (s) and acceleration (default: a synthetic record "
                         "of the [disturbance] spectrum)")
    sp.add_argument("--seed", type=int, default=0, help="seed of the synthetic record")
    sp.add_argument("--duration", type=float, default=30.0, help="synthetic record length, s")
    sp.add_argument("--dt", type=float, default=0.01, help="synthetic record step, s")
    sp.add_argument("--envelope", default="2,12,0.3", metavar="T1,T2,C|none",
                    help="envelope (t/T1)^2, 1 to T2, exp(-C (t - T2)); none: stationary")
    sp.add_argument("--problem", default=None, help="override the problem named in the design")
    sp.add_argument("--out", default=None, help="output directory (default: the first "
                    "design's folder)")
    sp.set_defaults(func=run_loads)


def _envelope(text: str) -> tuple[float, float, float] | None:
    if text == "none":
        return None
    try:
        t1, t2, c = (float(v) for v in text.split(","))
    except ValueError:
        raise InputError(f"`--envelope` must be T1,T2,C (e.g. 2,12,0.3) or none; got "
                         f"{text!r}") from None
    if not (math.isfinite(t1 + t2 + c) and 0 < t1 <= t2 and c >= 0):
        raise InputError(f"`--envelope` needs 0 < T1 <= T2 and C >= 0; got {text!r}")
    return t1, t2, c


def _check(args: argparse.Namespace) -> tuple[float, float, float] | None:
    from fsf_opt._io import check_output_dir

    env = _envelope(args.envelope)
    for name, v in (("--duration", args.duration), ("--dt", args.dt)):
        if not (math.isfinite(v) and v > 0):
            raise InputError(f"`{name}` must be a positive number of seconds; got {v!r}")
    if args.duration < 10 * args.dt:
        raise InputError(f"`--duration` must be at least 10 `--dt`; got {args.duration!r}")
    if args.out:
        check_output_dir(args.out)
    return env


def _metrics(res: dict) -> dict:
    import numpy as np

    groups = {}
    for g in ("outputs", "acceleration", "force"):
        groups[g] = {k: {"peak": float(np.max(np.abs(v))), "rms": float(np.sqrt(np.mean(v**2)))}
                     for k, v in res[g].items()}
    return groups


def _ratios(ctrl: dict, free: dict) -> dict:
    out = {}
    for g in ("outputs", "acceleration"):
        out[g] = {k: {m: (v[m] / free[g][k][m] if free[g][k][m] > 0 else math.nan)
                      for m in ("peak", "rms")} for k, v in ctrl[g].items()}
    return out


def run_loads(args: argparse.Namespace) -> int:
    """CLI handler: 0 on success."""
    from fsf_opt._io import check_output_dir, json_bytes, write_artefacts
    from fsf_opt.fractional.design import Design
    from fsf_opt.model.problem import load_problem
    from fsf_opt.realised.ground_motion import read_record, synthetic_record
    from fsf_opt.realised.load_plot import plot_load_responses

    env = _check(args)
    designs = [Design.read(p) for p in args.designs]
    names = {args.problem or d.problem for d in designs}
    if len(names) != 1:
        raise InputError(f"the designs name different problems ({', '.join(sorted(names))}); "
                         "compare designs of one problem")
    shipped = load_problem(names.pop())
    if shipped.loads is None:
        raise InputError(f"problem {shipped.name!r} has no [disturbance] and [outputs] "
                         "sections (docs/loads.md)")
    first = Path(args.designs[0])
    out = check_output_dir(args.out or (first if first.is_dir() else first.parent))
    if args.record:
        t, a = read_record(args.record)
        source = {"file": str(args.record)}
    else:
        t, a = synthetic_record(shipped.loads.disturbance, duration=args.duration, dt=args.dt,
                                seed=args.seed, envelope=env)
        source = {"synthetic": True, "seed": args.seed, "duration": args.duration,
                  "dt": args.dt, "envelope": env}
    labels = [f"{d.method} ({Path(p).name})" if sum(e.method == d.method for e in designs) > 1
              else d.method for p, d in zip(args.designs, designs, strict=True)]
    report, runs = compare_loads(shipped, [(lab, str(p), d) for lab, p, d in
                                           zip(labels, args.designs, designs, strict=True)],
                                 (t, a), source)
    png = plot_load_responses((t, a), runs, title=f"{shipped.name}: response to the load")
    md = "\n".join(format_table(report)) + "\n"
    paths = write_artefacts(out, {"loads.json": json_bytes(report), "loads.md": md,
                                  "loads.png": png})
    print(md, end="")
    print(f"wrote {paths['loads.json']}, {paths['loads.md'].name}, {paths['loads.png'].name}")
    return 0


#: The synthetic record of ``fsf-opt loads`` and ``bench --index disturbance`` by default.
DEFAULT_RECORD = {"seed": 0, "duration": 30.0, "dt": 0.01, "envelope": (2.0, 12.0, 0.3)}


def bench_loads(problem, designs: dict, rows: list[dict]) -> dict[str, bytes | str]:
    """``bench --index disturbance``: the loads table (``loads_NAME.md``) and plot
    (``loads_NAME.png``) of a problem's certified bench designs under the default record,
    with the bench rows' verdicts."""
    from fsf_opt.realised.ground_motion import synthetic_record
    from fsf_opt.realised.load_plot import plot_load_responses

    rec = DEFAULT_RECORD
    t, a = synthetic_record(problem.loads.disturbance, duration=rec["duration"], dt=rec["dt"],
                            seed=rec["seed"], envelope=rec["envelope"])
    verdict = {r["method"]: r for r in rows if r["problem"] == problem.name}
    entries = []
    for method, d in designs.items():
        v = verdict.get(method, {})
        info = dict(d.info, verification={k: {"verdict": v.get(k)} for k in ("ideal",
                                                                             "realised")})
        entries.append((method, "", d.with_(info=info)))
    report, runs = compare_loads(problem, entries, (t, a), dict(rec, synthetic=True))
    stem = problem.name.replace(":", "_")
    return {f"loads_{stem}.md": "\n".join(format_table(report)) + "\n",
            f"loads_{stem}.png": plot_load_responses((t, a), runs, title=f"{problem.name}: "
                                                     "response to the load")}


def compare_loads(problem, entries, record: tuple[np.ndarray, np.ndarray],
                  source: dict) -> tuple[dict, dict]:
    """Time histories of the uncontrolled structure and of every ``(label, path, design)``
    of ``entries`` under ``record``: ``(report, runs)``, the report as ``loads.json``
    holds it and the simulated responses by label."""
    from fsf_opt.commands.loads_report import stationary_summary
    from fsf_opt.model.loads import index_of, with_index
    from fsf_opt.realised.evaluate import lqr_bound
    from fsf_opt.realised.ground_motion import simulate_record
    from fsf_opt.realised.variants import design_realisation

    t, a = record
    runs = {"uncontrolled": simulate_record(problem, None, t, a)}
    free = _metrics(runs["uncontrolled"])
    report = {"problem": problem.name, "record": source, "uncontrolled": free, "designs": []}
    for label, path, d in entries:
        own = design_realisation(problem, d)
        runs[label] = simulate_record(own, d, t, a)
        m = _metrics(runs[label])
        verdicts = {k: v.get("verdict") for k, v in (d.info.get("verification") or {}).items()}
        st = stationary_summary(own, d)
        J_d, J_d_lqr = st["controlled"]["J_d"], lqr_bound(with_index(own, "disturbance"))
        report["designs"].append({
            "label": label, "design": path, "index": index_of(d.objective),
            "ratio_J": d.objective.get("ratio"), "J_d": J_d, "J_d_lqr": J_d_lqr,
            "ratio_J_d": J_d / J_d_lqr, "time_history": m, "ratios": _ratios(m, free),
            "verdicts": verdicts, "stationary": st["ratio"],
            "ideal_loop": _ideal_loop(problem, d, record, free)})
    return report, runs


def _ideal_loop(problem, design, record: tuple[np.ndarray, np.ndarray], free: dict) -> dict:
    """The exact fractional loop's time-history metrics and ratios under the record, or
    ``{"skipped": reason}`` where the forced ideal simulator does not apply (a large or
    non-diagonalisable loop, a non-uniform record)."""
    from fsf_opt._errors import SolverError
    from fsf_opt.realised.ground_motion import simulate_record_ideal

    try:
        m = _metrics(simulate_record_ideal(problem, design, *record))
    except SolverError as exc:
        return {"skipped": str(exc)}
    return {"time_history": m, "ratios": _ratios(m, free)}


def _record_text(source: dict) -> str:
    if "file" in source:
        return f"file {source['file']}"
    env = source.get("envelope")
    shape = "stationary" if env is None else (
        f"envelope (t/{env[0]:g})^2, 1 to {env[1]:g} s, exp(-{env[2]:g} (t - {env[1]:g}))")
    return (f"synthetic from the [disturbance] spectrum, seed {source['seed']}, "
            f"{source['duration']:g} s at dt {source['dt']:g} s, {shape}")


def format_table(report: dict) -> list[str]:
    """Markdown table: per design, max over outputs (drifts, displacements) and over
    accelerations of the peak and RMS ratios, the peak control force and the verdicts."""
    rows = [f"Problem `{report['problem']}`; record: {_record_text(report['record'])}.", "",
            "| method | designed for | J_d/J_d,lqr | peak drift/disp ratio | RMS drift/disp ratio "
            "| peak acc ratio | RMS acc ratio | stationary RMS drift/disp ratio | peak force "
            "| ideal loop: peak / RMS drift/disp ratio | ideal | realised |",
            "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]

    def worst(group: dict, m: str) -> str:
        vals = [v[m] for v in group.values()]
        return f"{max(vals):.3f}" if vals else "n/a"

    for d in report["designs"]:
        r = d["ratios"]
        st = d["stationary"]["outputs"]
        peak_f = max((v["peak"] for v in d["time_history"]["force"].values()), default=0.0)
        rows.append(f"| {d['label']} | {d['index']} | {d['ratio_J_d']:.4g} | "
                    f"{worst(r['outputs'], 'peak')} | {worst(r['outputs'], 'rms')} | "
                    f"{worst(r['acceleration'], 'peak')} | {worst(r['acceleration'], 'rms')} | "
                    f"{max(st.values()):.3f} | {peak_f:.4g} | {_ideal_cell(d, worst)} | "
                    f"{d['verdicts'].get('ideal', 'n/a')} | "
                    f"{d['verdicts'].get('realised', 'n/a')} |")
    rows += ["", "J_d/J_d,lqr: the stationary index under the load over its full-information "
             "H2 bound. Ratios are controlled / uncontrolled, the largest over the outputs of "
             "[outputs] (drifts and displacements) and over its absolute accelerations; peak "
             "force: the largest actuator force of the record. Ideal loop: the same ratios "
             "for the exact fractional loop on the full model (n/a where it is not "
             "simulated: more than 800 states or a non-uniform record)."]
    return rows


def _ideal_cell(entry: dict, worst) -> str:
    ideal = entry.get("ideal_loop") or {}
    if "ratios" not in ideal:
        return "n/a"
    r = ideal["ratios"]["outputs"]
    return f"{worst(r, 'peak')} / {worst(r, 'rms')}"
