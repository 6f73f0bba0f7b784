"""Figures of a prediction: set-point spectra against the channels' corner frequencies, and
predicted half-width against test length per channel (one an engineer can take to the plant
manager). Figures are `matplotlib.figure.Figure` objects pyplot does not manage."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from scipy.signal import welch

from mpmkit.design._predict import Prediction
from mpmkit.models import ProcessModel, convert_time
from mpmkit.simulation import ExcitationRecipe

__all__ = ["plot_prediction"]

_COLOURS = {"gain": "C0", "dynamics": "C1", "delay": "C2"}


def _spectrum(model: ProcessModel, recipe: ExcitationRecipe, n: int, seed: int):
    rng = np.random.default_rng(seed)
    r = recipe.offsets(model, n, rng)
    ts_h = convert_time(model.sample_time, model.time_unit, "h")
    f, p = welch(r, fs=1 / ts_h, nperseg=min(1024, n), axis=0)
    return 2 * np.pi * f, p / (2 * np.pi)  # rad/h, per rad/h


def plot_prediction(
    model: ProcessModel,
    paper: Prediction,
    other: Prediction,
    path: str | Path | None = None,
    seed: int = 0,
) -> Figure:
    """Top: each CV set-point's power spectrum, paper dither (dashed) and ``other`` (solid),
    with every channel's corner frequency α_m (dotted) and 1/θ_m (dash-dot). Below, one panel
    per channel: predicted 95 % half-width over the gap to the tolerance against test hours
    (≤ 1: decidable), paper dither dashed, ``other`` solid; marks at the prediction length.

    Returns
    -------
    matplotlib.figure.Figure
        The figure (saved to ``path`` too when given), not managed by pyplot.

    Examples
    --------
    >>> from mpmkit.design import ClosedLoopInformation, paper_dither
    >>> from mpmkit.models import wood_berry
    >>> model = wood_berry()
    >>> cli = ClosedLoopInformation(model, noise={"XD": 0.03, "XB": 0.015}, duration=240.0)
    >>> p = cli.predict(paper_dither(model), hours=24.0)
    >>> fig = plot_prediction(model, p, p)  # doctest: +SKIP
    """
    n_out, n_in = len(model.outputs), len(model.inputs)
    fig = Figure(figsize=(3.6 * n_in, 2.6 * (n_out + 1.3)), layout="constrained")
    gs = fig.add_gridspec(n_out + 1, n_in, height_ratios=[1.3] + [1] * n_out)
    _plot_spectra(fig.add_subplot(gs[0, :]), model, paper, other, seed)
    hours = np.geomspace(1, 1e5, 60)
    by_paper = {(b.output, b.input): b for b in paper.bounds}
    for b in other.bounds:
        i, j = model.output_index(b.output), model.input_names.index(b.input)
        a = fig.add_subplot(gs[1 + i, j])
        _plot_channel(
            a,
            other.truth[(b.output, b.input)],
            (paper, by_paper[(b.output, b.input)]),
            (other, b),
            hours,
        )
        a.axhline(1.0, color="k", lw=0.6)
        a.axvline(other.hours, color="0.5", lw=0.6, ls=":")
        a.set_ylim(1e-2, 1e3)
        a.set_title(f"{b.output}/{b.input}", fontsize=9)
        if i == n_out - 1:
            a.set_xlabel("test length [h]")
        if j == 0:
            a.set_ylabel("half-width / gap [-]")
        if i == 0 and j == 0:
            a.legend(fontsize=7)
    if path is not None:
        fig.savefig(path, dpi=110)
    return fig


def _plot_spectra(ax, model: ProcessModel, paper: Prediction, other: Prediction, seed: int):
    """Each CV set-point's power spectrum, paper dither dashed and ``other`` solid, with
    every channel's corner frequency α_m (dotted) and 1/θ_m (dash-dot)."""
    n = min(round(convert_time(other.hours, "h", model.time_unit) / model.sample_time), 2**17)
    for i, cv in enumerate(model.output_names):
        for pred, style in ((paper, "--"), (other, "-")):
            if cv not in pred.excitation.signals:
                continue
            w, p = _spectrum(model, pred.excitation, n, seed)
            ax.loglog(
                w[1:],
                p[1:, i],
                style,
                color=f"C{i}",
                lw=1,
                label=f"{cv} ({'paper dither' if pred is paper else 'design'})",
            )
    to_h = convert_time(1.0, "h", model.time_unit)  # model time units per hour
    w_min = 2 * np.pi / other.hours
    for _, _, e in model.G:
        if e is not None and e.alpha * to_h > w_min:
            ax.axvline(e.alpha * to_h, color="0.6", ls=":", lw=0.8)
        if e is not None and e.theta > 0:
            ax.axvline(1 / (e.theta / to_h), color="0.8", ls="-.", lw=0.8)
    ax.set_xlabel("frequency [rad/h]  (dotted: channel corners α_m; dash-dot: 1/θ_m)")
    ax.set_ylabel("set-point PSD [CV unit² per rad/h]")
    ax.set_title("Set-point excitation: paper dither (dashed) and design (solid)")
    ax.legend(fontsize=7, ncol=3)


def _plot_channel(a, t: dict, paper: tuple, other: tuple, hours: np.ndarray) -> None:
    """One channel's half-width over gap against test hours, per part its truth ``t``
    names: ``paper`` (the paper dither's prediction and the channel's bound) dashed,
    ``other`` (the same of the design) solid."""
    for part in ("gain", "dynamics", "delay"):
        if t[part] is None:
            continue
        for (pred, bb), style in ((paper, "--"), (other, "-")):
            half, gap = bb.margin[part]
            if gap <= 0 or not math.isfinite(half):
                continue
            ratio = half / gap * np.sqrt(pred.hours / hours)
            a.loglog(
                hours,
                ratio,
                style,
                color=_COLOURS[part],
                lw=1,
                label=part if pred is other[0] else None,
            )
