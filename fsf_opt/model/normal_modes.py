"""Mass-normalised normal modes of a structure (``K phi = omega^2 M phi``).

Shared by the realised plant (:mod:`fsf_opt.realised.plant`) and the thesis LQR
(:mod:`fsf_opt.thesis.baseline`), which both work in energy-normalised modal coordinates.
"""

from __future__ import annotations

import numpy as np

from fsf_opt.model.problem import Problem

#: Modes with ``omega`` below this fraction of the largest are not rescaled (rigid body).
RIGID_BODY_RTOL = 1e-8


def modal_basis(problem: Problem) -> tuple[np.ndarray, np.ndarray]:
    """Mass-normalised modes ``Phi`` and the velocity scales ``sigma`` (``omega``,
    or 1 for rigid-body modes)."""
    from scipy.linalg import eigh

    s = problem.structure
    lam, phi = eigh(s.K, s.M)
    om = np.sqrt(np.clip(lam, 0.0, None))
    sigma = np.where(om > RIGID_BODY_RTOL * max(float(om.max()), 1e-300), om, 1.0)
    return phi, sigma
