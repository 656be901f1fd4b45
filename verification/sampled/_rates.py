"""The sampled-data loop of a design: certificate, index change and the certified rate range.

:func:`sampled_evidence` certifies the sampled-data loop of a design at one rate
(:mod:`fsf_opt.realised.sampled`, :func:`verification.sampled._sampled.certify_sampled`),
compares its index ``J_d`` (exact, intersample cost included) with the continuous
realised loop's ``J``, and finds the range of rates around the chosen one over which
the loop stays certified: a log-spaced sweep over
``[min(rate / 1000, f1 / 10), rate * 100]`` (``f1`` the lowest natural frequency in
Hz; Dask, :func:`fsf_opt.optimise.sweep.run_sweep`) refined by bisection (in ``log
rate``) at the first uncertified grid rate below and above the chosen one.  Stability
need not be monotone in the rate; the reported range is the connected certified
interval of the sweep that contains the chosen rate, to the bisection tolerance.
"""

from __future__ import annotations

import numpy as np

from fsf_opt.realised.discrete import MAX_RATE_HZ, discretise
from fsf_opt.realised.sampled import sampled_cost, sampled_loop

from ._sampled import certify_sampled

__all__ = ["sampled_evidence", "certified_range"]

_GRID = 16
_BISECT = 8


def _task(task: tuple) -> tuple[float, bool, str]:
    """``(rate, certified, verdict)`` of the sampled loop at one rate (no SDP)."""
    problem, design, rate, method, memory, delay = task
    ctrl = discretise(problem, design, rate, method=method, memory=memory)
    loop = sampled_loop(problem, design, ctrl, delay=delay)
    cert = certify_sampled(loop.A, rate, sdp=False)
    return rate, cert.certified, cert.verdict


def _bisect(spec: tuple, good: float, bad: float) -> float:
    """The certified end of ``[good, bad]`` after :data:`_BISECT` log-bisections."""
    for _ in range(_BISECT):
        mid = float(np.sqrt(good * bad))
        if _task(spec[:2] + (mid,) + spec[2:])[1]:
            good = mid
        else:
            bad = mid
    return good


def certified_range(problem, design, rate: float, *, method: str = "tustin",
                    memory: int | None = None, delay: bool = False,
                    scheduler: str | None = None) -> dict:
    """Lowest and highest rate of the certified interval containing ``rate`` (module doc).

    Returns
    -------
    dict
        ``min_rate_hz``, ``max_rate_hz`` (``None`` if ``rate`` itself is not
        certified), ``min_bounded``/``max_bounded`` (False when the interval reaches the
        end of the sweep), ``below_min``/``above_max`` (verdict of the grid rate beyond
        each end: ``"unstable"`` or ``"inconclusive"``, the latter when the loop is still
        stable but the certificate's numerical limit is reached), ``sweep_hz`` (lo, hi),
        ``grid`` ``[(rate, certified, verdict)]``.
    """
    from fsf_opt.optimise.sweep import run_sweep

    om = problem.structure.natural_frequencies()
    f1 = float(om[om > 0][0]) / (2 * np.pi) if np.any(om > 0) else rate
    lo, hi = min(rate / 1000.0, f1 / 10.0), min(MAX_RATE_HZ, rate * 100.0)
    rates = sorted(set(np.geomspace(lo, hi, _GRID).tolist()) | {float(rate)})
    spec = (problem, design, method, memory, delay)
    grid = run_sweep(_task, [(problem, design, r, method, memory, delay) for r in rates],
                     scheduler=scheduler)
    ok = {r: c for r, c, _ in grid}
    verdict = {r: v for r, _, v in grid}
    out = {"sweep_hz": [lo, hi], "grid": grid, "min_rate_hz": None, "max_rate_hz": None,
           "min_bounded": True, "max_bounded": True, "bisections": _BISECT}
    if not ok[float(rate)]:
        return out
    i = rates.index(float(rate))
    j = i
    while j > 0 and ok[rates[j - 1]]:
        j -= 1
    if j == 0:
        out["min_rate_hz"], out["min_bounded"] = rates[0], False
    else:
        out["min_rate_hz"] = _bisect(spec, rates[j], rates[j - 1])
        out["below_min"] = verdict[rates[j - 1]]
    k = i
    while k < len(rates) - 1 and ok[rates[k + 1]]:
        k += 1
    if k == len(rates) - 1:
        out["max_rate_hz"], out["max_bounded"] = rates[-1], False
    else:
        out["max_rate_hz"] = _bisect(spec, rates[k], rates[k + 1])
        out["above_max"] = verdict[rates[k + 1]]
    return out


def sampled_evidence(problem, design, rate: float, *, method: str = "tustin",
                     memory: int | None = None, delay: bool = False, sweep: bool = True,
                     scheduler: str | None = None, solver_options: dict | None = None,
                     J_realised: float | None = None) -> tuple:
    """Certificate, summary and unstable modes of the sampled-data loop at ``rate``.

    Returns
    -------
    cert : Certificate
    summary : dict
        ``rate_hz``, ``method``, ``delay``, ``memory``, ``n_states``, ``J_d``,
        ``J_realised``, ``J_change_pct``, ``least_damping``, ``worst_mode``,
        ``range`` (:func:`certified_range`) and ``index`` (what ``J_d`` is).
    poles : ndarray
        Equivalent continuous poles ``log(z) rate`` of the unstable eigenvalues.
    """
    ctrl = discretise(problem, design, rate, method=method, memory=memory)
    loop = sampled_loop(problem, design, ctrl, delay=delay)
    cert = certify_sampled(loop.A, ctrl.rate, solver_options=solver_options)
    if J_realised is None:
        from fsf_opt.realised.evaluate import objective

        J_realised = objective(problem, design)["J"]
    J_d = sampled_cost(loop) if cert.stable else float("inf")
    d = cert.details["sampled"]
    summary = {
        "rate_hz": ctrl.rate, "method": method, "delay": bool(delay), "memory": ctrl.memory,
        "n_states": int(loop.A.shape[0]), "J_d": J_d, "J_realised": float(J_realised),
        "J_change_pct": 100.0 * (J_d / J_realised - 1.0) if np.isfinite(J_d) else None,
        "index": "exact sampled-data index with the intersample cost (Van Loan), same Q, R, "
                 "X0 as the continuous realised loop",
        "least_damping": d["least_damping"], "worst_pole": d["worst_pole"],
        "spectral_radius": d["spectral_radius"],
    }
    if sweep:
        summary["range"] = certified_range(problem, design, ctrl.rate, method=method,
                                           memory=memory, delay=delay, scheduler=scheduler)
    bad = cert.unstable_eigenvalues
    poles = np.log(bad[np.abs(bad) > 0]) * ctrl.rate
    return cert, summary, poles


def _mode_text(md: dict) -> str:
    return (f"s = {md['s_real']:+.4g} {md['s_imag']:+.6g}i (growth {md['growth_rate']:.3g} 1/s "
            f"at {md['frequency_rad_s']:.5g} rad/s), nearest open-loop FE mode "
            f"{md['nearest_fe_mode']} ({md['nearest_fe_frequency_rad_s']:.5g} rad/s)")


def _range_text(r: dict | None) -> str:
    if not r or r.get("min_rate_hz") is None:
        return ""
    lo = f"{r['min_rate_hz']:.4g} Hz" if r["min_bounded"] else \
        f"<= {r['min_rate_hz']:.4g} Hz (bottom of the sweep)"
    hi = f"{r['max_rate_hz']:.4g} Hz" if r["max_bounded"] else \
        f">= {r['max_rate_hz']:.4g} Hz (top of the sweep)"
    beyond = "".join(f"; {w} {r[k]}" for k, w in (("below_min", "below the minimum"),
                                                   ("above_max", "above the maximum"))
                     if r.get(k))
    return (f" Certified for every swept rate from {lo} to {hi} (log sweep "
            f"{r['sweep_hz'][0]:.3g}-{r['sweep_hz'][1]:.3g} Hz, {r['bisections']} "
            f"bisections{beyond}).")


def sampled_part(problem, design, rate: float, *, nearest, method: str = "tustin",
                 memory: int | None = None, delay: bool = False, scheduler=None,
                 solver_options=None, J_realised: float | None = None,
                 sweep: bool = True) -> tuple:
    """``(cert, unstable_modes, finding, summary)`` of the sampled-data loop, for
    :func:`verification.design.certify_design`; ``nearest(problem, poles)`` maps poles to
    FE modes."""
    from fsf_opt.realised.discrete import band_warning

    cert, summary, poles = sampled_evidence(problem, design, rate, method=method,
                                            memory=memory, delay=delay, scheduler=scheduler,
                                            solver_options=solver_options,
                                            J_realised=J_realised, sweep=sweep)
    modes = nearest(problem, poles[poles.imag >= 0])
    wp = summary["worst_pole"]
    worst = nearest(problem, np.array([wp]))[0] if wp is not None else None
    summary["worst_mode"] = worst
    what = (f"The sampled-data loop at {summary['rate_hz']:g} Hz ({method} controller"
            + (f", memory {memory or summary['memory']} samples" if method == "gl" else "")
            + f", zero-order hold, {'one sample' if delay else 'no'} computation delay; "
            f"{summary['n_states']} states)")
    if cert.verdict == "unstable":
        text = f"{what} is UNSTABLE: {len(modes)} mode(s) grow. " + \
            " ".join(_mode_text(md) + "." for md in modes[:5])
    else:
        word = "CERTIFIED stable" if cert.certified else "stable by the eigen test but " \
            "INCONCLUSIVE (no certificate verified)"
        text = (f"{what} is {word} ({cert.method}; spectral radius "
                f"{summary['spectral_radius']:.9g}, least damping ratio "
                f"{summary['least_damping']:.3g} of the equivalent continuous poles, worst "
                f"mode {_mode_text(worst) if worst else 'none'}). J_d = {summary['J_d']:.6g} "
                f"against the continuous realised J = {summary['J_realised']:.6g} "
                f"({summary['J_change_pct']:+.3g} %; exact sampled-data index including the "
                "intersample cost).")
    text += _range_text(summary.get("range"))
    warn = band_warning(summary["rate_hz"], problem.band)
    if warn:
        text += f" Note: {warn}."
    return cert, modes, text, summary
