r"""Certificates for an ordinary LTI loop :math:`\dot x = A x` (the realised loop).

* **Eigen test**: Hurwitz test, i.e. the Matignon test at order 1.
* **Lyapunov certificate**: :math:`P` from the Lyapunov equation
  :math:`A_s^{\mathsf T} P + P A_s = -I` (Bartels-Stewart from one real Schur form
  with the blocked Sylvester kernel of :mod:`fsf_opt._linalg`) on the balanced, scaled
  :math:`A_s` (:mod:`verification.eigen._balance`), re-checked in numpy exactly as the
  LMIs of :mod:`verification.lmi._lmi` (:math:`\lambda_{\min}(P) \ge \varepsilon\|P\|`,
  :math:`\lambda_{\max}(A_s^{\mathsf T}P + PA_s) \le -2\varepsilon\|A_s\|\|P\|`).
  If that fails: the Lyapunov LMI by SDP for small ``n``, else the modal
  certificate at order 1.
* **Regional margins** (Chilali & Gahinet 1996): the decay rate
  :math:`\alpha = -\max_i \operatorname{Re}\lambda_i` and the minimum damping
  ratio :math:`\zeta = \min_i -\operatorname{Re}\lambda_i / |\lambda_i|`, each from
  the eigenvalues and, where a certificate verifies, as a certified bound:
  :math:`\operatorname{Re}\lambda < -\alpha_c` is the Lyapunov LMI (or equation)
  for :math:`A + \alpha_c I`; :math:`\zeta \ge \zeta_c` is the conic sector of
  half-angle :math:`\arccos\zeta_c`, i.e. the ``"sector"`` LMI at order
  :math:`2 - 2\arccos(\zeta_c)/\pi` (SDP for small ``n``, modal blocks beyond).
  By default :math:`\alpha_c` and :math:`\zeta_c` are 99 % of the eigen values.
  The shifted matrix :math:`A + \alpha_c I` is formed in floating point; the
  relative rounding (:math:`\le u`) is far below the re-check margin
  (:math:`\ge 10^{-9}`), so the certified bound holds for ``A`` itself.

References
----------
M. Chilali, P. Gahinet, "H-infinity design with pole placement constraints: an
LMI approach", IEEE Trans. Automat. Control 41(3) (1996) 358-367.
R. H. Bartels, G. W. Stewart, "Solution of the matrix equation AX + XB = C",
Comm. ACM 15 (1972) 820-826.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from typing import Any

import numpy as np

from fsf_opt._errors import InputError
from fsf_opt._linalg import lyap_from_schur, real_schur
from fsf_opt._validate import as_square_matrix, check_interval, check_options, check_positive

from .._certificate import Certificate
from .._certify import MODAL, SDP, assemble, run_attempts
from ..eigen import Balanced, analyse, balance
from ..lmi import recheck

__all__ = ["certify_lti", "LYAPUNOV"]

LYAPUNOV = "Lyapunov equation"
_METHODS = ("auto", "lyapunov", "sdp", "modal", "eigen")


def _lyapunov_attempt(bal: Balanced, rel: float) -> dict:
    As = bal.mats[0]
    n = As.shape[0]
    t0 = time.perf_counter()
    try:  # A'P + PA + I = 0: Schur form and the blocked (level-3) Bartels-Stewart solve
        T, U = real_schur(As)
        P = lyap_from_schur(T, U, np.eye(n), adjoint=True)
    except Exception as exc:  # singular Sylvester operator and the like
        return {
            "method": LYAPUNOV,
            "form": "lyapunov",
            "verified": False,
            "status": None,
            "reason": f"the Lyapunov equation could not be solved ({exc})",
            "checks": {},
            "X": None,
            "wall_s": time.perf_counter() - t0,
        }
    P = 0.5 * (P + P.T)
    if not np.all(np.isfinite(P)):
        ok, checks = False, {}
    else:
        ok, checks = recheck("lyapunov", 1.0, [As], {"P": P}, rel)
    if ok:
        reason = (
            f"P from A'P + PA = -I passed the numpy re-check (min eig of P "
            f"{checks['X_min_eig']:.3g} >= {checks['X_min_eig_threshold']:.3g}, max eig of "
            f"A'P + PA {checks['lmi_max_eig']:.3g} <= {checks['lmi_max_eig_threshold']:.3g})"
        )
    elif checks:
        reason = (
            f"P from A'P + PA = -I failed the numpy re-check (min eig of P "
            f"{checks['X_min_eig']:.3g} vs {checks['X_min_eig_threshold']:.3g}, max eig "
            f"{checks['lmi_max_eig']:.3g} vs {checks['lmi_max_eig_threshold']:.3g})"
        )
    else:
        reason = "the Lyapunov solution has non-finite entries"
    return {
        "method": LYAPUNOV,
        "form": "lyapunov",
        "verified": ok,
        "status": None,
        "reason": reason,
        "checks": checks,
        "X": bal.to_original_dual(P) if ok else None,
        "wall_s": time.perf_counter() - t0,
    }


def _regional(
    A: np.ndarray,
    eigs: np.ndarray,
    target: float | None,
    kind: str,
    rel: float,
    opts: dict,
    sdp_max_n: int,
) -> dict:
    """One regional margin: eigen value and, if possible, a certified bound."""
    n = A.shape[0]
    nz = eigs[np.abs(eigs) > 0]
    if kind == "decay_rate":
        value = float(-np.max(eigs.real))
    else:
        value = float(np.min(-nz.real / np.abs(nz))) if nz.size else float("nan")
    out: dict = {"eigen": value, "certified_bound": None, "verified": False}
    bound = target if target is not None else (0.99 * value if value > 0 else None)
    if bound is None or not np.isfinite(bound):
        out["reason"] = f"no positive {kind.replace('_', ' ')} to certify"
        return out
    if kind == "decay_rate":
        mat, q, form = A + bound * np.eye(n), 1.0, "lyapunov"
    else:
        if not 0 <= bound < 1:
            out["reason"] = f"damping bound {bound:g} must lie in [0, 1)"
            return out
        mat, q, form = A, 2.0 - 2.0 * np.arccos(bound) / np.pi, "sector"
    bal = balance(mat)
    plan = [(SDP, form)] if n <= sdp_max_n else []
    plan.append((MODAL, "sector"))
    attempts = run_attempts(bal, q, plan, rel, opts) if np.any(mat) else []
    won = next((a for a in attempts if a["verified"]), None)
    if won is not None:
        out.update(
            {
                "certified_bound": float(bound),
                "verified": True,
                "method": won["method"],
                "reason": won["reason"],
            }
        )
    else:
        out["reason"] = "; ".join(a["reason"] for a in attempts) or "no certificate attempted"
    return out


def certify_lti(
    A,
    *,
    method: str = "auto",
    decay_rate: float | None = None,
    min_damping: float | None = None,
    rel_margin: float = 1e-9,
    solver_options: Mapping[str, Any] | None = None,
    loop: str = "realised",
    sdp_max_n: int = 30,
    regional: bool = True,
) -> Certificate:
    """Certify an ordinary LTI system ``x' = A x``, with regional margins.

    Parameters
    ----------
    A : (n, n) array_like
        Real state matrix of the (realised) closed loop.
    method : {"auto", "lyapunov", "sdp", "modal", "eigen"}
        ``"auto"``: Lyapunov equation, then SDP (``n <= sdp_max_n``) or modal.
    decay_rate, min_damping : float, optional
        Bounds to certify (``Re lambda < -decay_rate``; damping ratio
        ``>= min_damping``).  Default: 99 % of the eigen values.
    rel_margin : float
        Relative margin of the numpy re-checks.
    solver_options : mapping, optional
        Clarabel options for the SDPs.
    loop : str
        Label stored in the certificate.
    sdp_max_n : int
        Largest ``n`` for SDPs.
    regional : bool
        Whether to compute the regional margins (``details["regional"]``).

    Returns
    -------
    Certificate
        ``order`` is 1; ``details["regional"]`` holds ``decay_rate`` and
        ``min_damping``, each with ``eigen``, ``certified_bound``, ``verified``,
        ``reason``.

    Raises
    ------
    InputError
        For a bad ``A``, ``method`` or bound.

    References
    ----------
    Chilali & Gahinet (1996); Bartels & Stewart (1972).
    """
    t0 = time.perf_counter()
    A = as_square_matrix(A)
    if method not in _METHODS:
        raise InputError(f"`method` must be one of {_METHODS}; got {method!r}")
    rel = check_positive(rel_margin, "rel_margin", upper=1e-2)
    opts = check_options(solver_options)
    if decay_rate is not None:
        decay_rate = check_positive(decay_rate, "decay_rate")
    if min_damping is not None:
        min_damping = check_interval(min_damping, "min_damping", low=0.0, high=1.0,
                                     high_open=True)
    if not isinstance(loop, str) or not loop:
        raise InputError(f"`loop` must be a non-empty string; got {loop!r}")
    eig, bal, spec = analyse(A, 1.0)
    attempts: list[dict] = []
    if method != "eigen" and np.any(A) and (eig.stable or method != "auto"):
        attempts = _attempts(bal, spec, method, A.shape[0], sdp_max_n, rel, opts)
    details: dict = {}
    if regional and eig.stable:
        details["regional"] = {
            name: _regional(A, eig.eigenvalues, bound, name, rel, opts, sdp_max_n)
            for name, bound in (("decay_rate", decay_rate), ("min_damping", min_damping))
        }
    elif regional:
        details["regional"] = {"reason": "unstable: no regional margins"}
    return assemble(eig, attempts, loop=loop, t0=t0, details=details)


def _attempts(bal, spec, method: str, n: int, sdp_max_n: int, rel: float, opts: dict
              ) -> list[dict]:
    """The certificate attempts of :func:`certify_lti`: the Lyapunov equation, then an SDP
    (small ``n``) or the modal blocks, stopping at the first that verifies."""
    attempts: list[dict] = []
    if method in ("auto", "lyapunov"):
        attempts.append(_lyapunov_attempt(bal, rel))
    plan: list[tuple[str, str]] = []
    if method == "sdp" or (method == "auto" and n <= sdp_max_n):
        plan.append((SDP, "lyapunov"))
    if method in ("modal", "auto"):
        plan.append((MODAL, "sector"))
    if not (attempts and attempts[-1]["verified"]):
        attempts += run_attempts(bal, 1.0, plan, rel, opts, spec)
    return attempts
