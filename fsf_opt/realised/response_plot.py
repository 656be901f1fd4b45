"""Response plots: displacement, velocity and control effort of several loops."""

from __future__ import annotations

import io
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from fsf_opt._errors import InputError
from fsf_opt._io import write_atomic
from fsf_opt.fractional.responses import StructureResponse

__all__ = ["plot_responses"]


def plot_responses(results: Mapping[str, StructureResponse], path: str | Path, *,
                   dofs: Sequence[str] | None = None, reference: str = "lqr",
                   title: str = "") -> Path:
    """Displacement, velocity and control-effort panels of several responses, as a PNG.

    Parameters
    ----------
    results : mapping of label to StructureResponse
        E.g. ``{"lqr": ..., "transform": ..., "nlp": ...}``, all of one structure.
    path : str or Path
        PNG file, written atomically (temporary file in the same directory, then
        ``os.replace``).
    dofs : sequence of str, optional
        DOF labels to show (one column each); default all DOFs if there are at most 3,
        else the 3 with the largest peak displacement.
    reference : str
        Label drawn as the black dashed reference (full-state LQR), if present.
    title : str
        Figure title.

    Returns
    -------
    Path
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    first, dofs = _check_results(results, dofs)
    cols = [first.dof(d) for d in dofs]
    acts = [j for j, _ in enumerate(first.actuator_labels)
            if any(np.any(np.nan_to_num(r.u[:, j], posinf=1, neginf=1) != 0)
                   for r in results.values())]
    ncol = max(len(cols), len(acts), 1)
    fig = Figure(figsize=(4.2 * ncol, 8.4), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(3, ncol, squeeze=False)
    palette = ["tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown"]
    order = sorted(results, key=lambda k: k != reference)
    for i, key in enumerate(order):
        r = results[key]
        ref = key == reference
        style = dict(color="black", ls="--", lw=1.4, zorder=5) if ref else \
            dict(color=palette[(i - 1 if reference in results else i) % len(palette)], lw=1.1)
        name = key if r.loop in key else f"{key} ({r.loop})"
        if ref:
            name += ", reference"
        for c, col in enumerate(cols):
            axes[0, c].plot(r.t, r.w[:, col], label=name, **style)
            axes[1, c].plot(r.t, r.v[:, col], label=name, **style)
        for c, j in enumerate(acts):
            u = np.where(np.isfinite(r.u[:, j]), r.u[:, j], np.nan)
            axes[2, c].plot(r.t, u, label=name, **style)
    _label_axes(axes, ncol, first, cols, acts)
    handles, names = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, names, loc="outside lower center", ncols=min(len(names), 4),
               fontsize=9, frameon=False)
    if title:
        fig.suptitle(title)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    return write_atomic(path, buf.getvalue())


def _check_results(results, dofs):
    """The first response and the DOFs to show (default: the 3 largest peaks)."""
    if not results:
        raise InputError("`results` must contain at least one response")
    for key, r in results.items():
        if not isinstance(r, StructureResponse):
            raise InputError(f"`results[{key!r}]` must be a StructureResponse; got "
                             f"{type(r).__name__}")
    first = next(iter(results.values()))
    labels = first.dof_labels
    if any(r.dof_labels != labels for r in results.values()):
        raise InputError("`results` must all be responses of the same structure (DOF labels "
                         "differ)")
    if dofs is None:
        peak = np.max([np.max(np.abs(r.w), axis=0) for r in results.values()], axis=0)
        dofs = [labels[i] for i in sorted(np.argsort(-peak)[:3])] if len(labels) > 3 \
            else list(labels)
    return first, dofs


def _label_axes(axes, ncol, first, cols, acts) -> None:
    """Titles, labels and grids of the panels; unused panels hidden."""
    labels = first.dof_labels
    for c in range(ncol):
        for row, (what, fmt) in enumerate((("displacement", "{}"), ("velocity", "d{}/dt"))):
            ax = axes[row, c]
            if c < len(cols):
                ax.set_title(f"{what} {labels[cols[c]]}", fontsize=10)
                ax.set_ylabel(fmt.format(labels[cols[c]]))
                ax.grid(alpha=0.3)
            else:
                ax.set_visible(False)
        ax = axes[2, c]
        if c < len(acts):
            ax.set_title(f"control effort {first.actuator_labels[acts[c]]}", fontsize=10)
            ax.set_ylabel("u")
            ax.grid(alpha=0.3)
        else:
            ax.set_visible(False)
        axes[2, c].set_xlabel("t [s]")
