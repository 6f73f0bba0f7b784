"""The identification report's figure: each step test's responses, data against the fit."""

from __future__ import annotations

from matplotlib.figure import Figure

from mpmkit.identification._identify import Identification

__all__ = ["plot_identification"]


def plot_identification(idn: Identification) -> Figure:
    """One column per step test (segment), one row per CV: the measured response and the
    identified model's, from the same start. A figure not managed by pyplot.

    Returns
    -------
    matplotlib.figure.Figure
        One panel per step test and CV.

    Examples
    --------
    >>> from mpmkit.identification import identify_mill_2013
    >>> fig = plot_identification(identify_mill_2013())  # doctest: +SKIP
    >>> fig.savefig("id.png")  # doctest: +SKIP
    """
    rec, model = idn.record, idn.model
    fitted = idn.simulated()
    segs = rec.segment_slices()
    n_y = len(model.outputs)
    fig = Figure(figsize=(3.6 * len(segs), 2.2 * n_y), layout="constrained")
    axes = fig.subplots(n_y, len(segs), squeeze=False, sharex="col")
    unit = model.time_unit
    for c, s in enumerate(segs):
        t = rec.time[s] - rec.time[s][0]
        moved = [
            v.name for j, v in enumerate(model.inputs) if (rec.u[s, j] != rec.u[s][0, j]).any()
        ]
        for i, v in enumerate(model.outputs):
            ax = axes[i][c]
            ax.plot(t, rec.y[s, i], lw=1.0, color="C0", label="data")
            ax.plot(t, fitted[s, i], lw=1.0, ls="--", color="C1", label="identified model")
            ax.set_ylabel(v.label)
            if i == 0:
                ax.set_title(f"step test {c + 1}: {', '.join(moved) or 'no MV'} moved")
            if i == n_y - 1:
                ax.set_xlabel(f"time from start of test [{unit}]")
    axes[0][0].legend(fontsize=7)
    return fig
