"""``fsf-opt bench``: thesis transform vs optimised design vs full-state LQR, side by side.

One row per problem and method (``lqr``, ``reduced`` where the problem defines a
reduced-state sensor set, ``transform``, ``nlp``): channels and sensors, the
realised-loop ``J / J_lqr``, the ideal- and realised-loop verdicts and margins on
the full model, the worst unstable mode, and the design and certification wall
times.  Written as ``bench.md``, ``bench.csv``, ``bench.json``, ``bench.png`` and one
``responses_PROBLEM.png`` per problem with certified designs; response plots an earlier
bench left in the folder are removed with the same replacement.

``--scale`` measures design and certification time against model size on the
structure families (``cantilever_beam:N``, ``pad_chain:N``) and fits the empirical
growth exponent ``t ~ size^k`` (``scale.*`` files).
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import time
from pathlib import Path

import numpy as np

from fsf_opt._errors import FsfError, InputError
from fsf_opt._io import check_output_dir, json_bytes, stale_names, to_jsonable, write_set
from fsf_opt.commands._checks import check_scheduler
from fsf_opt.commands._progress import ProgressBar

DEFAULT_PROBLEMS = ("two_dof", "two_dof_viscoelastic", "abe_beam")
METHODS = ("lqr", "reduced", "transform", "nlp", "nlp-robust")
COLUMNS = ("problem", "method", "sensors", "channels", "ratio", "ideal", "ideal_margin_rad",
           "realised", "realised_decay", "worst_mode", "robust", "truth", "design_s",
           "design_cpu_s", "certify_s", "certify_cpu_s", "note")
#: CPU seconds per loop of the box certificate in a bench row (``robust``, ``truth``);
#: an ``nlp-robust`` row keeps its own design certificate (the method's default budget).
BENCH_ROBUST_CPU = 30.0


def applicable_methods(problem) -> list[str]:
    """The methods that apply to a problem (``reduced`` needs ``baseline.reduced_sensors``,
    ``nlp-robust`` an ``[uncertainty]`` box)."""
    unc = getattr(problem, "uncertainty", None)
    return [m for m in METHODS
            if (m != "reduced" or problem.baseline.get("reduced_sensors"))
            and (m != "nlp-robust" or (unc is not None and bool(unc.parameters)))]


def bench_row(problem, method: str, scheduler: str | None = None
              ) -> tuple[dict, object | None]:
    """Design with ``method`` (its sweeps on ``scheduler``) and certify both loops; failures
    become rows, not crashes.

    Returns the row and the design (``None`` if the design failed)."""
    from fsf_opt.model.loads import initial_view
    from fsf_opt.optimise.methods import make_design
    from verification.design import certify_design

    row: dict = {"problem": problem.name, "method": method}
    t0, c0 = time.perf_counter(), time.process_time()
    from fsf_opt.commands.robust_design import make_robust_design, robust_columns

    try:
        if method == "nlp-robust":
            design = make_robust_design(problem, "problem", scheduler=scheduler)
        else:
            design = make_design(problem, method, scheduler=scheduler)
    except FsfError as exc:
        row.update(design_s=time.perf_counter() - t0, design_cpu_s=time.process_time() - c0,
                   note=f"design failed: {exc}")
        return row, None
    t1, c1 = time.perf_counter(), time.process_time()
    cert = certify_design(initial_view(problem), design, loop="both")  # the loop, no load
    ideal, real = cert.loops["ideal"], cert.loops["realised"]
    modes = [dict(m, loop=k) for k, ms in cert.unstable_modes.items() for m in ms]
    worst = max(modes, key=lambda m: m["growth_rate"]) if modes else None
    reg = real.details.get("regional", {}).get("decay_rate", {})
    row.update(
        sensors=len({c.dof for c in design.channels}),
        channels=" ".join(f"{c.dof}:{c.order}" for c in design.channels),
        ratio=design.objective.get("ratio"),
        ideal=cert.loop_verdict("ideal"), ideal_margin_rad=ideal.margin_rad,
        realised=cert.loop_verdict("realised"),
        realised_decay=reg.get("eigen") if isinstance(reg, dict) else None,
        worst_mode=(f"{worst['loop']}: s={worst['s_real']:+.3g}{worst['s_imag']:+.5g}i "
                    f"(FE mode {worst['nearest_fe_mode']})") if worst else _counted(cert),
        design_s=t1 - t0, design_cpu_s=c1 - c0,
        note=_note(design),
    )
    row.update(robust_columns(problem, design, max_cpu=BENCH_ROBUST_CPU))
    row["certify_s"] = time.perf_counter() - t1
    row["certify_cpu_s"] = time.process_time() - c1
    row["stable"] = ideal.verdict == "certified" and real.verdict == "certified"
    return row, design


def _counted(cert) -> str:
    """Unstable loops certified without eigenvalues (the modal Nyquist count): how many
    poles the argument principle counts in the right half plane."""
    out = []
    for name, c in cert.loops.items():
        n = c.checks.get("winding_count_rhp")
        if c.verdict == "unstable" and isinstance(n, int) and n > 0:
            out.append(f"{name}: {n} unstable poles (argument-principle count)")
    return "; ".join(out)


def _note(design) -> str:
    info = design.info
    if design.method == "nlp" and isinstance(info.get("integer_only"), dict):
        r = info["integer_only"].get("ratio")
        on = f" (on the {info['integer_only']['on']})" if info["integer_only"].get("on") else ""
        return f"integer channels only: ratio {r:.6g}{on}" if isinstance(r, float) else ""
    if "retained_modes" in info:
        return f"retains {info['retained_modes']} modes"
    return ""


def _fmt(v) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        if np.isnan(v):
            return "n/a"
        if not np.isfinite(v):
            return "inf" if v > 0 else "-inf"
        return f"{v:.6g}" if abs(v) >= 1e-3 or v == 0 else f"{v:.3e}"
    return str(v)


def markdown_table(rows: list[dict]) -> str:
    """The comparison table in Markdown."""
    head = ["problem", "method", "sensors", "J/J_lqr", "ideal loop", "margin (rad)",
            "realised loop", "decay (1/s)", "worst unstable mode", "robust", "truth",
            "design (s)", "design CPU (s)", "certify (s)", "certify CPU (s)"]
    keys = ["problem", "method", "sensors", "ratio", "ideal", "ideal_margin_rad", "realised",
            "realised_decay", "worst_mode", "robust", "truth", "design_s", "design_cpu_s",
            "certify_s", "certify_cpu_s"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        lines.append("| " + " | ".join(_fmt(r.get(k)) for k in keys) + " |")
    notes = [f"- {r['problem']} / {r['method']}: {r['note']}" for r in rows if r.get("note")]
    chans = [f"- {r['problem']} / {r['method']}: `{r['channels']}`" for r in rows
             if r.get("channels") and r["method"] != "lqr"]
    return "\n".join(lines + ["", "Channels:", *chans, "", "Notes:", *notes]) + "\n"


def _csv(rows: list[dict]) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=COLUMNS, extrasaction="ignore")
    w.writeheader()
    for r in rows:
        w.writerow({k: _fmt(r.get(k)) for k in COLUMNS})
    return buf.getvalue()


def bench_plot(rows: list[dict]) -> bytes:
    """Bar chart of the excess cost ``J/J_lqr - 1`` per problem and method (log scale).

    Full-state LQR is the reference (excess 0) and is not drawn; a design whose
    ideal or realised loop is not certified is marked "unstable" instead of a bar.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.patches import Patch

    # one colour per method; slots and legend entries only for methods that have a row
    shown = [m for m in METHODS if m != "lqr" and any(r["method"] == m for r in rows)]
    probs = list(dict.fromkeys(r["problem"] for r in rows))
    fig = Figure(figsize=(9, 4.2), dpi=110)
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    width = 0.8 / max(len(shown), 1)
    floor = 1e-7
    palette = {"reduced": "tab:orange", "transform": "tab:green", "nlp": "tab:blue",
               "nlp-robust": "tab:red"}
    spare = iter(["tab:purple", "tab:brown", "tab:olive", "tab:cyan"])
    colors = {m: palette.get(m) or next(spare, "tab:gray") for m in shown}
    for j, m in enumerate(shown):
        xs, ys = [], []
        for i, p in enumerate(probs):
            r = next((r for r in rows if r["problem"] == p and r["method"] == m), None)
            if r is None:
                continue
            x = i + (j - (len(shown) - 1) / 2) * width
            ratio = r.get("ratio")
            if not r.get("stable") or ratio is None or not np.isfinite(ratio):
                ax.text(x, floor * 1.5, "unstable" if r.get("ideal") else "failed",
                        rotation=90, ha="center", va="bottom", fontsize=8,
                        color=colors[m], fontweight="bold")
                continue
            xs.append(x)
            ys.append(max(ratio - 1, floor))
        if xs:
            ax.bar(xs, ys, width, color=colors[m])
    ax.set_yscale("log")
    ax.set_ylim(floor, 10)
    ax.set_xticks(range(len(probs)), probs)
    ax.set_ylabel("excess cost J/J_lqr - 1 (realised loop)")
    ax.set_title("fsf-opt bench: excess cost over full-state LQR (lower is better)")
    if shown:
        ax.legend(handles=[Patch(color=colors[m], label=m) for m in shown], fontsize=8)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    return buf.getvalue()


def run_rows(problems: list[str], *, progress: bool = True, plots: dict | None = None,
             scheduler: str | None = None, index: str = "initial") -> list[dict]:
    """Every (problem, method) row, with a progress bar; with a dict ``plots``, also the
    time-response plot of each problem's certified designs (``responses_PROBLEM.png``:
    PNG bytes added to ``plots``; with ``index = "disturbance"`` also their load table and
    plot, ``loads_PROBLEM.md``, ``loads_PROBLEM.png``)."""
    import tempfile

    from fsf_opt.model.loads import with_index
    from fsf_opt.model.problem import load_problem

    loaded = [with_index(load_problem(p), index) for p in problems]
    jobs = [(p, m) for p in loaded for m in applicable_methods(p)]
    bar = ProgressBar(len(jobs), "bench", enabled=progress)
    rows = []
    designs: dict = {}
    for p, m in jobs:
        row, design = bench_row(p, m, scheduler)
        rows.append(row)
        if design is not None and row.get("stable"):
            designs.setdefault(p.name, (p, {}))[1][m] = design
        bar.step(f"{p.name} {m}")
    if plots is not None:
        for name, (p, ds) in designs.items():
            fname = f"responses_{name.replace(':', '_')}.png"
            with tempfile.TemporaryDirectory() as tmp:  # rendered aside, written with the set
                plots[fname] = response_plot(p, ds, Path(tmp) / fname).read_bytes()
            for r in rows:
                if r["problem"] == name:
                    r["responses_png"] = fname
            if index == "disturbance":
                from fsf_opt.commands.loads import bench_loads

                plots.update(bench_loads(p, ds, rows))
    return rows


def response_plot(problem, designs: dict, path: Path) -> Path:
    """Realised-loop responses to a unit force impulse at the first actuator, for each
    certified design, against full-state LQR (displacement, velocity, control effort)."""
    from fsf_opt.realised.response_plot import plot_responses
    from fsf_opt.realised.simulate import simulate_structure_realised

    s = problem.structure
    v0 = np.linalg.solve(s.M, s.D[:, 0])
    lqr = designs.get("lqr")
    decay = 1.0
    if lqr is not None:
        from fsf_opt.realised.evaluate import realised_loop

        ev = np.linalg.eigvals(realised_loop(problem, lqr.channels).closed(lqr.gain))
        slow = np.sort(np.abs(ev.real[ev.real < 0]))
        decay = float(slow[0]) if slow.size else 1.0
    t = np.linspace(0.0, min(5.0 / decay, 200.0), 1501)
    results = {m: simulate_structure_realised(problem, d, np.zeros(s.n_dof), v0, t,
                                              history="rest") for m, d in designs.items()}
    return plot_responses(results, path, reference="lqr",
                          title=f"{problem.name}: unit impulse at {s.actuator_labels[0]} "
                                "(realised loops)")


def run_bench(args: argparse.Namespace) -> int:
    """CLI handler for ``fsf-opt bench``."""
    out = check_output_dir(args.out)
    check_scheduler(args.scheduler)
    if getattr(args, "scale", False):
        from fsf_opt.commands.scale import run_scale

        if args.scheduler is not None:
            raise InputError("`--scheduler` does not apply to `bench --scale` (it runs no "
                             "sweeps)")

        return run_scale(args)
    if args.sizes is not None:
        raise InputError("`--sizes` applies to `bench --scale` only")
    if getattr(args, "nlp_max_dof", None) is not None:
        raise InputError("`--nlp-max-dof` applies to `bench --scale` only")
    t0 = time.perf_counter()
    plots: dict = {}
    index = getattr(args, "index", "initial")
    rows = run_rows(list(args.problems) or list(DEFAULT_PROBLEMS),
                    progress=not getattr(args, "quiet", False), plots=plots,
                    scheduler=args.scheduler, index=index)
    wall = time.perf_counter() - t0
    table = markdown_table(rows)
    names = " ".join(args.problems) or "(default: " + ", ".join(DEFAULT_PROBLEMS) + ")"
    flag = " --index disturbance" if index == "disturbance" else ""
    header = (f"# fsf-opt bench\n\nCommand: `fsf-opt bench {' '.join(args.problems)}{flag}` "
              f"{'' if args.problems else names}; total wall time {wall:.1f} s.\n\n")
    table += "".join(f"\n## Loads: {k[6:-3]}\n\n{plots.pop(k)}" for k in sorted(plots)
                     if k.startswith("loads_") and k.endswith(".md"))
    written = write_bench(out, {"bench.md": header + table, "bench.csv": _csv(rows),
                                "bench.json": json_bytes({"rows": rows, "wall_s": wall}),
                                "bench.png": bench_plot(rows), **plots})
    print(table)
    print(f"{written.wrote_line()} ({wall:.1f} s)")
    return 0


def write_bench(out: Path, files: dict):
    """Write a bench's set (``bench.*`` and its ``responses_*.png``) into ``out``, removing
    in the same replacement the response plots an earlier bench there wrote and this one
    does not (:func:`fsf_opt._io.stale_names`); returns the :class:`~fsf_opt._io.ArtefactSet`."""
    return write_set(out, files, stale=stale_names(out, "bench", files))


def load_rows(path: str | Path) -> list[dict]:
    """Rows of a ``bench.json``."""
    return to_jsonable(json.loads(Path(path).read_text())["rows"])
