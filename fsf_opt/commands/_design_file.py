"""The design file a command is given, read with its problem, and the checks of options
that depend on that problem.

``fsf-opt certify`` and ``fsf-opt implement`` both read ``DESIGN_JSON`` with
:func:`read_design`: the file within the limits of :func:`fsf_opt._json_input.read_json_file`,
every field checked (:meth:`fsf_opt.fractional.design.Design.from_dict`), the problem it
names (or ``--problem``) loaded, and the realisation it records (``objective.band``,
``sections``, ``rolloff``) checked to give finite channel filters; every message starts
with the design file's path and names the field.  :func:`check_rate_for` is the rate
rule that depends on the problem.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from fsf_opt._errors import InputError
from fsf_opt.fractional.design import Design, check_design_fits, design_path
from fsf_opt.model.problem import Problem, load_problem
from fsf_opt.realised.realisation import channel_filter
from fsf_opt.realised.variants import design_realisation

__all__ = ["MAX_PERIOD_PHASE", "check_rate_for", "read_design"]

#: Largest phase (rad) of the fastest rate of a problem over one sampling period: beyond
#: it ``expm(A / rate)`` of the sampled plant has lost 12 of its 16 digits.
MAX_PERIOD_PHASE = 1e12


def read_design(design: str, problem: str | None = None
                ) -> tuple[Path, Design, Problem, Problem]:
    """The design file named on the command line, its problem and its realisation.

    Parameters
    ----------
    design
        The ``DESIGN_JSON`` argument (a file, or a directory holding ``design.json``).
    problem
        ``--problem``, else the problem named in the design.

    Returns
    -------
    path : pathlib.Path
        The design file.
    design : Design
    shipped : Problem
        The problem as its file defines it.
    realised : Problem
        ``shipped`` with the band, sections and roll-off recorded in the design
        (:func:`fsf_opt.realised.variants.design_realisation`).

    Raises
    ------
    InputError
        A message starting with the design file's path when the design, or the
        realisation it records, does not fit the problem.
    """
    path = design_path(design)
    d = Design.read(path)
    shipped = load_problem(problem or d.problem)
    try:
        check_design_fits(shipped, d)
    except InputError as exc:
        raise type(exc)(f"{path}: {exc}") from None
    realised = design_realisation(shipped, d)
    if d.objective.get("band") is not None:  # a recorded band the filters cannot realise
        orders = {c.order for c in d.channels} | (
            {shipped.structure.b} if shipped.structure.is_viscoelastic else set())
        for h in sorted(orders):
            try:
                with np.errstate(all="ignore"):
                    channel_filter(h, band=realised.band, sections=realised.sections)
            except InputError:
                raise InputError(f"{path}: `objective.band` {list(realised.band)} with "
                                 f"{realised.sections} sections gives no finite Oustaloup "
                                 f"filter of order {h}; fix: record a band of a few decades "
                                 "around the structure's modes, or delete `objective.band` "
                                 "to use the problem file's") from None
    return path, d, shipped, realised


def check_rate_for(problem, rate: float, option: str = "--rate") -> float:
    """``rate`` (Hz, checked by :func:`fsf_opt.realised.discrete.check_rate`), if one
    sampling period spans at most :data:`MAX_PERIOD_PHASE` rad of the fastest rate of the
    problem (its highest natural frequency, the band edge of its channel filters, its
    roll-off corner).

    Raises
    ------
    InputError
        Naming ``option`` and the lowest rate accepted.
    """
    from fsf_opt.realised.discrete import MAX_RATE_HZ, check_rate

    rate = check_rate(rate)
    om = problem.structure.natural_frequencies()
    rolloff = getattr(problem, "rolloff", None)
    fastest, source = max([
        (float(np.max(om)) if om.size else 0.0, "highest natural frequency"),
        (float(problem.band[1]), "Oustaloup band edge"),
        (float(rolloff.frequency) if rolloff is not None else 0.0, "roll-off corner")])
    lowest = fastest / MAX_PERIOD_PHASE
    if rate < lowest:
        fix = f"use `{option}` {lowest:.3g} or more" if lowest <= MAX_RATE_HZ else \
            f"no rate up to {MAX_RATE_HZ:g} Hz fits: the {source} is the problem"
        raise InputError(f"`{option}` {rate:g} Hz is too low for this problem: one sampling "
                         f"period spans {fastest / rate:.3g} rad of its {source} "
                         f"{fastest:.4g} rad/s; beyond {MAX_PERIOD_PHASE:g} rad the sampled "
                         f"plant expm(A / rate) has lost 12 of its 16 digits; {fix}")
    return rate
