"""``fsf-opt certify DESIGN_JSON``: certificates, report and pole map of a design."""

from __future__ import annotations

import argparse
import sys

from fsf_opt._io import check_output_dir
from fsf_opt.commands._checks import MAX_SAMPLES, check_float, check_int, check_scheduler
from fsf_opt.commands._design_file import check_rate_for, read_design
from fsf_opt.realised.variants import compare_realisations


def check_certify_options(args: argparse.Namespace) -> None:
    """Validate the options of ``certify`` before anything is computed."""
    from fsf_opt.model.perturb import check_percentage

    if args.robust not in (None, "problem"):  # "problem": the file's [uncertainty] box
        check_percentage(args.robust)
    check_int(args.samples, "--samples", 1, MAX_SAMPLES)
    check_int(args.seed, "--seed", 0)
    check_float(getattr(args, "robust_cpu", 60.0), "--robust-cpu", 1.0, 36000.0)
    check_scheduler(args.scheduler)
    if args.out:
        check_output_dir(args.out)


def run_certify(args: argparse.Namespace) -> int:
    """CLI handler: 0 when every requested loop is certified, 1 otherwise."""
    from verification.design import certify_design
    from verification.report import write_report

    check_certify_options(args)
    design_file, design, shipped, problem = read_design(args.design, args.problem)
    out = check_output_dir(args.out or design_file.parent)
    if getattr(args, "loop", None) == "sampled" and getattr(args, "rate", None) is not None:
        check_rate_for(problem, args.rate)
    progress = None if args.quiet else (
        lambda msg: print(f"  {msg}", file=sys.stderr, flush=True))
    cert = certify_design(problem, design, loop=args.loop, robust=args.robust,
                          samples=args.samples, seed=args.seed, scheduler=args.scheduler,
                          progress=progress, sampled=_sampled_options(args),
                          min_damping=getattr(args, "min_damping", None),
                          robust_cpu=getattr(args, "robust_cpu", 60.0))
    if args.loop in ("realised", "both"):
        from fsf_opt.model.loads import index_of, with_index

        index = index_of(design.objective)  # J/J_lqr of the index the design was made for
        cert = _with_realisations(cert, with_index(shipped, index), with_index(problem, index),
                                  design)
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


def _with_realisations(cert, shipped, problem, design):
    """``cert`` with a finding on the design's ``J/J_lqr`` and stability across realisations
    (:func:`fsf_opt.realised.variants.compare_realisations`)."""
    import dataclasses

    from fsf_opt.realised.variants import dependence_verdict, describe_variant

    s = compare_realisations(shipped, design, own=problem)
    parts = [f"{r['name']} [{r['band'][0]:.4g}, {r['band'][1]:.4g}] rad/s x {r['sections']}: "
             f"{describe_variant(r)}" for r in s["variants"]]
    verdict = dependence_verdict(s).replace("realisation-dependent", "REALISATION-DEPENDENT")
    listed = f" ({'; '.join(parts)})" if parts else ""
    finding = f"Across realisations of the fractional channels{listed}: {verdict}."
    return dataclasses.replace(cert, findings=tuple(cert.findings) + (finding,),
                               meta=dict(cert.meta, realisations=s))
