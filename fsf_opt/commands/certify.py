"""``fsf-opt certify DESIGN_JSON``: certificates, report and pole map of a design."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from fsf_opt.fractional.design import Design
from fsf_opt.model.problem import load_problem


def run_certify(args: argparse.Namespace) -> int:
    """CLI handler: 0 when every requested loop is certified, 1 otherwise."""
    from verification.design import certify_design
    from verification.report import write_report

    path = Path(args.design)
    design = Design.read(path)
    problem = load_problem(args.problem or design.problem)
    progress = lambda msg: print(f"  {msg}", file=sys.stderr, flush=True)  # noqa: E731
    cert = certify_design(problem, design, loop=args.loop, robust=args.robust,
                          samples=args.samples, seed=args.seed, scheduler=args.scheduler,
                          progress=progress, sampled=_sampled_options(args),
                          min_damping=getattr(args, "min_damping", None))
    design_file = path if path.is_file() else path / "design.json"
    out = Path(args.out) if args.out else design_file.parent
    paths = write_report(cert, out, design_path=str(design_file))
    head = f"{problem.name} ({design.method}): {cert.verdict.upper()}"
    if cert.robust is not None and cert.verdict == "certified":
        head += f" (nominal); robustness over the vertices: {cert.robust.verdict.upper()}"
    if cert.robust_box is not None:
        head += f"; robust over the box: {cert.robust_box['verdict'].upper()}"
    print(head)
    for f in cert.findings:
        print(f"  - {f}")
    print(f"  wrote {paths['json']}, {paths['markdown']}, {paths['plot']}")
    return 0 if cert.verdict == "certified" else 1


def _sampled_options(args: argparse.Namespace) -> dict | None:
    """``certify_design(sampled=...)`` from ``--rate/--discretise/--memory/--delay``."""
    if getattr(args, "loop", None) != "sampled":
        return None
    return {"rate": getattr(args, "rate", None), "method": getattr(args, "discretise", "tustin"),
            "memory": getattr(args, "memory", None), "delay": bool(getattr(args, "delay", False))}
