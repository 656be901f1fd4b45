"""The checked reductions of the polish (private; :mod:`fsf_opt.optimise.support`).

Two reductions, either or both: the modal cut below, and, for realised loops of more than
:data:`SECTIONS_REDUCTION_STATES` states, the screening realisation (fewer Oustaloup
sections in the channel filters and in the plant's own viscoelastic filters,
:func:`polish_model`; ``pad_chain:200``: 1006 instead of 2824 states).  Both are checked
the same way.

The polish NLP of :func:`fsf_opt.optimise.support.design_on_support` runs on the realised
loop with the plant modes above ``REDUCTION_CUTOFF`` times the band's upper edge
truncated (a Galerkin projection in modal coordinates, the same cut as the screening of
:mod:`fsf_opt.optimise.selection`; none on two_dof, two_dof_viscoelastic, abe_beam, so
those designs are unchanged).  The truncation is never trusted: the gain of the reduced
model is evaluated on the FULL realised loop (:func:`check_on_full`: ``J`` with its
error bound, stability), the gaps (``J_full / J_reduced - 1`` and the same for
``J / J_lqr``) are recorded in the
design's ``info["reduction"]``, and if the full loop is unstable or the ``J / J_lqr`` gap exceeds
:data:`GAP_RTOL` the polish is repeated on the full model, warm-started from the
reduced gain (:func:`polish_on_full`).  The figures the design reports (``J``,
``J/J_lqr``, ``max Re eig``) are always those of the full loop; the ideal fractional
loop is tested on the full model in any case (:class:`fsf_opt.optimise.ideal_margin.IdealLoop`).
"""

from __future__ import annotations

import numpy as np

from fsf_opt.optimise.selection import (
    SCREEN_MODE_CUTOFF,
    SCREEN_SECTIONS,
    _kept_states,
    balanced_loop,
    screening_problem,
)

__all__ = ["GAP_RTOL", "REDUCTION_CUTOFF", "SECTIONS_REDUCTION_STATES", "check_on_full",
           "polish_model", "polish_on_full", "reduction_cut"]

#: Plant modes above this multiple of the band's upper edge are left out of the polish.
REDUCTION_CUTOFF = SCREEN_MODE_CUTOFF
#: Largest accepted figure-of-merit gap (:func:`check_on_full`); above it the polish is
#: redone on the full model.
GAP_RTOL = 1e-3
#: Above this many realised-loop states (after the modal cut) the polish also runs on the
#: screening realisation (:data:`~fsf_opt.optimise.selection.SCREEN_SECTIONS` Oustaloup
#: sections for the channels *and* the plant's viscoelastic filters,
#: :func:`~fsf_opt.optimise.selection.screening_problem`), checked on the full loop like
#: the modal cut.
SECTIONS_REDUCTION_STATES = 1500


def polish_model(problem, channels, cut: float | None):
    """The problem the polish NLP runs on: ``problem`` itself, or its screening realisation
    (:func:`~fsf_opt.optimise.selection.screening_problem`) when the realised loop of
    ``channels`` would have more than :data:`SECTIONS_REDUCTION_STATES` states after the
    modal cut ``cut``."""
    from fsf_opt.realised.context import context
    from fsf_opt.realised.realisation import channel_filter

    if problem.sections <= SCREEN_SECTIONS:
        return problem
    plant = context(problem).plant
    keep = _kept_states(plant, plant.n, cut)
    n = plant.n if keep is None else keep.size
    n += sum(channel_filter(float(c.order), band=problem.band, sections=problem.sections,
                            rolloff=getattr(problem, "rolloff", None)).n_states
             for c in channels)
    return screening_problem(problem) if n > SECTIONS_REDUCTION_STATES else problem


def reduction_cut(problem, cutoff: float | None = REDUCTION_CUTOFF) -> float | None:
    """The cut frequency (rad/s) of the reduced polish, or ``None`` when no plant mode lies
    above it (then the polish runs on the full model and nothing is checked twice)."""
    from fsf_opt.realised.context import context

    if cutoff is None:
        return None
    cut = float(cutoff) * float(problem.band[1])
    plant = context(problem).plant
    return cut if _kept_states(plant, plant.n, cut) is not None else None


def check_on_full(problem, channels, F: np.ndarray, J_reduced: float, *, cut: float | None,
                  n_reduced: int, J_lqr: float, ratio_reduced: float | None = None,
                  sections_reduced: int | None = None) -> dict:
    """The reduced-model gain ``F`` on the full realised loop: ``J`` with its error bound,
    stability, the gap ``J_full / J_reduced - 1`` (which includes the truncated modes'
    own share of ``J``) and the figure-of-merit gap ``(J_full / J_lqr) / (J_reduced /
    J_lqr,reduced) - 1`` (``info["reduction"]``; the full polish is judged on the latter)."""
    from fsf_opt.realised.context import context

    ctx = context(problem)
    loop = ctx.loop(channels)
    cost = ctx.index(channels, F)   # the design's objective asks again: one solve
    J = float(cost.J)
    return {"applied": True, "cut_rad_s": cut, "sections_reduced": sections_reduced,
            "states_reduced": int(n_reduced),
            "states_full": int(loop.A.shape[0]),
            "modes_truncated": _modes_above(loop.plant, cut),
            "J_reduced": float(J_reduced), "J_full": J, "J_full_error": float(cost.J_error),
            "gap": (J / J_reduced - 1.0) if np.isfinite(J) else np.inf,
            "ratio_full": J / J_lqr, "ratio_reduced": ratio_reduced,
            "ratio_gap": (J / J_lqr / ratio_reduced - 1.0) if ratio_reduced else None,
            "full_stable": bool(cost.stable),
            "full_max_real_eig": float(cost.max_real_eig), "full_polish": False}


def _modes_above(plant, cut: float | None) -> int:
    if cut is None:
        return 0
    N = plant.N
    return int(np.sum(np.diag(plant.A[:N, N:2 * N]) > cut))


def needs_full_polish(check: dict) -> bool:
    """Whether the reduced gain fails the full-model check: unstable, or the figure-of-merit
    gap (the ``J`` gap when that is not known) above :data:`GAP_RTOL`."""
    gap = check.get("ratio_gap")
    gap = check["gap"] if gap is None else gap
    return not check["full_stable"] or not abs(gap) <= GAP_RTOL


def polish_on_full(problem, channels, F: np.ndarray, *, min_decay: float, constraint=None,
                   solver_options=None, progress=None, max_homotopy_steps: int = 40):
    """The polish NLP on the full realised loop, warm-started from ``F`` (when stable
    there; otherwise the NLP's default start); its
    :class:`~fsf_opt.optimise.nlp.OutputFeedbackResult`."""
    from fsf_opt.optimise.nlp import design_output_feedback

    loop = balanced_loop(problem, tuple(channels))
    return design_output_feedback(
        loop.A, loop.B, loop.C, **loop.kwargs(), F0=F, min_decay=min_decay,
        constraint=constraint, solver_options=solver_options, progress=progress,
        raise_on_failure=False, max_homotopy_steps=max_homotopy_steps)
