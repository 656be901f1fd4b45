"""Damping margins of a design's loops and the modes its feedback cannot touch.

A stable loop is only as good as its least-damped physical pole.  This module gives

* the **least damping ratio** ``zeta = -Re s / |s|`` of the physical poles: for the
  ideal loop ``s = lambda^n`` of the principal-sheet eigenvalues (``|arg lambda| <
  pi/n``; the others are not poles of the structure, docs/conventions.md), for the
  realised loop its LTI eigenvalues;
* the **floor** an engineer requires (``--min-damping``, else ``[uncertainty]
  min_damping``, else :data:`DEFAULT_MIN_DAMPING`) and every pole below it (**marginal**),
  with its frequency, nearest open-loop FE mode and the reason the feedback leaves it
  alone: *not reached by the actuator* (``|phi_i' D|`` below :data:`WEAK` times the
  largest over the modes, mass-normalised ``phi_i``), *not seen by the sensors*
  (``max |phi_i(dof)|`` over the channel DOFs below ``WEAK`` times the largest), or
  *above the realisation band* (``omega_i`` above the Oustaloup band, where the realised
  channels are no longer fractional).

The default floor 1e-4 (0.01 % of critical) is below the inherent damping of any real
structure (0.1-2 %, e.g. Ewins 2000, *Modal Testing*, §2.3) yet far above what floating
point resolves on the thesis's undamped models (a pole with ``zeta = 2e-7`` at 80 krad/s
is a design sitting on an eigenvalue-rounding floor, not a damped loop).
"""

from __future__ import annotations

import numpy as np

from fsf_opt.fractional.design import Design
from fsf_opt.model.problem import Problem

#: The default required damping ratio of every closed-loop physical pole.
DEFAULT_MIN_DAMPING = 1e-4
#: Relative modal controllability/observability below which a mode counts as untouched.
WEAK = 1e-3


def physical_damping(eigenvalues: np.ndarray, kind: str, n: int) -> tuple[np.ndarray,
                                                                           np.ndarray]:
    """``(s, zeta)`` of the physical poles (one per conjugate pair, ``Im s >= 0``)."""
    lam = np.asarray(eigenvalues, complex)
    if kind == "ideal":
        lam = lam[np.abs(np.angle(lam)) < np.pi / n]
        s = lam ** n
    else:
        s = lam
    s = s[s.imag >= -1e-12 * max(1.0, float(np.max(np.abs(s), initial=0.0)))]
    mag = np.abs(s)
    zeta = np.where(mag > 0, -s.real / np.where(mag > 0, mag, 1.0), 0.0)
    return s, zeta


def mode_reasons(problem: Problem, design: Design) -> list[dict]:
    """Per FE mode: frequency, relative controllability / observability and reasons."""
    from scipy.linalg import eigh

    s = problem.structure
    lam, phi = eigh(s.K, s.M)
    om = np.sqrt(np.clip(lam, 0.0, None))
    ctrl = np.linalg.norm(phi.T @ s.D, axis=1)
    idx = sorted({s.dof_index(c.dof) for c in design.channels})
    obs = np.max(np.abs(phi[idx]), axis=0)
    ctrl_rel = ctrl / max(float(ctrl.max()), 1e-300)
    obs_rel = obs / max(float(obs.max()), 1e-300)
    out = []
    for i in range(om.size):
        why = []
        if ctrl_rel[i] < WEAK:
            why.append("not reached by the actuator")
        if obs_rel[i] < WEAK:
            why.append("not seen by the sensors")
        if om[i] > problem.band[1]:
            why.append(f"above the realisation band ({problem.band[1]:g} rad/s)")
        out.append({"mode": i + 1, "frequency_rad_s": float(om[i]),
                    "controllability": float(ctrl_rel[i]), "observability": float(obs_rel[i]),
                    "reasons": why})
    return out


def damping_report(problem: Problem, design: Design, loops: dict, floor: float, m: int
                   ) -> dict:
    """Least damping of each loop's physical poles and the marginal poles below ``floor``.

    Parameters
    ----------
    loops
        ``{name: Certificate}`` (their ``eigenvalues``); ideal loops have base ``1/m``.
    """
    modes = mode_reasons(problem, design)
    om = np.array([md["frequency_rad_s"] for md in modes])
    out: dict = {"floor": float(floor), "loops": {}}
    for name, cert in loops.items():
        if cert.details.get("nyquist") is not None:
            if name in ("ideal", "realised") and cert.certified:
                out["loops"][name] = _bracket_entry(cert.details["nyquist"], floor)
            continue
        kind = "ideal" if name == "ideal" else "realised"
        s, zeta = physical_damping(cert.eigenvalues, kind, m)
        if name not in ("ideal", "realised") or s.size == 0 or not cert.stable:
            continue  # an unstable loop's growing modes are reported as unstable modes
        k = int(np.argmin(zeta))
        marg = []
        for j in np.flatnonzero(zeta < floor)[np.argsort(np.abs(s[zeta < floor].imag))]:
            fe = int(np.argmin(np.abs(om - abs(s[j].imag))))
            marg.append({"s_real": float(s[j].real), "s_imag": float(s[j].imag),
                         "frequency_rad_s": float(abs(s[j])), "damping": float(zeta[j]),
                         "nearest_fe_mode": fe + 1,
                         "reasons": modes[fe]["reasons"] or ["weakly damped by the feedback"]})
        out["loops"][name] = {"least_damping": float(zeta[k]),
                              "at_frequency_rad_s": float(abs(s[k])),
                              "marginal": marg}
    return out


def _bracket_entry(ny: dict, floor: float) -> dict:
    """The damping entry of a loop certified by the modal Nyquist count
    (:mod:`verification.nyquist._nyquist_cert`): ``least_damping`` is the proved lower end of the
    bracket, ``least_damping_upper`` its upper end (``None``: no pole found below the
    top of the search), ``marginal`` one entry with the proved count below the floor."""
    lo, hi = ny["damping_bracket"]
    marg = []
    if ny["floor_count"]:
        marg.append({"count": int(ny["floor_count"]), "damping_below": float(floor),
                     "frequency_rad_s": None, "damping": None, "nearest_fe_mode": None,
                     "reasons": ["counted by the argument principle (locations not computed)"]})
    return {"least_damping": float(lo), "least_damping_upper": hi, "at_frequency_rad_s": None,
            "marginal": marg, "bracket": True}


def marginal_text(report: dict) -> list[str]:
    """Plain-language findings for the loops below the floor."""
    lines = []
    for name, rep in report["loops"].items():
        if not rep["marginal"]:
            continue
        if rep.get("bracket"):
            n = rep["marginal"][0]["count"]
            top = rep["least_damping_upper"]
            lines.append(
                f"The {name} loop is MARGINAL: stable, but the argument principle counts {n} "
                f"physical pole(s) (both of each conjugate pair) with a damping ratio below "
                f"the required {report['floor']:.3g} (least damping in "
                f"[{rep['least_damping']:.3g}, {top:.3g}]).")
            continue
        shown = "; ".join(
            f"{md['frequency_rad_s']:.5g} rad/s, zeta {md['damping']:.2g} (FE mode "
            f"{md['nearest_fe_mode']}: {', '.join(md['reasons'])})" for md in rep["marginal"][:6])
        more = f"; ... and {len(rep['marginal']) - 6} more" if len(rep["marginal"]) > 6 else ""
        lines.append(
            f"The {name} loop is MARGINAL: stable, but {len(rep['marginal'])} physical pole(s) "
            f"have a damping ratio below the required {report['floor']:.3g} (least "
            f"{rep['least_damping']:.3g} at {rep['at_frequency_rad_s']:.5g} rad/s): "
            f"{shown}{more}.")
    return lines
