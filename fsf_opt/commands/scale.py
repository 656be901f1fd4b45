"""``fsf-opt bench --scale``: time against model size on the structure families.

For each family size the thesis transform is designed (``design_s``), its
realised-loop index is evaluated (``objective_s``: the Lyapunov equation of the
design and the CARE of the ``J_lqr`` bound, skipped above
:data:`MAX_REALISED_STATES`), and its ideal loop is certified on the full model
(``certify_s``); up to :data:`MAX_NLP_DOF` DOFs (``--nlp-max-dof`` to change it, e.g.
402 for the NLP exponent up to ``cantilever_beam:200``) the NLP design
(``fsf-opt design --method nlp``, ``nlp_s``) is run as well.  Every stage has its wall
time (``*_s``) and its CPU time (``*_cpu_s``, ``time.process_time``: on a shared
machine the wall time measures the neighbours).  The empirical growth exponent ``k``
of ``t ~ n^k`` (``n`` the ideal-loop state dimension) is fitted by least squares on the
log-log points above 0.05 s.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from fsf_opt._errors import FsfError, InputError
from fsf_opt._io import json_bytes, write_artefacts
from fsf_opt.commands._checks import parse_sizes

FAMILIES = {"cantilever_beam": (10, 20, 40, 80, 120, 200),
            "pad_chain": (5, 10, 20, 40, 80, 160, 320, 500)}
#: Above this many realised-loop states the index evaluation is skipped (CARE cost).
MAX_REALISED_STATES = 700
#: Largest model (DOFs) on which the NLP design is timed: cantilever_beam:50 (102 DOFs)
#: costs about 1 CPU minute, and the time grows roughly with the square of the states.
MAX_NLP_DOF = 110
STAGES = ("design_s", "objective_s", "certify_s", "nlp_s")
CPU_STAGES = tuple(st[:-2] + "_cpu_s" for st in STAGES)


def _timed(row: dict, stage: str, fn):
    """``fn()``, with its wall and CPU seconds in ``row[stage]``, ``row[stage_cpu]``."""
    t0, c0 = time.perf_counter(), time.process_time()
    out = fn()
    row[stage] = time.perf_counter() - t0
    row[stage[:-2] + "_cpu_s"] = time.process_time() - c0
    return out


def scale_point(family: str, size: int, nlp_max_dof: int = MAX_NLP_DOF) -> dict:
    """Time the stages at one size (the NLP design up to ``nlp_max_dof`` DOFs)."""
    from fsf_opt.model.problem import load_problem
    from fsf_opt.realised.evaluate import objective, realised_loop
    from fsf_opt.thesis.baseline import transform_baseline
    from verification.design import certify_design

    p = load_problem(f"{family}:{size}")
    row: dict = {"family": family, "size": size, "dof": p.structure.n_dof}
    design = _timed(row, "design_s", lambda: transform_baseline(p).design)
    n_real = realised_loop(p, design.channels).A.shape[0]
    row["realised_states"] = n_real
    if n_real <= MAX_REALISED_STATES:
        row["ratio"] = _timed(row, "objective_s", lambda: objective(p, design))["ratio"]
    cert = _timed(row, "certify_s", lambda: certify_design(p, design, loop="ideal"))
    row["ideal_states"] = int(cert.loops["ideal"].eigenvalues.size)
    row["ideal"] = cert.verdict
    row["method"] = cert.loops["ideal"].method
    if p.structure.n_dof <= nlp_max_dof:
        from fsf_opt.optimise.design_search import optimise_design

        nlp = _timed(row, "nlp_s", lambda: optimise_design(p))
        row["nlp_ratio"] = nlp.info["ratio"]
    return row


def growth_exponent(ns: list[float], ts: list[float]) -> float | None:
    """Least-squares slope of ``log t`` against ``log n`` over points with ``t > 0.05``."""
    pts = [(n, t) for n, t in zip(ns, ts, strict=True) if t is not None and t > 0.05]
    if len(pts) < 2:
        return None
    x, y = np.log([p[0] for p in pts]), np.log([p[1] for p in pts])
    return float(np.polyfit(x, y, 1)[0])


def _fit(rows: list[dict], family: str, stage: str) -> float | None:
    """Growth exponent of one stage; for ``certify_s`` only over the sizes decided by the
    same method as the largest one (small loops use the generic SDP, large ones the modal
    blocks: mixing them would fit two algorithms)."""
    rs = [r for r in rows if r["family"] == family and r.get(stage) is not None]
    if stage.startswith("certify") and rs:
        rs = [r for r in rs if r.get("method") == rs[-1].get("method")]
    return growth_exponent([r["ideal_states"] for r in rs], [r[stage] for r in rs])


def _plot(rows: list[dict]) -> bytes:
    import io

    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8, 4.5), dpi=110)
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    styles = {"design_s": "o-", "objective_s": "s--", "certify_s": "^-", "nlp_s": "d-"}
    for fam in dict.fromkeys(r["family"] for r in rows):
        rs = [r for r in rows if r["family"] == fam]
        for st in STAGES:
            pts = [(r["ideal_states"], r[st]) for r in rs if r.get(st) is not None]
            if pts:
                ax.loglog(*zip(*pts, strict=True), styles[st], label=f"{fam}: {st[:-2]}")
    ax.set_xlabel("ideal-loop states (2 n N)")
    ax.set_ylabel("wall time (s)")
    ax.set_title("fsf-opt scale: transform design, index, ideal certificate, NLP design")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    return buf.getvalue()


def run_scale(args: argparse.Namespace) -> int:
    """CLI handler for ``fsf-opt bench --scale``."""
    from fsf_opt.commands._progress import ProgressBar

    fams = list(args.problems) or list(FAMILIES)
    for f in fams:
        if f not in FAMILIES:
            raise InputError(f"--scale takes the families {', '.join(FAMILIES)}; got {f!r}")
    from fsf_opt.model.problem import family_bounds

    sizes = parse_sizes(args.sizes, {f: family_bounds(f) for f in fams})
    nlp_max = getattr(args, "nlp_max_dof", None)
    nlp_max = MAX_NLP_DOF if nlp_max is None else nlp_max
    if isinstance(nlp_max, bool) or not isinstance(nlp_max, int) or nlp_max < 0:
        raise InputError(f"`--nlp-max-dof` must be an integer >= 0; got {nlp_max!r}")
    jobs = [(f, n) for f in fams for n in (sizes or FAMILIES[f])]
    bar = ProgressBar(len(jobs), "scale", enabled=not getattr(args, "quiet", False))
    rows = []
    for f, n in jobs:
        try:
            rows.append(scale_point(f, n, nlp_max))
        except FsfError as exc:
            rows.append({"family": f, "size": n, "note": f"failed: {exc}"})
        bar.step(f"{f}:{n}")
    fits = {f: {st: _fit(rows, f, st) for st in STAGES + CPU_STAGES} for f in fams}
    out = Path(args.out)
    lines = ["| family | size | DOF | ideal states | realised states | design (s, cpu) | "
             "index (s, cpu) | certify (s, cpu) | nlp (s, cpu) | nlp J/J_lqr | ideal verdict | "
             "decided by |", "|" + "---|" * 12]
    for r in rows:
        lines.append("| " + " | ".join(str(x) for x in (
            r["family"], r["size"], r.get("dof", ""), r.get("ideal_states", ""),
            r.get("realised_states", ""), *(_tc(r, st) for st in STAGES),
            _t(r.get("nlp_ratio")), r.get("ideal", r.get("note", "")),
            r.get("method", ""))) + " |")
    lines += ["", "Empirical growth exponents k (t ~ n^k, n = ideal-loop states; wall and CPU; "
              f"nlp only up to {nlp_max} DOFs):", ""]
    for f, d in fits.items():
        lines.append(f"- {f}: " + ", ".join(f"{st[:-2]} {_k(k)}" for st, k in d.items()))
    text = "\n".join(lines) + "\n"
    write_artefacts(out, {"scale.md": "# fsf-opt scale\n\n" + text,
                          "scale.json": json_bytes({"rows": rows, "growth_exponents": fits}),
                          "scale.png": _plot(rows)})
    print(text)
    print(f"wrote {out / 'scale.md'}, scale.json, scale.png")
    return 0


def _tc(r: dict, stage: str) -> str:
    w, c = r.get(stage), r.get(stage[:-2] + "_cpu_s")
    return "" if w is None else f"{w:.3g}, {c:.3g}"


def _t(v) -> str:
    return "" if v is None else f"{v:.3g}"


def _k(k) -> str:
    return "n/a" if k is None else f"{k:.2f}"
