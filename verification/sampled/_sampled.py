r"""Certificate of a sampled-data loop ``x[k+1] = A x[k]`` (discrete Lyapunov test).

* **Eigen test**: spectral radius :math:`\rho(A) < 1`; the certificate further needs
  :math:`\rho \le 1 - \delta` with :math:`\delta = 100\,n\,u\max(1, \|A\|_2)`
  (:math:`u` the unit round-off), so that no eigenvalue is within rounding of the
  unit circle.
* **Discrete Lyapunov certificate**: :math:`P` from :math:`A_s^{\mathsf T} P A_s - P
  = -I` (:func:`scipy.linalg.solve_discrete_lyapunov`) on the balanced
  :math:`A_s = T^{-1} A T` (:func:`scipy.linalg.matrix_balance`, ``T`` a permuted
  diagonal of powers of 2: exact), re-checked in numpy:
  :math:`\lambda_{\min}(P) \ge \varepsilon \|P\|_2` and
  :math:`\lambda_{\max}(A_s^{\mathsf T} P A_s - P) \le -\varepsilon (\|A_s\|_2^2 + 1)
  \|P\|_2`, with :math:`\varepsilon = \max(\texttt{rel\_margin}, 10 n^2 u)`; the
  floor covers the rounding of forming the block (Higham 2002, Sec. 3.5).  A passed
  check is a proof for the stored matrices; ``X = T P T'`` certifies ``A``.
* **LMI form** (``n <= sdp_max_n``): the same two inequalities as an SDP
  (:math:`P \succeq I`, :math:`A_s^{\mathsf T} P A_s - P \preceq -I`) solved by
  cvxpy + Clarabel, then the same numpy re-check (the solver status never decides).
* **Damping**: the equivalent continuous poles :math:`s = \log(z)\,\mathrm{rate}`;
  least damping ratio :math:`\zeta = \min -\mathrm{Re}\,s/|s|`, decay rate
  :math:`-\max \mathrm{Re}\,s`, angular margin :math:`\min|\arg s| - \pi/2`.

References
----------
N. J. Higham, *Accuracy and Stability of Numerical Algorithms*, 2nd ed., SIAM, 2002.
K. J. Astrom, B. Wittenmark, *Computer-Controlled Systems*, 3rd ed., Prentice Hall,
1997, Sec. 3.3 (Lyapunov stability of sampled systems).
"""

from __future__ import annotations

import time
import warnings

import numpy as np
import scipy.linalg as sla

from fsf_opt._errors import InputError

from .._certificate import Certificate, verdict_from

__all__ = ["certify_sampled", "DLYAP", "DSDP"]

DLYAP = "discrete Lyapunov equation"
DSDP = "discrete Lyapunov LMI (SDP)"
_U = np.finfo(np.float64).eps / 2


def recheck_discrete(As: np.ndarray, P: np.ndarray, rel: float) -> tuple[bool, dict]:
    """Numpy re-check of ``P > 0``, ``As' P As - P < 0`` with explicit margins."""
    n = As.shape[0]
    P = 0.5 * (P + P.T)
    if not np.all(np.isfinite(P)):
        return False, {"reason": "non-finite P"}
    eps = max(rel, 10.0 * n * n * _U)
    nP = float(np.linalg.norm(P, 2))
    nA = float(np.linalg.norm(As, 2))
    L = As.T @ P @ As - P
    L = 0.5 * (L + L.T)
    p_min = float(np.linalg.eigvalsh(P)[0])
    l_max = float(np.linalg.eigvalsh(L)[-1])
    checks = {"P_min_eig": p_min, "P_min_eig_threshold": eps * nP,
              "lmi_max_eig": l_max, "lmi_max_eig_threshold": -eps * (nA * nA + 1.0) * nP,
              "P_norm": nP, "rel_margin": eps}
    ok = p_min >= checks["P_min_eig_threshold"] and l_max <= checks["lmi_max_eig_threshold"]
    return bool(ok), checks


def _attempt(method: str, As: np.ndarray, T: np.ndarray, P, rel: float, status=None) -> dict:
    if P is None:
        return {"method": method, "verified": False, "status": status, "checks": {},
                "reason": f"no P ({status})", "X": None}
    ok, checks = recheck_discrete(As, P, rel)
    word = "passed" if ok else "failed"
    c = {k: checks.get(k, 0.0) for k in ("P_min_eig", "P_min_eig_threshold", "lmi_max_eig",
                                         "lmi_max_eig_threshold")}
    reason = (f"P {word} the numpy re-check (min eig of P {c['P_min_eig']:.3g} vs "
              f"{c['P_min_eig_threshold']:.3g}, max eig of A'PA - P {c['lmi_max_eig']:.3g} vs "
              f"{c['lmi_max_eig_threshold']:.3g})")
    return {"method": method, "verified": ok, "status": status, "checks": checks,
            "reason": reason, "X": T @ P @ T.T if ok else None}


def _lyapunov(As: np.ndarray, T: np.ndarray, rel: float) -> dict:
    try:
        P = sla.solve_discrete_lyapunov(As.T, np.eye(As.shape[0]))
    except (np.linalg.LinAlgError, ValueError) as exc:
        return _attempt(DLYAP, As, T, None, rel, status=f"solve failed: {exc}")
    return _attempt(DLYAP, As, T, P, rel)


def _sdp(As: np.ndarray, T: np.ndarray, rel: float, options: dict) -> dict:
    try:
        import cvxpy as cp
    except ImportError as exc:  # pragma: no cover - cvxpy is a dependency
        return _attempt(DSDP, As, T, None, rel, status=f"cvxpy unavailable: {exc}")
    n = As.shape[0]
    P = cp.Variable((n, n), symmetric=True)
    L = As.T @ P @ As - P
    cons = [P >> np.eye(n), 0.5 * (L + L.T) << -np.eye(n)]
    prob = cp.Problem(cp.Minimize(0), cons)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            prob.solve(solver=cp.CLARABEL, **options)
    except Exception as exc:  # noqa: BLE001 - any solver failure is an unverified attempt
        return _attempt(DSDP, As, T, None, rel, status=f"solver error: {exc}")
    if P.value is None:
        return _attempt(DSDP, As, T, None, rel, status=prob.status)
    return _attempt(DSDP, As, T, np.array(P.value), rel, status=prob.status)


def damping(z: np.ndarray, rate: float) -> dict:
    """Equivalent continuous poles ``log(z) rate``, least damping and its pole."""
    z = np.asarray(z, dtype=complex)
    nz = z[np.abs(z) > 0]
    s = np.log(nz) * rate
    big = np.abs(s) > 0
    zeta = -s[big].real / np.abs(s[big])
    k = int(np.argmin(zeta)) if zeta.size else -1
    return {"s": s, "least_damping": float(zeta[k]) if k >= 0 else float("nan"),
            "worst_pole": complex(s[big][k]) if k >= 0 else None,
            "decay_rate": float(-np.max(s.real)) if s.size else float("nan"),
            "angular_margin_rad": float(np.min(np.abs(np.angle(s[big]))) - np.pi / 2)
            if k >= 0 else float("nan")}


def certify_sampled(A, rate: float, *, rel_margin: float = 1e-11, sdp_max_n: int = 30,
                    sdp: bool = True, solver_options: dict | None = None,
                    loop: str = "sampled") -> Certificate:
    """Certify the sampled-data loop ``x[k+1] = A x[k]`` sampled at ``rate`` Hz.

    Parameters
    ----------
    A : (n, n) array_like
        Closed-loop transition matrix over one period.
    rate : float
        Sampling rate in Hz (for the equivalent continuous poles).
    rel_margin : float
        Relative margin of the numpy re-check (floored at ``10 n^2 u``).  The default
        ``1e-11`` is a little above that floor for ``n ~ 100``: at high rates
        ``1 - rho ~ zeta omega / rate`` and ``||P||`` grows like ``rate``, so a larger
        margin loses lightly damped loops (the ABE beam) to the check, not to physics.
    sdp_max_n : int
        Largest ``n`` for which the LMI form is also solved.
    sdp : bool
        Whether to attempt the LMI form at all (off in rate sweeps).
    solver_options : dict, optional
        Clarabel options.
    loop : str
        Label stored in the certificate.

    Returns
    -------
    Certificate
        ``eigenvalues`` are the ``z``; ``margin_rad`` is the angular margin of the
        equivalent continuous poles, ``distance_margin`` is ``1 - rho``;
        ``details["sampled"]`` holds ``rate``, ``spectral_radius``,
        ``least_damping``, ``worst_pole``, ``decay_rate`` and ``attempts``.

    Raises
    ------
    InputError
        A non-square or non-finite ``A``, or a bad rate.
    """
    t0 = time.perf_counter()
    A = np.asarray(A, dtype=np.float64)
    if A.ndim != 2 or A.shape[0] != A.shape[1] or not np.all(np.isfinite(A)):
        raise InputError(f"`A` must be a finite square matrix; got shape {A.shape}")
    if not (np.isfinite(rate) and rate > 0):
        raise InputError(f"`--rate` must be positive and finite; got {rate!r}")
    n = A.shape[0]
    z = np.linalg.eigvals(A)
    rho = float(np.max(np.abs(z))) if n else 0.0
    delta = 100.0 * n * _U * max(1.0, float(np.linalg.norm(A, 2)))
    stable = rho < 1.0
    damp = damping(z, rate)
    attempts: list[dict] = []
    if stable and rho <= 1.0 - delta:
        As, T = sla.matrix_balance(A, permute=True, separate=False)
        attempts.append(_lyapunov(As, T, rel_margin))
        if sdp and n <= sdp_max_n:
            attempts.append(_sdp(As, T, rel_margin, dict(solver_options or {})))
    won = next((a for a in attempts if a["verified"]), None)
    verdict = verdict_from(stable, won is not None)
    last = won or (attempts[-1] if attempts else None)
    eig_text = f"spectral radius {rho:.12g} ({'<' if stable else '>='} 1; margin {delta:.2g})"
    if verdict == "certified":
        reason = f"Stable and certified: {eig_text}. Certificate ({won['method']}): " \
                 f"{won['reason']}."
    elif verdict == "unstable":
        reason = f"Unstable: {eig_text}."
    else:
        tried = "; ".join(f"{a['method']}: {a['reason']}" for a in attempts) or \
            "no certificate attempted (an eigenvalue is within rounding of the unit circle)"
        reason = f"Stable by the eigen test ({eig_text}) but no certificate verified: {tried}."
    details = {"sampled": {"rate_hz": float(rate), "spectral_radius": rho,
                           "eigen_margin": delta, "least_damping": damp["least_damping"],
                           "worst_pole": damp["worst_pole"], "decay_rate": damp["decay_rate"],
                           "attempts": [{k: a[k] for k in ("method", "verified", "status",
                                                            "reason")} for a in attempts]}}
    return Certificate(order=1.0, verdict=verdict, stable=stable, certified=won is not None,
                       margin_rad=damp["angular_margin_rad"], distance_margin=1.0 - rho,
                       eigenvalues=z, unstable_eigenvalues=z[np.abs(z) >= 1.0],
                       method=won["method"] if won else "eigen test",
                       solver_status=(last or {}).get("status"), reason=reason,
                       checks=(last or {}).get("checks", {}), wall_s=time.perf_counter() - t0,
                       loop=loop, details=details, X=won["X"] if won else None)
