"""Which certificate a design's loop gets, and the loop sizes that decide it.

:func:`verification.design.certify_design` certifies the ideal and realised loops of a
structure whose plant is exactly modal (:func:`verification.nyquist._nyquist_cert.not_applicable`)
by the modal Nyquist count when the loop is large
(:data:`~verification.nyquist._nyquist_cert.NYQUIST_IDEAL_STATES`,
:data:`~verification.nyquist.NYQUIST_REALISED_STATES`), or always / never when asked
(``nyquist=True / False``); every other loop gets the dense certificate.  The sizes are
computed without building the (dense, ``n x n``) loop matrices.
"""

from __future__ import annotations

import numpy as np

from fsf_opt._errors import InputError
from fsf_opt.fractional.design import Design, check_design_fits
from fsf_opt.model.problem import Problem

from ._findings import _finding


def ideal_size(problem: Problem, design: Design) -> tuple[int, int]:
    """``(states, m)`` of the ideal loop (base order ``1/m``) without building it; the same
    checks as :func:`~fsf_opt.fractional.design.ideal_loop_matrix` (``InputError``)."""
    from fsf_opt.model.orders import base_denominator

    check_design_fits(problem, design)
    s = problem.structure
    for c in design.channels:
        s.dof_index(c.dof)
    gain = np.asarray(design.gain, dtype=float)
    if gain.shape != (s.n_inputs, len(design.channels)):
        raise InputError(f"design `gain` must have shape ({s.n_inputs}, "
                         f"{len(design.channels)}) for this problem; got {gain.shape}")
    orders = [c.order for c in design.channels] + ([s.b] if s.is_viscoelastic else [])
    m = base_denominator(problem.n, orders)
    return 2 * m * s.n_dof, m


def realised_size(problem: Problem, design: Design) -> int:
    """States of the realised loop (plant, viscoelastic filters, channel filters, roll-off)
    without building it."""
    s = problem.structure
    roll = getattr(problem, "rolloff", None)
    per = [problem.sections if c.order.denominator != 1 else 0 for c in design.channels]
    n = 2 * s.n_dof + sum(per) + (0 if roll is None else roll.order * len(per))
    if s.is_viscoelastic:
        n += problem.sections * int(np.count_nonzero(np.any(s.K_V != 0, axis=0)))
    return n


class LoopRoute:
    """Which certificate a loop gets: the modal Nyquist count (:mod:`._nyquist_cert`) or
    the dense one; the modal data are computed once and shared by both loops."""

    def __init__(self, problem: Problem, nyquist: bool | None, floor: float) -> None:
        self.problem, self.nyquist, self.floor = problem, nyquist, floor
        self._data = None

    def data(self):
        from ..nyquist import modal_data

        if self._data is None:
            self._data = modal_data(self.problem)
        return self._data

    def modal(self, kind: str, n_states: int) -> bool:
        """Use the modal Nyquist certificate for this loop (``InputError`` if forced but
        not applicable)."""
        from .. import nyquist as nc

        if self.nyquist is False:
            return False
        limit = nc.NYQUIST_IDEAL_STATES if kind == "ideal" else nc.NYQUIST_REALISED_STATES
        if self.nyquist is None and n_states <= limit:
            return False
        visco = self.problem.structure.is_viscoelastic
        why = "the structure is viscoelastic" if visco else nc.not_applicable(
            self.problem, self.floor, self.data())
        if why and self.nyquist:
            raise InputError(f"the modal Nyquist certificate does not apply: {why}")
        return not why

    def part(self, design: Design, kind: str, n_states: int, m: int, say) -> tuple:
        """``(certificate, [], finding)`` of one loop by the modal Nyquist count."""
        from ..nyquist import nyquist_certificate

        say(f"{kind} loop: modal Nyquist count ({n_states} states, {self.problem.structure.n_dof}"
            " modes)")
        cert = nyquist_certificate(self.problem, design, kind, n_states=n_states, m=m,
                                   floor=self.floor, data=self.data())
        p = self.problem
        return cert, [], _finding(kind, cert, [], n_states, m if kind == "ideal" else 1,
                                  band=p.band, sections=p.sections,
                                  rolloff=getattr(p, "rolloff", None))
