"""The thesis transforms: ``Phi = Phi_A Phi_B^-1``, ``G* = G Phi``, ``C*``, ``K*``.

- :func:`transformation`: thesis Eq 42-49 (and the reduced-state Eq 178-183).
- :func:`equivalent_damping`: the equivalent ``C*``, ``K*`` of thesis Eq 74-80 in the
  consistent form of docs/thesis-notes.md (Eq 79 as printed is garbled).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fsf_opt._errors import InputError, SolverError
from fsf_opt.fractional.modal import Modes

#: Largest accepted condition number of ``Phi_B``: beyond it ``Phi`` is noise.
MAX_CONDITION = 1e12


@dataclass(frozen=True, kw_only=True)
class Transformation:
    """``x = Phi y`` on the retained modes (thesis Eq 49).

    Attributes
    ----------
    Phi
        The real transformation, ``(len(rows_A), len(rows_B))``.
    cond_B
        2-norm condition number of ``Phi_B``.
    imag_residual
        ``max|Im(Phi_A Phi_B^-1)| / max|Phi|``: zero in exact arithmetic when the
        retained modes are closed under conjugation; reported, not hidden.
    """

    Phi: np.ndarray
    cond_B: float
    imag_residual: float


def transformation(modes: Modes, rows_A: np.ndarray, rows_B: np.ndarray) -> Transformation:
    """``Phi = Phi_A Phi_B^-1`` from the rows ``rows_A`` (traditional states) and
    ``rows_B`` (fractional states) of the modal matrix (thesis Eq 42-48).

    Raises
    ------
    InputError
        If ``len(rows_B)`` differs from the number of retained modal columns.
    SolverError
        If ``Phi_B`` is singular (condition number above :data:`MAX_CONDITION`):
        the chosen channels cannot observe the retained modes.
    """
    V = modes.vectors
    rows_A = np.asarray(rows_A, dtype=int)
    rows_B = np.asarray(rows_B, dtype=int)
    if rows_B.size != V.shape[1]:
        raise InputError(f"the fractional state needs exactly {V.shape[1]} channels for "
                         f"{modes.n_modes} retained modes; got {rows_B.size}")
    Phi_A = V[rows_A]
    Phi_B = V[rows_B]
    cond = float(np.linalg.cond(Phi_B))
    if not np.isfinite(cond) or cond > MAX_CONDITION:
        raise SolverError(f"Phi_B is singular (condition number {cond:.2e}): the chosen channels "
                          "do not observe every retained mode; choose other DOFs or orders")
    Phi_c = np.linalg.solve(Phi_B.T, Phi_A.T).T
    scale = max(float(np.max(np.abs(Phi_c))), 1e-300)
    return Transformation(Phi=Phi_c.real.copy(), cond_B=cond,
                          imag_residual=float(np.max(np.abs(Phi_c.imag))) / scale)


def equivalent_damping(M: np.ndarray, modes: Modes, disp_rows: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray]:
    """Equivalent ``C*`` and ``K*`` with the same principal-sheet poles (thesis Eq 74-80).

    With ``Pd`` the mode shapes (one of each conjugate pair), ``Pv = Pd diag(s)``,
    ``Pa = Pd diag(s^2)``, the real solution of Eq 77-78 is (docs/thesis-notes.md)::

        C* = -M (Re Pa - Im Pa Im Pd^-1 Re Pd) (Re Pv - Im Pv Im Pd^-1 Re Pd)^-1
        K* = -(M Im Pa + C* Im Pv) Im Pd^-1

    Parameters
    ----------
    M
        Mass matrix.
    modes
        Principal-sheet modes of the (open-loop) viscoelastic expanded system.
    disp_rows
        Rows of the expanded state that hold the displacements ``w``.

    Raises
    ------
    SolverError
        If there are not exactly ``N`` complex modes, or ``Im Pd`` is singular.
    """
    N = M.shape[0]
    starts = modes.pair_starts
    if starts.size != N or np.any(np.abs(modes.lam[starts].imag) == 0):
        raise SolverError(f"equivalent C*, K* need {N} underdamped principal-sheet modes; "
                          f"found {starts.size}")
    Pd = modes.vectors[np.ix_(np.asarray(disp_rows), starts)]
    Pd = Pd / np.linalg.norm(Pd, axis=0)
    s = modes.s[starts]
    Pv = Pd * s
    Pa = Pd * s**2
    # [C* K*] W = -M [Re Pa, Im Pa] with W = [[Re Pv, Im Pv], [Re Pd, Im Pd]]: the same
    # unique solution as the closed form above, but well conditioned whatever the phase
    # of each modal column (the closed form inverts Im Pd, which is numerically singular
    # when a lightly damped mode shape is scaled to be nearly real: cond 1e15 on a
    # 20-mass padded chain, against cond(W) = O(10) here).
    W = np.block([[Pv.real, Pv.imag], [Pd.real, Pd.imag]])
    rhs = -M @ np.hstack([Pa.real, Pa.imag])
    cond = float(np.linalg.cond(W))
    if not np.isfinite(cond) or cond > MAX_CONDITION:
        raise SolverError(f"equivalent C*, K*: the modal velocity/displacement matrix is "
                          f"singular (condition number {cond:.2e}); the modes are (nearly) "
                          "real or repeated")
    CK = np.linalg.solve(W.T, rhs.T).T
    C_star, K_star = CK[:, :N], CK[:, N:]
    return C_star, K_star
