"""Human reports of a :class:`~verification.design.DesignCertificate`.

``certificate.md`` (plain-language findings, margins, evidence, unstable modes)
and ``poles.png``: the lambda-plane of the ideal loop with the Matignon stability
sector ``|arg lambda| = q pi/2`` and the principal-sheet boundary
``|arg lambda| = q pi``, and the s-plane of the physical poles (ideal
``s = lambda^m`` on the principal sheet; realised-loop eigenvalues).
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
            f"| {name} | {c.eigenvalues.size} | {c.order:.4g} | {c.verdict} | "
            f"{'stable' if c.stable else 'unstable'} | "
            f"{'verified' if c.certified else 'none'} | {c.method} | "
            f"{c.margin_rad:.3e} | {c.distance_margin:.3e} | {c.wall_s:.2f} |"
        )
    if cert.robust is not None:
        r = cert.robust
        lines.append(
            f"| robust | {r.details.get('n_vertices', '?')} vertices | {r.order:.4g} | "
            f"{r.verdict} | {'stable' if r.stable else 'unstable'} | "
            f"{'verified' if r.certified else 'none'} | {r.method} | "
            f"{r.margin_rad:.3e} | {r.distance_margin:.3e} | {r.wall_s:.2f} |"
        )
    lines += ["", "## Re-checks", ""]
    for name, c in cert.loops.items():
        lines.append(f"- **{name}**: {c.reason}")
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
    ]
    return "\n".join(lines)


def pole_map(cert: DesignCertificate, path: str | Path) -> Path:
    """Write the two-panel pole map (PNG, atomically)."""
    import io

    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(11, 4.8), dpi=110)
    FigureCanvasAgg(fig)
    ax1, ax2 = fig.subplots(1, 2)
    m = cert.base_order.denominator
    ideal = cert.loops.get("ideal")
    if ideal is not None:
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
        ax1.set_title(f"ideal loop, lambda-plane (D^(1/{m}) z = A z)")
        ax1.set_xlabel("Re lambda")
        ax1.set_ylabel("Im lambda")
        ax1.legend(fontsize=7, loc="lower left")
        ax1.set_aspect("equal", adjustable="datalim")
        principal = lam[np.abs(np.angle(lam)) <= np.pi / m + 1e-9]
        s = principal**m
        ax2.plot(s.real, s.imag, "o", mfc="none", mec="b", ms=7,
                 label="ideal: s = lambda^m (principal sheet)")
    else:
        ax1.set_axis_off()
        ax1.text(0.5, 0.5, "ideal loop not certified in this run", ha="center")
    real = cert.loops.get("realised")
    if real is not None:
        ev = real.eigenvalues
        ax2.plot(ev.real, ev.imag, "g+", ms=5, label="realised loop eigenvalues")
    for modes in cert.unstable_modes.values():
        for md in modes:
            ax2.plot(md["s_real"], md["s_imag"], "rx", ms=9, mew=2)
    ax2.axvline(0, color="r", lw=1)
    ax2.margins(0.2)
    ax2.set_xscale("symlog", linthresh=1e-2)
    ax2.set_yscale("symlog", linthresh=1.0)
    ax2.set_title("physical poles, s-plane (symlog axes)")
    ax2.set_xlabel("Re s (1/s)")
    ax2.set_ylabel("Im s (rad/s)")
    ax2.legend(fontsize=7, loc="lower left")
    fig.suptitle(f"{cert.problem} ({cert.method}): {cert.verdict}")
    # fixed margins: tight_layout would render the figure once more just to measure it
    fig.subplots_adjust(left=0.07, right=0.985, bottom=0.11, top=0.88, wspace=0.25)
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    return write_atomic(path, buf.getvalue())


def write_report(
    cert: DesignCertificate, out_dir: str | Path, *, design_path: str = ""
) -> dict[str, Path]:
    """Write ``certificate.json``, ``certificate.md`` and ``poles.png`` into ``out_dir``."""
    from fsf_opt._io import write_json

    out = Path(out_dir)
    paths = {
        "json": write_json(out / "certificate.json", cert.to_dict()),
        "plot": pole_map(cert, out / "poles.png"),
    }
    paths["markdown"] = write_atomic(
        out / "certificate.md", markdown(cert, design_path=design_path)
    )
    return paths
