"""Human reports of a :class:`~verification.design.DesignCertificate`.

``certificate.md`` (plain-language findings, margins, evidence, unstable modes)
and ``poles.png``: the lambda-plane of the ideal loop with the Matignon stability
sector ``|arg lambda| = q pi/2`` and the principal-sheet boundary
``|arg lambda| = q pi``, and the s-plane of the physical poles (ideal
``s = lambda^n`` on the principal sheet, base order ``1/n``; realised-loop
eigenvalues).  Conventions: ``docs/conventions.md``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from fsf_opt._io import write_atomic

from .design import DesignCertificate


def markdown(
    cert: DesignCertificate, *, design_path: str = "", plot_name: str = "poles.png"
) -> str:
    """The Markdown report."""
    lines = [f"# Stability certificate: {cert.problem} ({cert.method})", ""]
    if design_path:
        lines += [f"Design: `{design_path}`", ""]
    lines += [f"**Verdict: {cert.verdict.upper()}**", "", "## Findings", ""]
    lines += [f"- {f}" for f in cert.findings]
    lines += [
        "",
        "## Loops",
        "",
        "| loop | states | order | verdict | eigen test | certificate | decided by | "
        "angular margin (rad) | distance margin | wall (s) |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for name, c in cert.loops.items():
        lines.append(
            f"| {name} | {_states(c)} | {c.order:.4g} | {c.verdict} | "
            f"{_eigen_word(c)} | "
            f"{'verified' if c.certified else 'none'} | {c.method} | "
            f"{c.margin_rad:.3e} | {c.distance_margin:.3e} | {c.wall_s:.2f} |"
        )
    if cert.robust is not None:
        r = cert.robust
        lines.append(
            f"| robust | {r.details.get('n_vertices', '?')} vertices | {r.order:.4g} | "
            f"{r.verdict} | {_eigen_word(r)} | "
            f"{'verified' if r.certified else 'none'} | {r.method} | "
            f"{r.margin_rad:.3e} | {r.distance_margin:.3e} | {r.wall_s:.2f} |"
        )
    if getattr(cert, "robust_box", None):
        from .robust import robust_table

        lines += ["", "## Robust box certificate", ""] + robust_table(cert.robust_box)
    lines += ["", "## Re-checks", ""]
    checked = list(cert.loops.items())
    if cert.robust is not None:
        checked.append(("robust", cert.robust))
    for name, c in checked:
        lines.append(f"- **{name}**: {c.reason}")
        if c.verdict == "inconclusive":
            lines.append(f"  - why inconclusive: {_why_inconclusive(c)}")
        for key, val in c.checks.items():
            lines.append(f"  - `{key}`: {val}")
    modes = [(n, m) for n, ms in cert.unstable_modes.items() for m in ms]
    if modes:
        lines += [
            "",
            "## Unstable modes",
            "",
            "| loop | Re s (1/s) | Im s (rad/s) | nearest FE mode | its frequency (rad/s) |",
            "| --- | --- | --- | --- | --- |",
        ]
        for n, m in modes:
            lines.append(
                f"| {n} | {m['s_real']:.4g} | {m['s_imag']:.6g} | "
                f"{m['nearest_fe_mode']} | {m['nearest_fe_frequency_rad_s']:.6g} |"
            )
    lines += [
        "",
        f"![pole map]({plot_name})",
        "",
        "A certificate is reported only after its matrices passed an independent numpy "
        "re-check with an explicit margin; a solver status alone never certifies.",
        "",
        "## Glossary",
        "",
    ]
    lines += [f"- **{term}**: {text}" for term, text in GLOSSARY]
    lines.append("")
    return "\n".join(lines)


#: One line per term that ``certificate.md`` uses (docs/conventions.md has the details).
GLOSSARY = (
    ("ideal loop", "the closed fractional loop D^(1/n) z = (A - B G* C_y) z on every FE mode; "
     "stable iff every eigenvalue has |arg lambda| > pi/(2n) (Matignon)."),
    ("realised loop", "the same feedback with each D^h replaced by its Oustaloup filter: an "
     "ordinary LTI system, stable iff every eigenvalue has Re < 0."),
    ("eigen test", "the exact stability test on the eigenvalues with a rounding-error radius "
     "for each; it decides 'unstable', a certificate alone decides 'certified'."),
    ("angular margin", "min |arg lambda| - pi/(2n) in rad (ideal loop); negative means "
     "unstable."),
    ("distance margin", "signed distance of the nearest eigenvalue to the unstable sector, "
     "divided by the spectral radius (scale-free; negative means unstable)."),
    ("smf LMI", "the Sabatier-Moze-Farges (2010) LMI for 0 < order < 1: a complex Hermitian "
     "X > 0 with A Q + Q' A' < 0, Q = Re(exp(i(1-order)pi/2) X)."),
    ("realified X", "the complex X = Xr + i Xi written as the real symmetric matrix "
     "[[Xr, -Xi], [Xi, Xr]]; X > 0 iff this matrix is > 0."),
    ("generic SDP", "one semidefinite program for the whole matrix (cvxpy + Clarabel), tried "
     "for at most 30 states."),
    ("modal blocks + perturbation bound", "above 30 states (or if the SDP fails): one LMI "
     "per block of the balanced real modal form, and a bound showing the off-block "
     "residual is smaller than the smallest per-block margin."),
    ("Lyapunov equation", "the realised loop certified by P > 0 solving A'P + PA = -I, "
     "re-checked in numpy."),
    ("common SDP over vertices", "one certificate shared by every vertex matrix of the "
     "parameter box; it covers their convex hull."),
    ("re-check", "numpy recomputes the smallest eigenvalue of the (realified) X and the "
     "largest eigenvalue of the LMI, each against an explicit relative margin."),
    ("argument principle (modal Nyquist)", "for a structure with an exact modal plant: the "
     "number of closed-loop poles with damping below a level is the proved winding number "
     "of det(I + G* P(s)) along the sector's boundary; no eigenvalues are computed, the "
     "least damping ratio is a proved bracket."),
    ("certified / unstable / inconclusive", "re-checked certificate and stable eigen test / "
     "eigen test finds a growing mode / eigen-stable but no certificate verified."),
)


def _states(c) -> int:
    """A loop's state count: its eigenvalues, or the modal Nyquist path's recorded size."""
    ny = c.details.get("nyquist")
    return ny["n_states"] if ny is not None and not c.eigenvalues.size else c.eigenvalues.size


def _eigen_word(c) -> str:
    """The eigen-test column: "stable", "unstable" or "undecided" (``eigen_decided`` False)."""
    if not c.eigen_decided:
        return "undecided"
    return "stable" if c.stable else "unstable"


def _why_inconclusive(c) -> str:
    status = getattr(c, "solver_status", None)
    text = f"solver status {status!r}" if status else "no solver status (no SDP was solved)"
    return f"{text}; no certificate passed the numpy re-check."


def pole_map(cert: DesignCertificate, path: str | Path) -> Path:
    """Write the two-panel pole map (PNG, atomically)."""
    return write_atomic(path, pole_map_png(cert))


def pole_map_png(cert: DesignCertificate) -> bytes:
    """The two-panel pole map as PNG bytes."""
    import io

    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(11, 4.8), dpi=110)
    FigureCanvasAgg(fig)
    ax1, ax2 = fig.subplots(1, 2)
    m = cert.base_order.denominator
    ideal = cert.loops.get("ideal")
    if _nyquist_loops(cert) and not (ideal is not None and ideal.eigenvalues.size):
        _nyquist_panel(ax1, cert)
    if ideal is not None and ideal.eigenvalues.size:
        lam = ideal.eigenvalues
        q = 1.0 / m
        r = max(float(np.max(np.abs(lam))), 1e-12) * 1.1
        wedge = np.linspace(-q * np.pi / 2, q * np.pi / 2, 50)
        ax1.fill(np.r_[0, r * np.cos(wedge)], np.r_[0, r * np.sin(wedge)], color="r",
                 alpha=0.08, label="unstable sector")
        for ang, style, label in (
            (q * np.pi / 2, "r-", f"stability sector |arg| = {q:.3g}pi/2"),
            (q * np.pi, "k--", f"principal sheet |arg| = {q:.3g}pi"),
        ):
            for sgn in (1, -1):
                ax1.plot(
                    [0, r * np.cos(ang)],
                    [0, sgn * r * np.sin(ang)],
                    style,
                    lw=1,
                    label=label if sgn == 1 else None,
                )
        bad = np.isin(lam, ideal.unstable_eigenvalues)
        ax1.plot(lam.real[~bad], lam.imag[~bad], "b.", ms=4, label="eigenvalues")
        if bad.any():
            ax1.plot(lam.real[bad], lam.imag[bad], "rx", ms=8, mew=2, label="unstable")
        ax1.set_title(f"ideal loop, lambda-plane (D^(1/n) z = A z, n = {m})")
        ax1.set_xlabel("Re lambda")
        ax1.set_ylabel("Im lambda")
        ax1.legend(fontsize=7, loc="lower left")
        ax1.set_aspect("equal", adjustable="datalim")
        principal = lam[np.abs(np.angle(lam)) <= np.pi / m + 1e-9]
        s = principal**m
        ax2.plot(s.real, s.imag, "o", mfc="none", mec="b", ms=7,
                 label="ideal: s = lambda^n (principal sheet)")
    elif not _nyquist_loops(cert):
        ax1.set_axis_off()
        ax1.text(0.5, 0.5, "ideal loop not certified in this run", ha="center")
    real = cert.loops.get("realised")
    if real is not None and real.eigenvalues.size:
        ev = real.eigenvalues
        ax2.plot(ev.real, ev.imag, "g+", ms=5, label="realised loop eigenvalues")
    if not any(c.eigenvalues.size for c in cert.loops.values()):
        ax2.text(0.5, 0.5, "no eigenvalues computed\n(modal Nyquist count)", ha="center",
                 transform=ax2.transAxes)
    # the mode lists hold one pole of each conjugate pair: mark both
    grow = [complex(md["s_real"], md["s_imag"]) for ms in cert.unstable_modes.values()
            for md in ms]
    if grow:
        g = np.array(grow + [z.conjugate() for z in grow if z.imag != 0])
        ax2.plot(g.real, g.imag, "rx", ms=9, mew=2, label="unstable (both conjugates)")
    ax2.axvline(0, color="r", lw=1)
    ax2.margins(0.2)
    ax2.set_xscale("symlog", linthresh=1e-2)
    ax2.set_yscale("symlog", linthresh=1.0)
    _sparse_symlog_ticks(ax2.xaxis, 1e-2, max_ticks=7)
    _sparse_symlog_ticks(ax2.yaxis, 1.0, max_ticks=11)
    ax2.set_title("physical poles, s-plane (symlog axes)")
    ax2.set_xlabel("Re s (1/s)")
    ax2.set_ylabel("Im s (rad/s)")
    if ax2.get_legend_handles_labels()[0]:
        ax2.legend(fontsize=7, loc="lower left")
    fig.suptitle(f"{cert.problem} ({cert.method}): {cert.verdict}")
    # fixed margins: tight_layout would render the figure once more just to measure it
    fig.subplots_adjust(left=0.07, right=0.985, bottom=0.11, top=0.88, wspace=0.25)
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    return buf.getvalue()


def _nyquist_loops(cert: DesignCertificate) -> dict:
    """The loops certified by the modal Nyquist count that carry a sampled curve."""
    return {name: c.details["nyquist"]["curve"] for name, c in cert.loops.items()
            if (c.details.get("nyquist") or {}).get("curve")}


def _nyquist_panel(ax, cert: DesignCertificate) -> None:
    """``f(i w) = det(I + G* P(i w))``, ``w >= 0``, of the modal Nyquist loops, radially
    compressed (``log10(1 + |f|)``) so that every decade shows; the origin is marked."""
    for (name, cv), style in zip(_nyquist_loops(cert).items(), ("b-", "g-"), strict=False):
        f = np.asarray(cv["f_re"], float) + 1j * np.asarray(cv["f_im"], float)
        mag = np.abs(f)
        z = np.where(mag > 0, np.log10(1 + mag) * f / np.where(mag > 0, mag, 1), 0)
        ax.plot(z.real, z.imag, style, lw=0.8, label=f"{name}: f(i w), w >= 0")
        ax.plot(z.real, -z.imag, style, lw=0.4, alpha=0.5)
    ax.plot([0], [0], "r+", ms=12, mew=2, label="origin (winding counts unstable poles)")
    ax.set_title("modal Nyquist: det(I + G* P(i w)), radius log10(1 + |f|)")
    ax.set_xlabel("Re (compressed)")
    ax.set_ylabel("Im (compressed)")
    ax.legend(fontsize=7, loc="lower left")
    ax.set_aspect("equal", adjustable="datalim")


def _sparse_symlog_ticks(axis, linthresh: float, *, max_ticks: int) -> None:
    """Ticks at 0 and +-10^k on a symlog axis, every ``step``-th decade so that at most
    ``max_ticks`` labels are drawn (the default locator crowds them until they overlap)."""
    lo, hi = axis.get_view_interval()
    top = max(abs(lo), abs(hi), linthresh * 10)
    k0 = int(np.ceil(np.log10(linthresh)))
    k1 = int(np.floor(np.log10(top)))
    decades = list(range(k0, k1 + 1))
    sides = int(lo < 0) + int(hi > 0)
    step = 1
    while 1 + sides * len(decades[::step]) > max_ticks and step < len(decades):
        step += 1
    keep = decades[::-1][::step][::-1]  # always keep the largest decade
    ticks = [0.0] + [10.0**k for k in keep if hi > 0] + [-(10.0**k) for k in keep if lo < 0]
    ticks = sorted(t for t in ticks if lo <= t <= hi)
    axis.set_ticks(ticks, [_pow10_label(t) for t in ticks])
    axis.set_minor_locator(_NullLocator())


def _pow10_label(t: float) -> str:
    if t == 0:
        return "0"
    k = int(round(np.log10(abs(t))))
    return f"{'-' if t < 0 else ''}$10^{{{k}}}$"


def _NullLocator():
    from matplotlib.ticker import NullLocator

    return NullLocator()


def write_report(
    cert: DesignCertificate, out_dir: str | Path, *, design_path: str = ""
) -> dict[str, Path]:
    """Write ``certificate.json``, ``certificate.md`` and ``poles.png`` into ``out_dir``,
    replaced together (:func:`fsf_opt._io.write_artefacts`): all three are rendered
    before any is written."""
    from fsf_opt._io import json_bytes, write_artefacts

    paths = write_artefacts(out_dir, {
        "certificate.json": json_bytes(cert.to_dict()),
        "certificate.md": markdown(cert, design_path=design_path),
        "poles.png": pole_map_png(cert),
    })
    return {"json": paths["certificate.json"], "plot": paths["poles.png"],
            "markdown": paths["certificate.md"]}
