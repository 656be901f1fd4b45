"""``certify``: the eigen test plus a verified certificate for ``D^q z = A z``.

The order of checks (``method="auto"``): the exact eigen test (Matignon 1996)
always; if it says unstable, nothing else is attempted and the verdict is
``"unstable"``.  Otherwise the generic SDP (:mod:`verification.lmi._lmi`) for
``n <= sdp_max_n``, falling back to the modal certificate
(:mod:`verification.modal._modal`); beyond ``sdp_max_n`` the modal certificate only.
An explicitly requested method (``"sdp"``, ``"lu-chen"``, ``"modal"``) is run
even when the eigen test says unstable, as a cross-check; the verdict is then
still ``"unstable"``.  When the eigen test cannot decide (eigenvalues that cannot
be told from 0 or from the sector boundary within their rounding-error radius,
none resolvably unstable) the verdict is ``"inconclusive"``, with the reason.

**Verified layer.**  When that verdict is ``"inconclusive"`` (or ``"unstable"``
for ``n <= 60`` with weak evidence, as a confirmation: no eigenvalue inside the sector
by ``1e6`` times its error radius), the sector test is decided again on
rigorous Arb enclosures (:mod:`verification.eigen._verified`) within a budget
(``verified_max_n``, ``verified_seconds``).  Its decision replaces the
floating-point one: ``"certified"`` with ``method`` ``"verified enclosure, N
bits"`` (or ``"exact ..."``), or ``"unstable"``; ``margin_enclosure`` is then a
rigorous ``[lo, hi]`` of the angular margin and ``details["verified"]`` records
the method, precision, time and reason.  Only for ``method="auto"``;
``verified=False`` turns it off.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import replace
from typing import Any

import numpy as np

from fsf_opt._errors import InputError
from fsf_opt._validate import as_square_matrix, check_options, check_order, check_positive

from ._certificate import Certificate, verdict_from
from .eigen import Balanced, EigenReport, Spectrum, Verified, analyse, sector_distance, verify
from .lmi import default_form, solve_lmi
from .modal import modal_certificate

__all__ = ["certify", "METHODS", "SDP", "MODAL", "EIGEN", "run_attempts", "assemble"]

METHODS = ("auto", "sdp", "lu-chen", "modal", "eigen")
SDP = "generic SDP"
MODAL = "modal blocks + perturbation bound"
EIGEN = "eigen test"
_SDP_MAX_N = 30
_CONFIRM_N = 60  # "unstable" verdicts up to this size are confirmed by the verified layer


def _sdp_attempt(bal: Balanced, q: float, form: str, rel: float, opts: dict) -> dict:
    res = solve_lmi(bal.mats, q, form=form, rel_margin=rel, solver_options=opts)
    X = None
    if res.verified and res.X is not None:
        X = bal.to_original_dual(res.X) if form == "lyapunov" else bal.to_original(res.X)
    return {
        "method": SDP,
        "form": form,
        "verified": res.verified,
        "status": res.status,
        "reason": res.reason,
        "checks": res.checks,
        "X": X,
        "wall_s": res.wall_s,
    }


def _modal_attempt(bal: Balanced, q: float, rel: float, opts: dict, spec: Spectrum | None) -> dict:
    res = modal_certificate(bal.mats[0], q, rel_margin=rel, solver_options=opts, spectrum=spec)
    return {
        "method": MODAL,
        "form": default_form(q),
        "verified": res.verified,
        "status": None,
        "reason": res.reason,
        "checks": res.checks,
        "X": None,
        "wall_s": res.wall_s,
    }


def run_attempts(
    bal: Balanced,
    q: float,
    plan: list[tuple[str, str]],
    rel: float,
    opts: dict,
    spec: Spectrum | None = None,
) -> list[dict]:
    """Run (method, form) attempts in order until one verifies.

    ``spec`` is the spectrum of ``bal.mats[0]`` if already computed.
    """
    attempts: list[dict] = []
    if plan and not bal.exact:
        return [{"method": plan[0][0], "form": plan[0][1], "verified": False, "status": None,
                 "reason": f"not attempted: {bal.reason}", "checks": {}, "X": None,
                 "wall_s": 0.0}]
    for method, form in plan:
        if method == SDP:
            attempts.append(_sdp_attempt(bal, q, form, rel, opts))
        else:
            attempts.append(_modal_attempt(bal, q, rel, opts, spec))
        if attempts[-1]["verified"]:
            break
    return attempts


def assemble(
    eig: EigenReport,
    attempts: list[dict],
    *,
    loop: str,
    t0: float,
    details: Mapping[str, Any] | None = None,
) -> Certificate:
    """Combine the eigen test and the certificate attempts into a :class:`Certificate`."""
    won = next((a for a in attempts if a["verified"]), None)
    verified = won is not None
    verdict = verdict_from(eig.stable, verified, eig.decided)
    last = won if won is not None else (attempts[-1] if attempts else None)
    checks: dict = {
        "eigen_margin_rad": eig.margin_rad,
        "eigen_margin_error_rad": eig.margin_error_rad,
        "eigen_distance_margin": eig.distance_margin,
        "eigen_uncertain": int(eig.uncertain_eigenvalues.size),
        "eigen_numerically_zero": eig.n_zero,
    }
    if last is not None:
        checks.update(last["checks"])
    if verdict == "certified":
        method = won["method"]
        reason = (
            f"Stable and certified: {eig.reason}. Certificate ({won['method']}, "
            f"{won['form']} form): {won['reason']}."
        )
    elif verdict == "unstable":
        method = EIGEN
        reason = f"Unstable: {eig.reason}."
        if verified:
            reason += (
                " An LMI re-check passed nonetheless; this happens only within rounding "
                "of the sector boundary, and the eigen test decides."
            )
        elif not attempts:
            reason += " No certificate was attempted."
    elif not eig.decided:
        method = EIGEN
        reason = f"Inconclusive: {eig.reason}."
        if verified:
            reason += " An LMI re-check passed, but the eigen test decides and cannot."
        elif not attempts:
            reason += " No certificate was attempted."
    else:
        method = EIGEN
        tried = "; ".join(f"{a['method']} ({a['form']}): {a['reason']}" for a in attempts)
        reason = (
            f"Inconclusive: the eigen test says stable ({eig.reason}) but no certificate "
            f"verified" + (f" - {tried}." if tried else " (none attempted).")
        )
    status = next((a["status"] for a in reversed(attempts) if a["status"] is not None), None)
    info = {
        "attempts": [
            {k: a[k] for k in ("method", "form", "verified", "status", "reason", "wall_s")}
            for a in attempts
        ]
    }
    if details:
        info.update(details)
    return Certificate(
        order=eig.order,
        verdict=verdict,
        stable=eig.stable,
        certified=verdict == "certified",
        margin_rad=eig.margin_rad,
        distance_margin=eig.distance_margin,
        margin_error_rad=eig.margin_error_rad,
        eigen_decided=eig.decided,
        eigenvalues=eig.eigenvalues,
        unstable_eigenvalues=eig.unstable_eigenvalues,
        method=method,
        solver_status=status,
        reason=reason,
        checks=checks,
        wall_s=time.perf_counter() - t0,
        loop=loop,
        details=info,
        X=won["X"] if won is not None and verdict == "certified" else None,
    )


def certify(
    A,
    order: float,
    *,
    method: str = "auto",
    rel_margin: float = 1e-9,
    solver_options: Mapping[str, Any] | None = None,
    loop: str = "ideal",
    sdp_max_n: int = _SDP_MAX_N,
    verified: bool = True,
    verified_max_n: int = 200,
    verified_seconds: float = 5.0,
) -> Certificate:
    """Certify stability of the commensurate system ``D^order z = A z``.

    Parameters
    ----------
    A : (n, n) array_like
        Real state matrix (e.g. the ideal closed loop ``A - B G* C_y``).
    order : float
        Commensurate order ``q``, ``0 < q < 2``.
    method : {"auto", "sdp", "lu-chen", "modal", "eigen"}
        ``"sdp"``: Sabatier-Moze-Farges LMI (``q < 1``) or Moze-Sabatier-Oustaloup
        sector LMI (``q >= 1``); ``"lu-chen"``: the Lu-Chen (2010) form
        (``q < 1`` only); ``"modal"``: modal blocks with a perturbation bound;
        ``"eigen"``: eigen test only (never "certified"); ``"auto"``: see the
        module docstring.
    rel_margin : float
        Relative margin of the numpy re-check (:mod:`verification.lmi._lmi`).
    solver_options : mapping, optional
        Clarabel options passed through cvxpy (e.g. ``{"max_iter": 50}``).
    loop : str
        Label stored in the certificate ("ideal", "realised", ...).
    sdp_max_n : int
        Largest state dimension for which ``"auto"`` tries the generic SDP.
    verified : bool
        Whether an undecided verdict (and an ``"unstable"`` one for ``n <= 60``)
        is decided again on rigorous enclosures (module docstring); only with
        ``method="auto"`` (an explicit method asks for that certificate alone).
    verified_max_n : int
        Largest irreducible diagonal block the verified layer encloses.
    verified_seconds : float
        CPU-time budget of the verified layer (checked between precisions).

    Returns
    -------
    Certificate
        ``method`` says which check decided; ``details["attempts"]`` lists every
        certificate attempt with its status and reason.

    Raises
    ------
    InputError
        For a non-square, non-finite or complex ``A``, an order outside (0, 2),
        or an unknown ``method``.  Solver failures never raise: they give an
        ``"inconclusive"`` verdict with the reason.

    References
    ----------
    Matignon (1996); Sabatier, Moze, Farges (2010); Lu, Chen (2010); Moze,
    Sabatier, Oustaloup (2007): see :mod:`verification.eigen._eigen` and
    :mod:`verification.lmi._lmi`.
    """
    t0 = time.perf_counter()
    A = as_square_matrix(A)
    q = check_order(order)
    if method not in METHODS:
        raise InputError(f"`method` must be one of {METHODS}; got {method!r}")
    if method == "lu-chen" and not q < 1:
        raise InputError(f"`method` 'lu-chen' needs 0 < order < 1; got order {q!r}")
    rel = check_positive(rel_margin, "rel_margin", upper=1e-2)
    opts = check_options(solver_options)
    if not isinstance(loop, str) or not loop:
        raise InputError(f"`loop` must be a non-empty string; got {loop!r}")
    if not isinstance(verified_max_n, int) or isinstance(verified_max_n, bool) or (
            verified_max_n < 1):
        raise InputError(f"`verified_max_n` must be a positive integer; got {verified_max_n!r}")
    seconds = check_positive(verified_seconds, "verified_seconds")
    eig, bal, spec = analyse(A, q)
    n = A.shape[0]
    form = default_form(q)
    if method == "eigen":
        plan: list[tuple[str, str]] = []
    elif method == "sdp":
        plan = [(SDP, form)]
    elif method == "lu-chen":
        plan = [(SDP, "lu-chen")]
    elif method == "modal":
        plan = [(MODAL, form)]
    elif not eig.stable:
        plan = []
    elif n <= sdp_max_n:
        plan = [(SDP, form), (MODAL, form)]
    else:
        plan = [(MODAL, form)]
    attempts = run_attempts(bal, q, plan, rel, opts, spec) if plan and np.any(A) else []
    cert = assemble(eig, attempts, loop=loop, t0=t0)
    if verified and method == "auto" and (
        cert.verdict == "inconclusive" or (cert.verdict == "unstable" and _weak(eig, n))
    ):
        res = verify(A, q, max_n=verified_max_n, seconds=seconds)
        cert = with_verified(cert, res, t0=t0)
    return cert


def _weak(eig: EigenReport, n: int) -> bool:
    """Whether a floating-point "unstable" is worth confirming (``n <= 60``).

    Not when an eigenvalue lies inside the sector by more than ``1e6`` times its
    first-order error radius.
    """
    if n > _CONFIRM_N:
        return False
    depth = -sector_distance(eig.eigenvalues, eig.order)
    inside = depth > 0
    if not np.any(inside):
        return True
    rad = np.maximum(eig.error_radius[inside], np.finfo(float).tiny)
    return not bool(np.max(depth[inside] / rad) >= 1e6)


def _record(res: Verified) -> dict:
    return {"decided": res.decided, "stable": res.stable, "method": res.method,
            "bits": res.bits, "margin_enclosure": list(res.margin), "reason": res.reason,
            "blocks": res.blocks, "wall_s": res.wall_s, "cpu_s": res.cpu_s}


def with_verified(cert: Certificate, res: Verified, *, t0: float) -> Certificate:
    """``cert`` with the verified layer's decision (module docstring) folded in."""
    details = {**cert.details, "verified": _record(res)}
    checks = {**cert.checks, "verified_wall_s": res.wall_s}
    same = res.decided and not res.stable and cert.verdict == "unstable"
    if not res.decided or same:
        reason = cert.reason
        if cert.verdict == "inconclusive":
            reason += f" The verified layer ({res.wall_s:.3g} s) could not decide either: " \
                      f"{res.reason}."
        elif same:
            reason += f" Confirmed by the verified layer ({res.method}, {res.wall_s:.3g} s)."
        return replace(cert, reason=reason, details=details, checks=checks,
                        wall_s=time.perf_counter() - t0)
    lo, hi = res.margin
    w = res.eigenvalues
    rho = float(np.max(np.abs(w))) if w.size else 0.0
    dist = float(np.min(sector_distance(w, cert.order))) / rho if rho > 0 else 0.0
    mid = 0.5 * (lo + hi)
    err = float(np.nextafter(max(hi - mid, mid - lo), np.inf))
    enclosure = f"margin in [{lo:.6g}, {hi:.6g}] rad"
    if res.stable:
        reason = (f"Stable and certified by the verified layer ({res.reason}; {enclosure}; "
                  f"{res.wall_s:.3g} s). The floating-point test alone: {cert.reason}")
        verdict = "certified"
    else:
        reason = (f"Unstable by the verified layer ({res.reason}; {enclosure}; "
                  f"{res.wall_s:.3g} s). The floating-point test alone: {cert.reason}")
        verdict = "unstable"
    checks.update({"verified_margin_lo": lo, "verified_margin_hi": hi,
                   "verified_bits": res.bits})
    return Certificate(
        order=cert.order, verdict=verdict, stable=res.stable, certified=res.stable,
        margin_rad=mid if math.isfinite(mid) else cert.margin_rad,
        distance_margin=dist, margin_error_rad=err, eigen_decided=True,
        eigenvalues=w, unstable_eigenvalues=res.unstable, method=res.method,
        solver_status=cert.solver_status, reason=reason, checks=checks,
        wall_s=time.perf_counter() - t0, loop=cert.loop, details=details,
        margin_enclosure=(lo, hi), X=None,
    )

