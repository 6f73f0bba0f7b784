"""Closed-loop trajectories as an engineer reads them: CVs with set-points and limits, MVs."""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from mpmkit.data import Record

__all__ = ["plot_trajectories"]

_MAX_POINTS = 4000


def plot_trajectories(record: Record, title: str = ""):
    """One panel per CV (measured, set-point, limits) and per MV (applied, limits).

    Returns
    -------
    matplotlib.figure.Figure
        Not managed by pyplot: no backend is chosen or forced, so it saves the same
        headless and shows inline in a notebook.

    Examples
    --------
    >>> fig = plot_trajectories(record, "JT set-point step")  # doctest: +SKIP
    """
    m = record.model
    n_y, n_u = len(m.outputs), len(m.inputs)
    rows = max(n_y, n_u)
    fig = Figure(figsize=(11, 2.0 * rows))
    axes = fig.subplots(rows, 2, sharex=True, squeeze=False)
    step = max(1, record.n_samples // _MAX_POINTS)
    t = record.time[::step]
    unit = m.time_unit
    for i, v in enumerate(m.outputs):
        ax = axes[i][0]
        if record.r is not None:
            ax.plot(t, record.r[::step, i], lw=0.6, color="C1", alpha=0.6, label="set-point")
        ax.plot(t, record.y[::step, i], lw=0.7, color="C0", label="measured")
        for lim in (v.low, v.high):
            ax.axhline(lim, color="C3", lw=0.8, ls="--")
        lo = np.nanmin(record.y[:, i])
        hi = np.nanmax(record.y[:, i])
        if record.r is not None:
            lo, hi = min(lo, record.r[:, i].min()), max(hi, record.r[:, i].max())
        pad = max(0.15 * (hi - lo), 1e-3 * v.range)
        ax.set_ylim(lo - pad, hi + pad)
        ax.set_ylabel(f"{v.name} [{v.unit}]", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(True, alpha=0.3)
    for j, v in enumerate(m.inputs):
        ax = axes[j][1]
        ax.plot(t, record.u[::step, j], lw=0.7, color="C2")
        for lim in (v.low, v.high):
            ax.axhline(lim, color="C3", lw=0.8, ls="--")
        ax.set_ylabel(f"{v.name} [{v.unit}]", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(True, alpha=0.3)
    for r in range(rows):
        for c in range(2):
            if (c == 0 and r >= n_y) or (c == 1 and r >= n_u):
                axes[r][c].set_axis_off()
    axes[0][0].legend(fontsize=7, loc="upper right")
    axes[0][0].set_title("controlled variables (dashed: limits)", fontsize=9)
    axes[0][1].set_title("manipulated variables (dashed: limits)", fontsize=9)
    for c in range(2):
        axes[rows - 1][c].set_xlabel(f"time [{unit}]", fontsize=8)
    if title:
        fig.suptitle(title, fontsize=11)
    fig.tight_layout()
    return fig
