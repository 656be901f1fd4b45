"""A design's index and stability across realisations of its fractional channels.

The realised loop replaces every ``D^h`` by an Oustaloup filter over a band with a number
of sections (docs/conventions.md, "The realised loop").  A design is only worth building if
its ``J`` and its stability do not hinge on that choice: a gain tuned on a band that ends
below a structural mode can go unstable once the filters are faithful at that mode (the
ABE beam's shipped band ends at 1e4 rad/s, below its 57 and 80 krad/s modes).

:func:`compare_realisations` evaluates a design's realised loop
(:func:`fsf_opt.realised.evaluate.objective`, with its error bound) on

- ``design``: the realisation the design was made on (``objective["band"]``,
  ``objective["sections"]`` of ``design.json``, else the problem's);
- ``problem file``: the band and sections of the problem file, when they differ;
- ``every FE mode``: a band from a decade below the first to a decade above the highest
  FE mode (:func:`covering_band`), with at least the design's sections per decade;
- ``2x sections``: the design's band with twice the sections;
- ``wider band``: the design's band widened by a decade at each end, same density;
- ``without roll-off``: when the design has a roll-off (:mod:`fsf_opt.model.rolloff`), the
  same gain with the low-pass removed: the roll-off's price in ``J`` (``rolloff_cost``), not
  a realisation variant (it is part of the controller), so it decides no dependence;

and calls the design **realisation-dependent** when a variant's stability differs from the
design's own realisation or its ``J/J_lqr`` differs by more than ``tol`` (1 %) beyond the
combined error bounds; the variant that breaks it is named.  A variant whose index cannot
be computed to its tolerance is reported with its error and decides nothing.
"""

from __future__ import annotations

import dataclasses
import math
from fractions import Fraction

import numpy as np

from fsf_opt._errors import FsfError, InputError
from fsf_opt._validate import check_band
from fsf_opt.model.problem import Problem
from fsf_opt.model.problem_sections import MAX_SECTIONS
from fsf_opt.model.rolloff import parse_rolloff
from fsf_opt.realised.context import derive

__all__ = ["DEPENDENCE_TOL", "NO_ROLLOFF", "compare_realisations", "covering_band",
           "dependence_verdict", "describe_variant", "design_realisation",
           "format_realisations", "override_realisation", "parse_band", "realisation_variants",
           "with_realisation"]

#: Relative change of ``J/J_lqr`` above which a design is realisation-dependent.
DEPENDENCE_TOL = 0.01
#: Largest realised loop (states) on which the variants are evaluated (the index is cubic
#: in the states; ``fsf-opt bench --scale`` skips the index above 700 too).
MAX_VARIANT_STATES = 700
#: Decades between a band edge and the first (last) FE mode of a covering band.
COVER_DECADES = 1.0
#: Name of the variant without the design's roll-off (its price, not a dependence).
NO_ROLLOFF = "without roll-off"


def covering_band(problem: Problem, decades: float = COVER_DECADES) -> tuple[float, float]:
    """``(w_1 / 10^decades, w_max * 10^decades)`` rad/s: a band that covers every FE mode
    (rigid-body modes left out; :func:`fsf_opt.model.problem_sections.covering_band`).

    Raises
    ------
    InputError
        If the structure has no mode with a positive frequency (the message names
        ``--band``).
    """
    from fsf_opt.model.problem_sections import covering_band as structure_band

    return structure_band(problem.structure, decades, field="--band")


def parse_band(text: str, problem: Problem | None = None,
               option: str = "--band") -> tuple[float, float] | str:
    """``"LOW,HIGH"`` -> ``(LOW, HIGH)`` (finite, ``0 < LOW < HIGH``); ``"auto"`` -> the
    :func:`covering_band` of ``problem`` (or the string ``"auto"`` without a problem).

    Raises
    ------
    InputError
        A malformed band; the message names ``option``.
    """
    text = str(text).strip()
    if text.lower() == "auto":
        return "auto" if problem is None else check_band(covering_band(problem),
                                                          f"{option} auto")
    parts = [s.strip() for s in text.split(",")]
    try:
        lo, hi = (float(s) for s in parts)
    except ValueError:
        raise InputError(f"`{option}` must be auto or LOW,HIGH in rad/s (two numbers, "
                         f"0 < LOW < HIGH), such as 0.1,1e6; got {text!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo < hi):
        raise InputError(f"`{option}` must satisfy 0 < LOW < HIGH (finite rad/s); got {text!r}")
    return check_band((lo, hi), option)


def with_realisation(problem: Problem, band=None, sections: int | None = None,
                     rolloff=...) -> Problem:
    """``problem`` with another Oustaloup band (a pair or ``"auto"``), sections and/or
    roll-off (:func:`fsf_opt.model.rolloff.parse_rolloff` forms; ``None`` removes it, the
    default ``...`` keeps the problem's).

    Raises
    ------
    InputError
        A band that is not ``0 < low < high`` or sections outside ``[1, MAX_SECTIONS]``.
    """
    if isinstance(band, str):
        band = parse_band(band, problem)
    new = {}
    if band is not None:
        lo, hi = (float(v) for v in band)
        if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo < hi):
            raise InputError(f"`band` must satisfy 0 < low < high (finite); got {band!r}")
        new["band"] = (lo, hi)
    if sections is not None:
        if isinstance(sections, bool) or not isinstance(sections, int | np.integer) \
                or not 1 <= sections <= MAX_SECTIONS:
            raise InputError(f"`sections` must be an integer in [1, {MAX_SECTIONS}]; "
                             f"got {sections!r}")
        new["sections"] = int(sections)
    if rolloff is not ...:
        new["rolloff"] = parse_rolloff(rolloff, "--rolloff")
    return derive(problem, dataclasses.replace(problem, **new)) if new else problem


def override_realisation(problem: Problem, band=None, sections: int | None = None,
                         rolloff=...) -> Problem:
    """``fsf-opt design --band B --sections N --rolloff R``: :func:`with_realisation`, except
    that a band given without sections keeps the problem file's sections per decade
    (``--band auto`` on abe_beam: 15 sections over 5 decades -> 18 over the 5.8 decades of
    its FE modes)."""
    problem = with_realisation(problem, rolloff=rolloff)
    if band is None or sections is not None:
        return with_realisation(problem, band, sections)
    new = with_realisation(problem, band)
    return with_realisation(new, None, _sized(new.band, _density(problem.band,
                                                                 problem.sections), 1))


def design_realisation(problem: Problem, design) -> Problem:
    """``problem`` with the band, sections and roll-off recorded in ``design.objective``
    (the realisation the design was made and scored on), else ``problem`` itself.  A
    design scored by fsf-opt (``objective["band"]`` present) without ``"rolloff"`` had
    none."""
    obj = getattr(design, "objective", None) or {}
    band, sections = obj.get("band"), obj.get("sections")
    try:
        ok_band = band is not None and len(band) == 2
    except TypeError:
        ok_band = False
    return with_realisation(problem, tuple(band) if ok_band else None,
                            sections if isinstance(sections, int) else None,
                            obj.get("rolloff") if ok_band else ...)


def _density(band, sections: int) -> float:
    return sections / max(math.log10(band[1] / band[0]), 1e-12)


def _sized(band, density: float, least: int) -> int:
    return int(min(MAX_SECTIONS, max(least, math.ceil(density * math.log10(band[1] / band[0])
                                                      - 1e-9))))


def realisation_variants(problem: Problem, own: Problem) -> list[tuple[str, Problem]]:
    """``[(name, problem with that realisation), ...]``, the design's own first (module
    docstring); a variant equal to one listed before is named there (``design = every FE
    mode``) instead of evaluated twice."""
    density = _density(own.band, own.sections)
    cover = covering_band(own)
    wide = (own.band[0] / 10.0, own.band[1] * 10.0)
    rows = [("design", own), ("problem file", with_realisation(own, problem.band,
                                                                 problem.sections)),
            ("every FE mode", with_realisation(own, cover, _sized(cover, density,
                                                                  own.sections))),
            ("2x sections", with_realisation(own, None, min(2 * own.sections, MAX_SECTIONS))),
            ("wider band", with_realisation(own, wide, _sized(wide, density, own.sections)))]
    if own.rolloff is not None:
        rows.append((NO_ROLLOFF, with_realisation(own, rolloff=None)))
    out: list[tuple[str, Problem]] = []
    for name, p in rows:
        same = [i for i, (_, q) in enumerate(out)   # equal up to eigensolver rounding
                if q.sections == p.sections and q.rolloff == p.rolloff
                and np.allclose(q.band, p.band, rtol=1e-9, atol=0)]
        if same:
            out[same[0]] = (f"{out[same[0]][0]} = {name}", out[same[0]][1])
        else:
            out.append((name, p))
    return out


def _variant_row(name: str, problem: Problem, design) -> dict:
    from fsf_opt.realised.evaluate import objective

    row = {"name": name, "band": list(problem.band), "sections": problem.sections,
           "rolloff": None if problem.rolloff is None else problem.rolloff.to_json()}
    try:
        obj = objective(problem, design)
    except FsfError as exc:
        row["error"] = " ".join(str(exc).split())[:300]
        return row
    ratio = obj["ratio"]
    err = (obj["J_error"] + (ratio * obj["J_lqr_error"] if math.isfinite(ratio) else 0.0)) \
        / obj["J_lqr"]
    row.update(J=obj["J"], J_error=obj["J_error"], J_lqr=obj["J_lqr"], ratio=ratio,
               ratio_error=err if math.isfinite(err) else None, stable=obj["stable"],
               max_real_eig=obj["max_real_eig"], n_states=obj["n_states"])
    return row


def _breaks(ref: dict, row: dict, tol: float) -> str | None:
    """Why ``row`` differs from the design's own realisation ``ref`` (None: it does not)."""
    if "error" in row or "error" in ref or row["name"] == NO_ROLLOFF:
        return None
    if row["stable"] != ref["stable"]:
        state = "stable" if row["stable"] else _not_stable(row).lower()
        return f"{row['name']} ({_where(row)}): realised loop {state}"
    if not ref["stable"]:
        return None
    change = row["ratio"] / ref["ratio"] - 1.0
    slack = ((row["ratio_error"] or 0.0) + (ref["ratio_error"] or 0.0)) / ref["ratio"]
    if abs(change) > tol + slack:
        return (f"{row['name']} ({_where(row)}): J/J_lqr = {row['ratio']:.6g}, "
                f"{100 * change:+.3g} % from the design's realisation")
    return None


def _where(row: dict) -> str:
    roll = row.get("rolloff")
    tail = f", roll-off {roll['frequency']:.4g} rad/s order {roll['order']}" if roll else ""
    return (f"[{row['band'][0]:.4g}, {row['band'][1]:.4g}] rad/s, {row['sections']} "
            f"sections{tail}")


def _largest_loop(design, variants) -> int:
    """States of the largest variant's realised loop (structure, viscoelastic filters and
    one filter per fractional channel), estimated without building it."""
    frac = sum(1 for c in design.channels if Fraction(c.order).denominator != 1)
    p = variants[0][1]
    visco = 0 if p.structure.K_V is None else p.structure.n_dof
    roll = max((q.rolloff.order for _, q in variants if q.rolloff is not None), default=0)
    return (2 * p.structure.n_dof + max(q.sections for _, q in variants) * (frac + visco)
            + roll * len(design.channels))


def compare_realisations(problem: Problem, design, *, own: Problem | None = None,
                         tol: float = DEPENDENCE_TOL) -> dict:
    """The design's realised-loop ``J/J_lqr`` (with error bound) and stability on each
    :func:`realisation_variants`, and whether they depend on the realisation.

    Parameters
    ----------
    problem : Problem
        As read from its problem file (its band and sections are the ``problem file``
        variant).
    design : Design
        Any design that fits ``problem``.
    own : Problem, optional
        ``problem`` with the design's realisation (default :func:`design_realisation`).
    tol : float
        Relative change of ``J/J_lqr`` that makes a design realisation-dependent.

    Returns
    -------
    dict
        ``{"variants": [{"name", "band", "sections", "J", "J_error", "J_lqr", "ratio",
        "ratio_error", "stable", "max_real_eig", "n_states"} or {..., "error"}],
        "dependent": bool, "breaks": [str], "spread": float, "tol": tol}``; ``spread`` is
        the largest relative deviation of a stable variant's ratio from the design's own.
        Above :data:`MAX_VARIANT_STATES` realised states nothing is evaluated:
        ``variants`` is empty, ``dependent`` None and ``skipped`` says why.
    """
    own = design_realisation(problem, design) if own is None else own
    size = _largest_loop(design, [("design", own), ("2x", with_realisation(
        own, None, min(2 * own.sections, MAX_SECTIONS)))])   # before the modes are computed
    variants = realisation_variants(problem, own) if size <= MAX_VARIANT_STATES else []
    size = max(size, _largest_loop(design, variants) if variants else 0)
    if size > MAX_VARIANT_STATES:
        return {"variants": [], "dependent": None, "breaks": [], "spread": None, "tol": tol,
                "skipped": f"the largest variant's realised loop would have about {size} "
                           f"states (above {MAX_VARIANT_STATES})"}
    rows = [_variant_row(name, p, design) for name, p in variants]
    ref = rows[0]
    breaks = [b for b in (_breaks(ref, r, tol) for r in rows[1:]) if b]
    finite = [r["ratio"] for r in rows
              if "error" not in r and r["stable"] and r["name"] != NO_ROLLOFF]
    spread = (max(abs(x / ref["ratio"] - 1.0) for x in finite)
              if finite and "error" not in ref and ref["stable"] else None)
    return {"variants": rows, "dependent": bool(breaks), "breaks": breaks,
            "spread": spread, "tol": tol, "rolloff_cost": _rolloff_cost(ref, rows)}


def _rolloff_cost(ref: dict, rows: list[dict]) -> dict | None:
    """What the roll-off costs: ``J/J_lqr`` with it (the design's own) and without it
    (``None`` when the design has no roll-off); ``change`` is ``None`` when either loop
    is unstable or not evaluated."""
    row = next((r for r in rows if r["name"] == NO_ROLLOFF), None)
    if row is None:
        return None
    ok = all("error" not in r and r["stable"] for r in (ref, row))
    return {"with": ref.get("ratio") if "error" not in ref else None,
            "without": row.get("ratio") if "error" not in row else None,
            "without_stable": row.get("stable"),
            "change": ref["ratio"] / row["ratio"] - 1.0 if ok else None}


def _not_stable(row: dict) -> str:
    """A loop the index's stability test refused: ``UNSTABLE (growth ...)`` only with a
    positive largest real part; a negative one within the test's relative margin
    (:data:`~fsf_opt.realised.performance.STABILITY_RTOL` and the eigenvalues' error radii)
    is not called unstable, only not shown stable."""
    growth = row["max_real_eig"]
    if growth > 0:
        return f"UNSTABLE (growth {growth:.3g} 1/s)"
    return (f"NOT SHOWN STABLE (largest real part {growth:.3g} 1/s, within the rounding "
            "margin of the stability test)")


def describe_variant(row: dict) -> str:
    """``J/J_lqr = 1.13 +- 1e-08``, ``UNSTABLE (growth ... 1/s)``, ``NOT SHOWN STABLE (...)``
    or ``not evaluated (...)``."""
    if "error" in row:
        return f"not evaluated ({row['error']})"
    if not row["stable"]:
        return _not_stable(row)
    err = "" if row["ratio_error"] is None else f" +- {row['ratio_error']:.1e}"
    return f"J/J_lqr = {row['ratio']:.6g}{err}"


def dependence_verdict(summary: dict) -> str:
    """``realisation-dependent: <what breaks it>`` or ``realisation-independent (...)``,
    then the roll-off's price when the design has one."""
    cost = summary.get("rolloff_cost")
    verdict = _dependence(summary)
    if not cost:
        return verdict
    if cost["change"] is not None:
        price = (f"J/J_lqr {cost['with']:.6g} with it, {cost['without']:.6g} for the same "
                 f"gain without it ({100 * cost['change']:+.3g} %)")
    elif cost["without_stable"] is False:
        price = "the same gain without it gives an unstable realised loop"
    else:
        price = "not evaluated"
    return f"{verdict}; roll-off: {price}"


def _dependence(summary: dict) -> str:
    if summary.get("skipped"):
        return f"variants not evaluated: {summary['skipped']}"
    if summary["dependent"]:
        return "realisation-dependent: " + "; ".join(summary["breaks"])
    if summary["spread"] is None:
        return "realisation-independent (not stable on the design's realisation)"
    return f"realisation-independent (J/J_lqr within {100 * summary['spread']:.2g} %)"


def format_realisations(summary: dict) -> list[str]:
    """Report lines: one per variant, then the verdict (:func:`dependence_verdict`)."""
    lines = [f"    {r['name']} ({_where(r)}): {describe_variant(r)}"
             for r in summary["variants"]]
    if summary.get("on"):  # fsf_opt.commands.design.realisation_summary
        lines.insert(0, f"    on the {summary['on']} (full model: "
                        f"{summary.get('full_model_skipped', 'not evaluated')})")
    return lines + ["    " + dependence_verdict(summary)]
