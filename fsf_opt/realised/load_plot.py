"""Plot of load time histories: the load record, and drift, absolute acceleration and
control force of several loops (uncontrolled and designs)."""

from __future__ import annotations

import io
from collections.abc import Mapping

import numpy as np

__all__ = ["plot_load_responses"]


def _largest(series: Mapping[str, np.ndarray]) -> str | None:
    return max(series, key=lambda k: float(np.max(np.abs(series[k])))) if series else None


def plot_load_responses(record: tuple[np.ndarray, np.ndarray],
                        responses: Mapping[str, dict], *, title: str = "") -> bytes:
    """A PNG (Agg backend; its bytes) with four panels: the load record, the
    output with the largest uncontrolled peak, the absolute acceleration with the largest
    uncontrolled peak, and every control force.

    Parameters
    ----------
    record : (t, a)
    responses : mapping of label to :func:`fsf_opt.realised.ground_motion.simulate_record`
        result; the key ``"uncontrolled"`` (if present) chooses the outputs shown.
    title : str
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    ref = responses.get("uncontrolled") or next(iter(responses.values()))
    out, acc = _largest(ref["outputs"]), _largest(ref["acceleration"])
    fig = Figure(figsize=(9.0, 10.0), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(4, 1, sharex=True)
    t, a = record
    axes[0].plot(t, a, color="0.3", lw=0.8)
    axes[0].set_ylabel("load")
    axes[0].set_title("load record", fontsize=10)
    for i, (key, r) in enumerate(responses.items()):
        style = dict(color="black", lw=0.9) if key == "uncontrolled" else \
            dict(color=f"C{i}", lw=0.9)
        if out is not None:
            axes[1].plot(r["t"], r["outputs"][out], label=key, **style)
        if acc is not None:
            axes[2].plot(r["t"], r["acceleration"][acc], label=key, **style)
        if key != "uncontrolled":
            for j, (act, u) in enumerate(r["force"].items()):
                axes[3].plot(r["t"], u, label=f"{key} {act}", color=f"C{i}", lw=0.9,
                             ls=("-", "--", ":", "-.")[j % 4])
    for ax, what in zip(axes[1:], (f"output {out}", f"absolute acceleration {acc}",
                                   "control force"), strict=True):
        ax.set_title(what, fontsize=10)
        ax.grid(alpha=0.3)
        if ax.lines:
            ax.legend(fontsize=8, loc="upper right")
    axes[0].grid(alpha=0.3)
    axes[3].set_xlabel("t [s]")
    if title:
        fig.suptitle(title)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    return buf.getvalue()
