r"""Solving the LMIs of :mod:`verification.lmi._lmi` with Clarabel, and the numpy re-check.

**Numpy re-check.**  The solver status is never the verdict.  The returned
matrices (symmetrised; skew parts rebuilt exactly skew) are re-checked on the
balanced ``A_s``: each positivity block needs
:math:`\lambda_{\min} \ge \varepsilon \|\cdot\|_2` and each stability block
:math:`\lambda_{\max} \le -\varepsilon \cdot 2\|A_s\|_2 \sum\|N\|_2`, where
:math:`N` are the unknown blocks multiplying ``A`` and
:math:`\varepsilon = \max(\texttt{rel\_margin}, 10 m^2 u)` with ``m`` the
order of the largest LMI block (``2n`` at most) and ``u`` the unit round-off.
The floor covers the rounding error of forming the stability block: each entry
of :math:`fl(AN)` errs by at most :math:`\gamma_n \|A\|_2 \|N\|_2`
(:math:`\gamma_n = nu/(1-nu)`, Higham 2002, Sec. 3.5), so the block errs by at
most :math:`2 m^2 u \|A\|_2 \sum\|N\|_2` in Frobenius norm; and it covers the
backward error :math:`O(m u \|\cdot\|)` of the symmetric eigensolver.  A passed
check is therefore a proof for the stored floating-point matrices.  For
``n <= 40`` the floor is below ``1e-11``; the default ``rel_margin`` is
``1e-9``.

**Solver handling.**  Clarabel is first asked for a pure feasibility point
(zero objective), which converged most reliably in our experiments; if that
does not end ``optimal`` with a verified certificate it is asked again to
minimise the trace of the positivity block.  Any status other than ``optimal``
on the last attempt, or any exception from cvxpy or Clarabel, gives an
unverified result with the status and message in ``reason``.

References
----------
J. Sabatier, M. Moze, C. Farges, "LMI stability conditions for fractional order
systems", Comput. Math. Appl. 59 (2010) 1594-1609.
J.-G. Lu, Y.-Q. Chen, "Robust stability and stabilization of fractional-order
interval systems with the fractional order alpha: the 0 < alpha < 1 case",
IEEE Trans. Automat. Control 55(1) (2010) 152-158.
M. Moze, J. Sabatier, A. Oustaloup, "LMI characterization of fractional systems
stability", in Advances in Fractional Calculus, Springer, 2007, pp. 419-434.
M. Chilali, P. Gahinet, "H-infinity design with pole placement constraints: an
LMI approach", IEEE Trans. Automat. Control 41(3) (1996) 358-367.
N. J. Higham, Accuracy and Stability of Numerical Algorithms, 2nd ed., SIAM 2002.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field

import numpy as np

from fsf_opt._errors import InputError

from ._lmi import FORMS, certificate_matrix, lmi_blocks, pose

__all__ = ["LmiResult", "solve_lmi", "recheck", "DEFAULT_CLARABEL"]

_U = np.finfo(np.float64).eps / 2
#: Clarabel tolerances used unless overridden; the numpy re-check decides anyway.
DEFAULT_CLARABEL = {"tol_gap_abs": 1e-7, "tol_gap_rel": 1e-7, "tol_feas": 1e-8}
_ATTEMPTS = ("feasibility", "trace")


@dataclass(frozen=True, kw_only=True)
class LmiResult:
    """Outcome of an LMI attempt on balanced matrices (see the module docstring)."""

    form: str
    verified: bool
    status: str | None
    reason: str
    checks: dict = field(default_factory=dict)
    X: np.ndarray | None = None
    unknowns: dict | None = None
    wall_s: float = 0.0


def recheck(form: str, q: float, mats, unknowns: dict, rel_margin: float) -> tuple[bool, dict]:
    """Numpy re-check of an LMI solution on every matrix in ``mats`` (module docstring)."""
    n = mats[0].shape[0]
    eps = max(float(rel_margin), 10.0 * (2 * n) ** 2 * _U)
    checks: dict = {"rel_margin": eps}
    ok = True
    worst_pos, worst_pos_thr, worst_lmi, worst_lmi_thr = np.inf, 0.0, -np.inf, 0.0
    for idx, A in enumerate(mats):
        pos, stab, ns = lmi_blocks(form, q, A, unknowns)
        if idx == 0:
            for B in pos:
                lmin = float(np.linalg.eigvalsh(B)[0])
                thr = eps * float(np.linalg.norm(B, 2))
                ok &= lmin >= thr
                if lmin - thr < worst_pos - worst_pos_thr:
                    worst_pos, worst_pos_thr = lmin, thr
        lmax = float(np.linalg.eigvalsh(stab)[-1])
        scale = 2.0 * float(np.linalg.norm(A, 2)) * sum(float(np.linalg.norm(N, 2)) for N in ns)
        thr = -eps * scale
        ok &= lmax <= thr
        if lmax - thr > worst_lmi - worst_lmi_thr:
            worst_lmi, worst_lmi_thr = lmax, thr
    checks.update(
        {
            "X_min_eig": worst_pos,
            "X_min_eig_threshold": worst_pos_thr,
            "lmi_max_eig": worst_lmi,
            "lmi_max_eig_threshold": worst_lmi_thr,
        }
    )
    return bool(ok), checks


def _solve(problem, options: dict) -> tuple[str | None, str | None]:
    """Solve with Clarabel; return (status, error message).  Never raises."""
    import cvxpy as cp

    try:
        with warnings.catch_warnings():
            # cvxpy warns on inaccurate statuses; the status is reported instead.
            warnings.simplefilter("ignore")
            problem.solve(solver=cp.CLARABEL, **options)
    except Exception as exc:  # any solver failure means "inconclusive"
        return None, f"{type(exc).__name__}: {exc}".strip()
    return str(problem.status), None


def solve_lmi(
    mats,
    q: float,
    *,
    form: str,
    rel_margin: float = 1e-9,
    solver_options: dict | None = None,
) -> LmiResult:
    """Pose, solve and re-check one LMI certificate common to all matrices in ``mats``.

    ``mats`` must already be balanced and scaled (:mod:`verification.eigen._balance`);
    the returned ``X`` is for those matrices.  Never raises on solver trouble.
    """
    t0 = time.perf_counter()
    _check_form(form, q)
    try:
        import cvxpy as cp
    except ImportError as exc:  # pragma: no cover - cvxpy is a dependency
        return LmiResult(
            form=form,
            verified=False,
            status=None,
            reason=f"cvxpy is not available ({exc})",
            wall_s=time.perf_counter() - t0,
        )
    options = {**DEFAULT_CLARABEL, **(solver_options or {})}
    notes: list[str] = []
    status: str | None = None
    checks: dict = {}
    for objective in _ATTEMPTS:
        outcome = _attempt(cp, form, q, mats, objective, options, rel_margin)
        status = outcome.get("status", status)
        checks = outcome.get("checks", checks)
        if outcome.get("unknowns") is not None:
            return LmiResult(
                form=form,
                verified=True,
                status=status,
                reason=(
                    f"the {form} LMI solution passed the numpy re-check (min eig of X "
                    f"{checks['X_min_eig']:.3g} >= {checks['X_min_eig_threshold']:.3g}, "
                    f"max eig of the LMI {checks['lmi_max_eig']:.3g} <= "
                    f"{checks['lmi_max_eig_threshold']:.3g})"
                    + (f" on the {objective} attempt, after: " + "; ".join(notes) if notes else "")
                ),
                checks=checks,
                X=certificate_matrix(form, outcome["unknowns"]),
                unknowns=outcome["unknowns"],
                wall_s=time.perf_counter() - t0,
            )
        notes.append(outcome["note"])
        if outcome.get("final"):
            break
    return LmiResult(
        form=form,
        verified=False,
        status=status,
        reason=f"no {form} LMI certificate verified: " + "; ".join(notes),
        checks=checks,
        wall_s=time.perf_counter() - t0,
    )


def _check_form(form: str, q: float) -> None:
    if form not in FORMS:
        raise InputError(f"`form` must be one of {FORMS}; got {form!r}")
    if form in ("smf", "lu-chen") and not q < 1:
        raise InputError(f"form {form!r} needs 0 < order < 1; got order {q!r}")
    if form == "sector" and not 1 <= q < 2:
        raise InputError(f"form 'sector' needs 1 <= order < 2; got order {q!r}")
    if form == "lyapunov" and q != 1:
        raise InputError(f"form 'lyapunov' needs order 1; got order {q!r}")


def _attempt(cp, form, q, mats, objective, options, rel_margin) -> dict:
    """One solve and re-check: ``{"unknowns", "status", "checks"}`` when it verified,
    else ``{"note", ...}`` with ``final`` set when no later attempt can help."""
    try:
        problem, values = pose(cp, form, q, mats, objective)
    except Exception as exc:  # a modelling failure is inconclusive too
        return {"note": f"{objective}: could not pose the problem ({type(exc).__name__}: "
                        f"{exc})", "final": True}
    status, err = _solve(problem, options)
    if err is not None:
        return {"note": f"{objective}: the solver raised {err}", "status": status}
    if status != "optimal":
        return {"note": f"{objective}: solver status {status!r}", "status": status,
                "final": status in ("infeasible", "unbounded")}
    try:
        unknowns = values()
    except Exception as exc:  # e.g. missing values
        return {"note": f"{objective}: no solution values ({type(exc).__name__})",
                "status": status}
    if not all(np.all(np.isfinite(v)) for v in unknowns.values()):
        return {"note": f"{objective}: the solution has non-finite entries", "status": status}
    ok, checks = recheck(form, q, mats, unknowns, rel_margin)
    checks["attempt"] = objective
    if ok:
        return {"unknowns": unknowns, "status": status, "checks": checks}
    return {"status": status, "checks": checks, "note": (
        f"{objective}: status optimal but the numpy re-check failed (min eig of X "
        f"{checks['X_min_eig']:.3g} vs {checks['X_min_eig_threshold']:.3g}, max eig of "
        f"the LMI {checks['lmi_max_eig']:.3g} vs {checks['lmi_max_eig_threshold']:.3g})")}
