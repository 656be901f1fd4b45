"""Plain-language findings of a design certificate, and the physical modes they name.

Used by :func:`verification.design.certify_design`: the nearest open-loop FE mode of each
growing pole, the spillover diagnosis of a design built on retained modes only, and one
sentence per loop.
"""

from __future__ import annotations

import numpy as np

from fsf_opt.fractional.design import Design
from fsf_opt.model.problem import Problem

from .._certificate import Certificate


def nearest_modes(problem: Problem, poles: np.ndarray) -> list[dict]:
    om = problem.structure.natural_frequencies()
    out = []
    for s in poles:
        k = int(np.argmin(np.abs(om - abs(s.imag)))) if om.size else -1
        out.append(
            {
                "s_real": float(s.real),
                "s_imag": float(s.imag),
                "frequency_rad_s": float(abs(s.imag)),
                "growth_rate": float(s.real),
                "nearest_fe_mode": k + 1,
                "nearest_fe_frequency_rad_s": float(om[k]) if k >= 0 else None,
            }
        )
    return out


def _unique_upper(poles: np.ndarray) -> np.ndarray:
    """One of each conjugate pair (``Im >= 0``), sorted by frequency."""
    p = np.asarray(poles, dtype=complex)
    scale = max(1.0, float(np.max(np.abs(p)))) if p.size else 1.0
    p = p[p.imag >= -1e-12 * scale]
    return p[np.argsort(np.abs(p.imag))]


def _spillover_findings(design: Design, unstable: dict) -> list[str]:
    """Explain growing modes of a design built on retained modes (thesis transforms)."""
    k = design.info.get("retained_modes")
    modes = sorted({m["nearest_fe_mode"] for ms in unstable.values() for m in ms})
    if not modes or not isinstance(k, int):
        return []
    outside = [m for m in modes if m > k]
    text = (f"The {design.method} design was built on the first {k} modes only (the thesis "
            f"keeps the principal-sheet modes it retains and checks nothing else). ")
    if len(outside) == len(modes):
        text += (f"Every growing mode is a left-out mode (FE modes {_ranges(outside)}): this is "
                 "spillover; the feedback that reproduces LQR on the retained modes destabilises "
                 "the modes outside them.")
    else:
        inside = [m for m in modes if m <= k]
        text += (f"Growing modes near retained FE modes {_ranges(inside)} and left-out modes "
                 f"{_ranges(outside) or 'none'}.")
    return [text]


def _sentence(text: str) -> str:
    """``text`` as a sentence: capital first letter, closing full stop."""
    text = str(text).strip()
    if not text:
        return text
    text = text[0].upper() + text[1:]
    return text if text[-1] in ".!?" else text + "."


def _ranges(nums: list[int]) -> str:
    return ", ".join(str(n) for n in nums)


def _scaling_text(scaling: dict) -> str:
    return ", ".join(f"{k} x {v:.4f}" for k, v in scaling.items())


def _names(problem: Problem) -> list[str]:
    from fsf_opt.model.perturb import parameter_names

    return list(parameter_names(problem))


def _finding(
    name: str,
    cert: Certificate,
    modes: list[dict],
    n: int,
    m: int,
    *,
    band: tuple[float, float] | None = None,
    sections: int | None = None,
    rolloff=None,
) -> str:
    roll = "" if rolloff is None else f", {rolloff.describe()}"
    what = (
        f"The ideal fractional loop ({n} states, base order 1/{m}, every FE mode)"
        if name == "ideal"
        else f"The realised loop ({n} states; Oustaloup band [{band[0]:g}, {band[1]:g}] rad/s, "
        f"{sections} sections{roll})"
    )
    if cert.details.get("nyquist") is not None:
        return _nyquist_text(what, cert)
    if cert.verdict == "certified":
        margin = (
            f"angular margin {cert.margin_rad:.3g} rad" if name == "ideal" else _regional_text(cert)
        )
        return f"{what} is CERTIFIED stable by {cert.method} ({margin})."
    if cert.verdict == "unstable":
        lines = [f"{what} is UNSTABLE: {len(modes)} mode(s) grow."]
        for md in modes[:5]:
            lines.append(
                f"s = {md['s_real']:+.4g} {md['s_imag']:+.6g}i (growth "
                f"{md['growth_rate']:.3g} 1/s at {md['frequency_rad_s']:.5g} rad/s), "
                f"nearest open-loop FE mode {md['nearest_fe_mode']} "
                f"({md['nearest_fe_frequency_rad_s']:.5g} rad/s)."
            )
        if len(modes) > 5:
            lines.append(f"... and {len(modes) - 5} more.")
        return " ".join(lines)
    return (
        f"{what} is stable by the exact eigenvalue test (angular margin "
        f"{cert.margin_rad:.3g} rad) but no certificate verified: INCONCLUSIVE. "
        f"{cert.reason}"
    )


def _regional_text(cert: Certificate) -> str:
    reg = cert.details.get("regional") or {}
    parts = []
    for key, label in (("decay_rate", "decay rate"), ("min_damping", "minimum damping ratio")):
        r = reg.get(key)
        if isinstance(r, dict) and r.get("eigen") is not None:
            parts.append(f"{label} {r['eigen']:.3g}")
    return ", ".join(parts) or f"angular margin {cert.margin_rad:.3g} rad"


def _nyquist_text(what: str, cert: Certificate) -> str:
    """The finding of a loop certified by the modal Nyquist count (no eigenvalues)."""
    ny, ch = cert.details["nyquist"], cert.checks
    how = (f"the argument principle (modal Nyquist count of det(I + G* P(s)) over "
           f"{ch.get('segments')} proved segments)")
    if cert.verdict == "unstable":
        return (f"{what} is UNSTABLE: {how} finds {ch.get('winding_count_rhp')} closed-loop "
                "pole(s) in the right half plane (their locations are not computed on this "
                "path).")
    if cert.verdict == "certified":
        lo, hi = ny["damping_bracket"]
        least = (f"least damping ratio in [{lo:.3g}, {hi:.3g}]" if hi is not None else
                 f"least damping ratio at least {lo:.3g} (the search stops there, below the "
                 f"least open-loop damping {ny['least_open_loop_damping']:.3g})")
        return f"{what} is CERTIFIED stable by {how}: {least}."
    return f"{what}: INCONCLUSIVE ({how} not completed). {_sentence(cert.reason)}"
