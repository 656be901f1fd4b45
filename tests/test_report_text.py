"""Texts and plots of the reports (issue 10): certificate.md glossary, robust findings,
the reason of an inconclusive verdict, the pole map and bench.png."""

from __future__ import annotations

import dataclasses
import re
from fractions import Fraction

import numpy as np
import pytest
from matplotlib.figure import Figure

from fsf_opt.thesis.baseline import transform_baseline
from verification import certify
from verification.design import DesignCertificate, certify_design
from verification.design._findings import _sentence
from verification.report import GLOSSARY, markdown, pole_map

TERMS = ("smf LMI", "realified X", "generic SDP", "modal blocks + perturbation bound",
         "distance margin", "eigen test", "Lyapunov equation", "common SDP over vertices")


@pytest.fixture()
def captured_figures(monkeypatch):
    """Figures passed to ``Figure.savefig`` (the PNG is still written)."""
    figs = []
    orig = Figure.savefig

    def savefig(self, *args, **kwargs):
        figs.append(self)
        return orig(self, *args, **kwargs)

    monkeypatch.setattr(Figure, "savefig", savefig)
    return figs


@pytest.fixture(scope="module")
def robust_cert(two_dof):
    """two_dof thesis transform, both loops, +-5 % robustness (a few samples)."""
    design = transform_baseline(two_dof).design
    return certify_design(two_dof, design, loop="both", robust=5.0, samples=4)


def _toy_unstable() -> DesignCertificate:
    """A 4-state ideal loop at order 1/2 with one unstable pair 1 +- 0.5i."""
    A = np.array([[1.0, -0.5, 0, 0], [0.5, 1.0, 0, 0], [0, 0, -1.0, -1.0], [0, 0, 1.0, -1.0]])
    cert = certify(A, 0.5)
    assert cert.verdict == "unstable"
    s = complex(1, 0.5) ** 2
    mode = {"s_real": s.real, "s_imag": s.imag, "frequency_rad_s": s.imag,
            "growth_rate": s.real, "nearest_fe_mode": 1, "nearest_fe_frequency_rad_s": 1.0}
    return DesignCertificate(problem="toy", method="transform", loops={"ideal": cert},
                             unstable_modes={"ideal": [mode]}, base_order=Fraction(1, 2),
                             findings=("toy finding.",))


# ------------------------------------------------------------------ certificate.md
def test_glossary_explains_every_term_the_report_uses(robust_cert):
    md = markdown(robust_cert)
    assert "## Glossary" in md
    glossary = md[md.index("## Glossary"):]
    body = md[:md.index("## Glossary")]
    defined = {term for term, _ in GLOSSARY}
    for term in TERMS:
        assert term in defined
        assert f"**{term}**:" in glossary
    # every "decided by" method of the loops table is a glossary term
    for c in [*robust_cert.loops.values(), robust_cert.robust]:
        assert c.method in defined, c.method
    for term in ("smf LMI", "distance margin", "generic SDP", "realified"):
        if term in body:
            assert term in glossary
    for _term, text in GLOSSARY:  # one line each
        assert "\n" not in text and text.endswith(".")


def test_inconclusive_reason_and_solver_status_are_in_the_markdown(robust_cert):
    rob = dataclasses.replace(robust_cert.robust, verdict="inconclusive", certified=False,
                              solver_status="infeasible",
                              reason="Inconclusive: no smf LMI certificate verified: "
                                     "solver status 'infeasible'.")
    md = markdown(dataclasses.replace(robust_cert, robust=rob))
    rechecks = md[md.index("## Re-checks"):md.index("## Glossary")]
    assert "- **robust**: Inconclusive" in rechecks
    assert "why inconclusive: solver status 'infeasible'" in rechecks


def test_robust_findings_are_separate_sentences(robust_cert):
    rob = [f for f in robust_cert.findings if f.startswith("Robustness")]
    assert len(rob) == 2
    for f in rob:
        assert not re.search(r"\) [A-Z]", f), f          # "...) A common": a lost full stop
        assert all(part[:1].isupper() for part in f.split(". ")[1:]), f
        assert ") A common" not in f and f.endswith(".")
    if robust_cert.robust.verdict == "inconclusive":
        assert robust_cert.robust.reason.rstrip(".") in rob[0]


def test_sentence():
    assert _sentence("eigen test: all stable (sampled)") == "Eigen test: all stable (sampled)."
    assert _sentence("Done.") == "Done."
    assert _sentence("") == ""


# ------------------------------------------------------------------ poles.png
def test_pole_map_marks_both_conjugates_and_uses_n(tmp_path, captured_figures):
    cert = _toy_unstable()
    path = pole_map(cert, tmp_path / "poles.png")
    assert path.stat().st_size > 1000
    fig = captured_figures[-1]
    ax1, ax2 = fig.axes
    labels = [t.get_text() for t in ax2.get_legend().get_texts()]
    assert any("lambda^n" in t for t in labels) and not any("lambda^m" in t for t in labels)
    (marks,) = [ln for ln in ax2.get_lines() if ln.get_label() == "unstable (both conjugates)"]
    y = np.asarray(marks.get_ydata())
    assert (y > 0).sum() == 1 and (y < 0).sum() == 1
    assert "n = 2" in ax1.get_title()


def test_pole_map_symlog_ticks_are_sparse(tmp_path, captured_figures):
    pole_map(_toy_unstable(), tmp_path / "poles.png")
    ax2 = captured_figures[-1].axes[1]
    xt = [t for t in ax2.get_xticks() if ax2.get_xlim()[0] <= t <= ax2.get_xlim()[1]]
    yt = [t for t in ax2.get_yticks() if ax2.get_ylim()[0] <= t <= ax2.get_ylim()[1]]
    assert 2 <= len(xt) <= 7 and 2 <= len(yt) <= 11
    assert len(ax2.xaxis.get_minorticklocs()) == 0


def test_sparse_ticks_on_a_wide_axis(tmp_path):
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    from verification.report import _sparse_symlog_ticks

    fig = Figure()
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    ax.plot([-1e3, 1e3], [0, 1])
    ax.set_xscale("symlog", linthresh=1e-2)
    ax.set_xlim(-5e3, 5e3)
    _sparse_symlog_ticks(ax.xaxis, 1e-2, max_ticks=7)
    ticks = ax.get_xticks()
    assert len(ticks) <= 7 and 0.0 in ticks and 1e3 in ticks and -1e3 in ticks
    # the labels do not overlap once drawn
    fig.canvas.draw()
    boxes = [t.get_window_extent() for t in ax.get_xticklabels() if t.get_text()]
    boxes.sort(key=lambda b: b.x0)
    assert all(a.x1 <= b.x0 for a, b in zip(boxes, boxes[1:], strict=False))


# ------------------------------------------------------------------ bench.png
def _row(problem, method, ratio, stable=True):
    return {"problem": problem, "method": method, "ratio": ratio, "stable": stable,
            "ideal": "certified" if stable else "unstable"}


def test_bench_plot_one_colour_per_method_legend_only_for_present(tmp_path,
                                                                   captured_figures):
    from matplotlib.colors import to_hex

    from fsf_opt.commands.bench import bench_plot

    rows = [_row("two_dof", "lqr", 1.0), _row("two_dof", "transform", 1.0129),
            _row("two_dof", "nlp", 1.0005)]
    bench_plot(rows)
    ax = captured_figures[-1].axes[0]
    leg = ax.get_legend()
    assert [t.get_text() for t in leg.get_texts()] == ["transform", "nlp"]
    colours = [to_hex(p.get_facecolor()) for p in leg.get_patches()]
    assert len(set(colours)) == 2
    bars = {to_hex(p.get_facecolor()) for p in ax.patches}
    assert bars == set(colours)

    rows.append(_row("abe_beam", "reduced", float("inf"), stable=False))
    bench_plot(rows)
    ax = captured_figures[-1].axes[0]
    leg = ax.get_legend()
    assert [t.get_text() for t in leg.get_texts()] == ["reduced", "transform", "nlp"]
    assert len({to_hex(p.get_facecolor()) for p in leg.get_patches()}) == 3
    assert any(t.get_text() == "unstable" for t in ax.texts)
