"""The robust certificate of a design over a parameter box (``--robust``).

For each loop (ideal, realised; and the same on the truth model) the verdict is

* **robust** -- proved over the whole box (:func:`verification.box._robust_box.prove_box`)
  that every eigenvalue lies in the stable region *with* the damping floor; sub-boxes
  the eigenvalue box proof leaves with sets only near the origin are completed by the
  frequency-domain segment proof of :mod:`verification.box._box_hybrid` on the realised
  loops (``method`` says which decided the loop; both run within the loop's one CPU
  budget; the ideal loops keep the eigenvalue box proof alone);
* **marginal** -- proved robustly stable, but the floor is not met everywhere (a point
  below it was found) or could not be proved;
* **not robust** -- a parameter point where the exact eigen test (Matignon 1996) finds
  an unstable eigenvalue, found by :func:`verification.box._worst_case.worst_case`;
* **inconclusive** -- neither a proof nor an unstable point within the budget; the
  unproved sub-boxes are listed.

"robust" is never given for a box with an unstable point: the proof covers every
point of the box (rigorous bounds, :mod:`verification.box._box_bound`).  Monte-Carlo samples
are added as evidence only.
"""

from __future__ import annotations

import time

import numpy as np

from fsf_opt.fractional.design import Design
from fsf_opt.model.problem import Problem
from fsf_opt.model.uncertainty import Uncertainty

from ..box import AffineLoop, angle_margin, loops_for, prove_box, required_angle, worst_case


def _damping_of(theta: float, kind: str, order: float) -> float:
    """Least physical damping ratio implied by ``|arg lambda| >= theta``."""
    if not np.isfinite(theta):
        return float("nan")
    phys = theta / order if kind == "ideal" else theta
    return float(np.sin(min(phys, np.pi) - np.pi / 2))


def _search(loop: AffineLoop, lo, hi, names: tuple, floor: float, seed: int
            ) -> tuple:
    """The worst-case search: ``(wc, point, out)`` with the record's first fields."""
    wc = worst_case(loop, lo, hi, seed=seed)
    point = dict(zip(names, (float(x) for x in wc.q), strict=True))
    theta0 = required_angle(loop.kind, loop.order, 0.0)
    out = {"worst_point": point, "worst_margin_rad": wc.margin_rad,
           "worst_damping": _damping_of(wc.margin_rad + theta0, loop.kind, loop.order),
           "search_evaluations": wc.evaluations, "floor": floor}
    return wc, point, out


def _refuted(loop: AffineLoop, wc, point: dict, out: dict, t0: float) -> dict | None:
    """The "not robust" record when the exact eigen test confirms the search's point."""
    from ..eigen import eigen_test

    if wc.margin_rad >= 0:
        return None
    rep = eigen_test(loop.matrix(wc.q), loop.order)
    if rep.stable:
        return None
    n = round(1 / loop.order) if loop.kind == "ideal" else 1
    s = complex(wc.eigenvalue) ** n
    out.update(verdict="not robust", unstable_pole={"s_real": s.real, "s_imag": abs(s.imag)},
               cpu_s=time.process_time() - t0,
               reason=f"unstable at {_point_text(point)} (exact eigen test)")
    return out


def loop_verdict(loop: AffineLoop, lo: np.ndarray, hi: np.ndarray, names: tuple, *,
                 floor: float, max_cpu: float, max_boxes: int, seed: int = 0) -> dict:
    """Robust verdict of one affine loop over ``[lo, hi]`` (module docstring)."""
    t0 = time.process_time()
    wc, point, out = _search(loop, lo, hi, names, floor, seed)
    refuted = _refuted(loop, wc, point, out, t0)
    if refuted is not None:
        return refuted
    theta0 = required_angle(loop.kind, loop.order, 0.0)
    theta_f = required_angle(loop.kind, loop.order, floor)
    target = theta_f if wc.margin_rad + theta0 >= theta_f else theta0
    res = prove_box(loop, lo, hi, target, max_boxes=max_boxes,
                    max_cpu=max(1.0, max_cpu - (time.process_time() - t0)),
                    hybrid=loop.kind == "realised")
    hyb = res.hybrid or {}
    method = (f"eigenvalue box proof with a frequency-domain segment proof on "
              f"{hyb['boxes']} sub-box(es) (|s| <= {hyb['radius']:.4g}, "
              f"{hyb['cells']} pencil cells)" if hyb.get("boxes")
              else "eigenvalue box proof")
    out.update(method=method, freq_boxes=hyb.get("boxes", 0),
               freq_cells=hyb.get("cells", 0), freq_radius=hyb.get("radius", 0.0))
    out.update(boxes=res.boxes, boxes_proved=res.proved_boxes,
               proved_fraction=res.proved_fraction,
               proved_damping=_damping_of(res.min_angle, loop.kind, loop.order)
               if res.proved else None,
               proved_margin_rad=(res.min_angle - theta0) if res.proved else None,
               remaining=[{"low": lo_.tolist(), "high": hi_.tolist()}
                          for lo_, hi_ in res.remaining[:10]],
               n_remaining=len(res.remaining))
    if res.proved:
        verdict = "robust" if target == theta_f else "marginal"
        why = (f"{method}, proved on {res.proved_boxes} sub-box(es): every pole damped "
               f"at least "
               f"{out['proved_damping']:.3g}" + ("" if verdict == "robust" else
                f"; below the floor {floor:.3g} at {_point_text(point)} "
                f"(damping {out['worst_damping']:.3g})"))
    else:
        verdict = "inconclusive"
        why = f"{method}: {res.reason}"
    out.update(verdict=verdict, reason=why, cpu_s=time.process_time() - t0)
    return out


def lowrank_verdict(problem: Problem, design: Design, unc: Uncertainty, loop: AffineLoop,
                    *, floor: float, max_cpu: float, seed: int = 0, progress=None
                    ) -> dict | None:
    """Robust verdict of a beam-like loop by the frequency-domain low-rank box proof
    (:mod:`verification.lowrank._lowrank_proof`), or ``None`` when that proof does not apply.

    The box is proved at the floor (robust: the proof covers every point, so no search
    is needed); failing that the worst-case search runs (a point where the exact eigen
    test finds an unstable pole makes the loop "not robust"; a point below the floor
    asks for the proof at damping 0: marginal, stable but below the floor)."""
    from ..lowrank import lowrank_loop, not_applicable, prove_lowrank
    from ..nyquist import modal_data

    t0 = time.process_time()
    data = modal_data(problem)
    if not_applicable(problem, unc, floor, data) is not None:
        return None
    lr = lowrank_loop(problem, design, unc, loop.kind, data)
    left = lambda: max(1.0, max_cpu - (time.process_time() - t0))  # noqa: E731
    method = "frequency-domain low-rank box proof (scaled time)"
    res = prove_lowrank(lr, floor, max_cpu=left(), progress=progress)
    verdict, out = None, {"floor": floor, "method": method}
    if res.proved:
        verdict = "robust"              # no search needed: the proof covers every point
    else:
        wc, point, out = _search(loop, *unc.box(), unc.names, floor, seed)
        out["method"] = method
        refuted = _refuted(loop, wc, point, out, t0)
        if refuted is not None:
            return refuted
        if floor > 0 and out["worst_damping"] < floor:
            stab = prove_lowrank(lr, 0.0, max_cpu=left(), progress=progress)
            verdict = "marginal" if stab.proved else None
            res = stab if stab.proved else res
    out.update(proof=res.to_dict(), lowrank_checks=lr.checks, boxes=res.tested,
               boxes_proved=res.cells, n_remaining=0 if res.proved else len(res.remaining),
               proved_damping=float(np.sin(res.delta)) if res.proved else None,
               proved_margin_rad=None, remaining=[], cpu_s=time.process_time() - t0)
    cells = f"{res.cells} cells (segment x sub-box), tail |s| >= {res.R:.4g}"
    if verdict == "robust":
        why = (f"{out['method']}, proved on {cells}: every pole damped at least "
               f"{floor:.3g} (the floor) over the whole box")
    elif verdict == "marginal":
        why = (f"{out['method']}: stable over the whole box ({cells}); below the floor "
               f"{floor:.3g} at {_point_text(point)} (damping {out['worst_damping']:.3g})")
    else:
        verdict = "inconclusive"
        why = f"{out['method']}: {res.reason}"
    out.update(verdict=verdict, reason=why)
    return out


def _point_text(point: dict) -> str:
    return ", ".join(f"{k} = {v:.5g}" for k, v in point.items())


def _mc_chunk(task: tuple) -> np.ndarray:
    """Angular margins of one chunk of Monte-Carlo points (a :func:`run_sweep` task)."""
    loop, qs = task
    return np.array([angle_margin(loop.matrix(q), loop.kind, loop.order)[0] for q in qs])


def monte_carlo(loops: dict[str, AffineLoop], lo, hi, samples: int, seed: int, *,
                scheduler: str | None = None, chunks: int = 16) -> dict:
    """Exact eigen tests at ``samples`` seeded uniform points (evidence, not a proof).

    The points are drawn up front from one seeded generator and evaluated in ``chunks``
    independent tasks on Dask (:func:`fsf_opt.optimise.sweep.run_sweep`, ``scheduler``
    as there: local threads by default, ``"serial"`` for a plain loop), so the counts do
    not depend on the scheduler.
    """
    from fsf_opt.optimise.sweep import run_sweep

    rng = np.random.default_rng(seed)
    qs = rng.uniform(lo, hi, size=(samples, len(lo)))
    parts = [p for p in np.array_split(qs, max(1, min(chunks, samples))) if len(p)]
    out = {}
    for name, loop in loops.items():
        m = np.concatenate(run_sweep(_mc_chunk, [(loop, p) for p in parts],
                                     scheduler=scheduler))
        out[name] = {"samples": samples, "seed": seed, "n_unstable": int(np.sum(m <= 0)),
                     "worst_margin_rad": float(m.min()),
                     "evidence": "sampled eigen tests (not a certificate)"}
    return out


def robust_table(rob: dict) -> list[str]:
    """Markdown table of the box results: loop, verdict, boxes proved / left, least
    proved damping, CPU s."""
    lines = ["| loop | verdict | boxes proved | boxes left | least proved damping | CPU s |",
             "| --- | --- | --- | --- | --- | --- |"]
    for name, v in rob["loops"].items():
        left = v.get("n_remaining", 0) or 0
        proved = v.get("boxes_proved", "-")
        pd = v.get("proved_damping")
        lines.append(f"| {name} | {v['verdict']} | {proved} | {left} | "
                     f"{'-' if pd is None else f'{pd:.4g}'} | {v['cpu_s']:.1f} |")
    return lines


def robust_certificate(problem: Problem, design: Design, unc: Uncertainty, loop: str, *,
                       floor: float, max_cpu: float = 60.0, max_boxes: int = 20000,
                       samples: int = 0, seed: int = 0, truth: bool = True,
                       progress=None, scheduler: str | None = None) -> dict:
    """Verdicts over the box ``unc`` for every requested loop, and on the truth model.

    ``max_cpu`` CPU seconds per loop bound the work; ``max_boxes`` (analysed sub-boxes per
    loop) is only a backstop (the ABE realistic loops analyse 361 and 166).

    Returns ``{"box": ..., "loops": {name: verdict dict}, "montecarlo": ...}``; names are
    ``ideal``, ``realised``, ``truth ideal``, ``truth realised``.
    """
    say = progress or (lambda msg: None)
    lo, hi = unc.box()
    out: dict = {"box": {p.name: [p.low, p.high] for p in unc.parameters},
                 "floor": floor, "loops": {}}
    models = [("", problem, design, unc)]
    if truth and unc.truth is not None:
        from fsf_opt.model.truth import truth_design, truth_problem

        tp, labels = truth_problem(problem)
        models.append(("truth ", tp, truth_design(design, labels, tp),
                       tp.uncertainty if tp.uncertainty is not None else unc))
    for prefix, prob, des, u in models:
        loops = loops_for(prob, des, u, loop)
        for name, al in loops.items():
            say(f"robust {prefix}{name} loop: {al.A_fix.shape[0]} states, box "
                f"{u.describe()}")
            v = None
            if prefix:
                v = lowrank_verdict(prob, des, u, al, floor=floor, max_cpu=max_cpu,
                                    seed=seed, progress=progress)
            out["loops"][prefix + name] = v or loop_verdict(
                al, *u.box(), u.names, floor=floor, max_cpu=max_cpu, max_boxes=max_boxes,
                seed=seed)
        if samples and not prefix:
            out["montecarlo"] = monte_carlo(loops, lo, hi, samples, seed,
                                            scheduler=scheduler)
    order = ("not robust", "inconclusive", "marginal", "robust")
    out["verdict"] = min((v["verdict"] for v in out["loops"].values()), key=order.index)
    return out


def robust_findings(rob: dict) -> list[str]:
    """Plain-language findings of :func:`robust_certificate`."""
    box = ", ".join(f"{k} in [{a:.4g}, {b:.4g}]" for k, (a, b) in rob["box"].items())
    lines = [f"Robust certificate over the box {box} (damping floor {rob['floor']:.3g}): "
             f"{rob['verdict'].upper()}."]
    for name, v in rob["loops"].items():
        lines.append(f"Robust, {name} loop: {v['verdict'].upper()} ({v['reason']}; "
                     f"{v['cpu_s']:.1f} CPU s).")
    for name, mc in (rob.get("montecarlo") or {}).items():
        lines.append(f"Monte-Carlo, {name} loop: {mc['n_unstable']} of {mc['samples']} "
                     f"random points (seed {mc['seed']}) unstable; worst angular margin "
                     f"{mc['worst_margin_rad']:.3g} rad. Sampled evidence, not a proof.")
    return lines
