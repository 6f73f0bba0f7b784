"""Plots of detection results: 3 × 3 grids of the plant-model ratio (paper Figs 4–5) and of
partial correlation against lag (paper Fig. 3).

Each function returns a `matplotlib.figure.Figure` that pyplot does not manage: no backend is
chosen or forced on import, so the figures save the same headless and show inline in a
notebook.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from matplotlib.figure import Figure

from mpmkit.errors import SettingsError

__all__ = ["plot_pcc", "plot_pmr"]


def _log_spaced(k: np.ndarray, w: np.ndarray, n: int = 300) -> np.ndarray:
    """At most ``n`` of the indices ``k``, evenly spaced in log ω (what a log axis shows)."""
    if k.size <= n:
        return k
    targets = np.geomspace(w[k[0]], w[k[-1]], n)
    pick = np.unique(np.searchsorted(w[k], targets).clip(0, k.size - 1))
    return k[pick]


def _curves(result, kind: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The estimate of M(ω) or ΔP(ω) of ``result`` with its lower and upper band."""
    bands = result.bands()
    if kind == "magnitude":
        return result.magnitude, bands["M_low"], bands["M_high"]
    return result.phase, bands["P_low"], bands["P_high"]


def _draw_overlay(
    ax, overlay, curves, i: int, j: int, span: tuple[float, float] | None
) -> np.ndarray:
    """A second estimate of channel (i, j) on its own grid, with its band, within ``span``;
    returns the values drawn."""
    est, lo, hi = curves
    w = overlay.omega
    inside = np.isfinite(est[i, j]) & (w > 0)
    if span is not None:
        inside &= (w >= span[0]) & (w <= span[1])
    k = _log_spaced(np.flatnonzero(inside), w)
    if not k.size:
        return np.empty(0)
    label = "time-domain fit" if overlay.estimator == "time" else overlay.estimator
    ax.fill_between(w[k], lo[i, j, k], hi[i, j, k], color="C2", alpha=0.2, lw=0)
    ax.plot(w[k], est[i, j, k], color="C2", lw=1.2, label=label)
    return est[i, j, k]


def _set_ylim(ax, values: list[np.ndarray]) -> None:
    """A flat curve (an exact channel) still gets a readable axis; a few wild bins do not
    set the scale."""
    ys = np.concatenate(values)
    ys = ys[np.isfinite(ys)]
    if ys.size:
        y0, y1 = np.percentile(ys, [2, 98])
        mid, span = 0.5 * (y0 + y1), y1 - y0
        half = max(0.55 * span, 0.02 * max(abs(mid), 1.0))
        ax.set_ylim(mid - half, mid + half)


def _draw_channel(ax, result, where: tuple, curves: tuple, extra: tuple) -> None:
    """Channel (i, j) of ``where`` = (i, j, kind): the estimate's band and curve over the
    coherent band, the fit, the overlay and the truth (``extra``)."""
    i, j, kind = where
    est, lo, hi = curves
    truth, overlay, second = extra
    m, w = result.model, result.omega
    k = _log_spaced(np.flatnonzero(result.coherent[i] & (w > 0)), w)
    ax.fill_between(w[k], lo[i, j, k], hi[i, j, k], color="C1", alpha=0.25, lw=0)
    ax.plot(w[k], est[i, j, k], color="C1", lw=0.8, label="estimate")
    fit = result.fits[i][j]
    if fit is not None and np.isfinite(fit.rho):
        pred = fit.predict(m.G[i, j], w[k], m.sample_time)
        val = np.abs(pred) if kind == "magnitude" else np.unwrap(np.angle(pred))
        ax.plot(w[k], val, color="C0", lw=1.2, ls="--", label="fit")
    drawn = [lo[i, j, k], hi[i, j, k], est[i, j, k]]
    if second is not None:
        span = (w[k[0]], w[k[-1]]) if k.size else None
        drawn.append(_draw_overlay(ax, overlay, second, i, j, span))
    if truth is not None:
        t = truth[i, j, k]
        val = np.abs(t) if kind == "magnitude" else np.unwrap(np.angle(t))
        ax.plot(w[k], val, color="k", lw=1.0, label="truth")
    if k.size:
        _set_ylim(ax, drawn)


def plot_pmr(
    result,
    kind: Literal["magnitude", "phase"] = "magnitude",
    truth=None,
    overlay=None,
):
    """M(ω) or ΔP(ω) of every channel with its confidence band and, if given, the truth.

    Parameters
    ----------
    result : PMRResult
    kind : {"magnitude", "phase"}
    truth : (n_out, n_in, n_f) complex array, optional
        Analytic Π(ω) at ``result.omega`` (for simulated data with a known mismatch).
    overlay : PMRResult, optional
        A second estimate of the same model (the time-domain fit beside a spectral
        estimate), drawn on its own frequency grid with its band, over the frequencies
        shown for ``result``.

    Returns
    -------
    matplotlib.figure.Figure
        One axis per element of the model, rows CVs and columns MVs (an absent element's
        axis is hidden); not managed by pyplot.

    Examples
    --------
    >>> import warnings
    >>> import mpmkit
    >>> from mpmkit.cases import load_scenario
    >>> from mpmkit.detection import estimate_pmr
    >>> record = mpmkit.simulate(mpmkit.models.wood_berry(), hours=8, seed=0)
    >>> with warnings.catch_warnings():
    ...     warnings.simplefilter("ignore")
    ...     result = estimate_pmr(record)
    >>> truth = load_scenario("wood-berry-drift").true_ratio(record.model, result.omega)
    >>> fig = plot_pmr(result, "phase", truth=truth)
    >>> [ax.get_title() for ax in fig.axes]
    ['XD / R', 'XD / S', 'XB / R', 'XB / S']
    """
    if kind not in ("magnitude", "phase"):
        raise SettingsError(f"{kind=} must be 'magnitude' or 'phase'")
    m = result.model
    n_out, n_in = m.G.shape
    fig = Figure(figsize=(3.6 * n_in, 2.6 * n_out))
    axes = fig.subplots(n_out, n_in, sharex=True, squeeze=False)
    est, lo, hi = _curves(result, kind)
    second = None if overlay is None else _curves(overlay, kind)
    unit = m.time_unit
    for i in range(n_out):
        for j in range(n_in):
            ax = axes[i][j]
            ax.set_xscale("log")
            if m.G[i, j] is None:
                ax.set_axis_off()
                continue
            _draw_channel(ax, result, (i, j, kind), (est, lo, hi), (truth, overlay, second))
            ax.set_title(f"{m.outputs[i].name} / {m.inputs[j].name}", fontsize=9)
            ax.grid(True, which="both", alpha=0.3)
            ax.tick_params(labelsize=7)
            if j == 0:
                ax.set_ylabel("M(ω) [-]" if kind == "magnitude" else "ΔP(ω) [rad]", fontsize=8)
            if i == n_out - 1:
                ax.set_xlabel(f"ω [rad/{unit}]", fontsize=8)
    axes[0][0].legend(fontsize=7, loc="best")
    fig.suptitle(
        "Plant-model ratio magnitude M(ω)" if kind == "magnitude" else "Phase difference ΔP(ω)",
        fontsize=11,
    )
    fig.tight_layout()
    return fig


def plot_pcc(result):
    """Partial cross-correlation against lag for every channel, with bands (paper Fig. 3).

    Parameters
    ----------
    result : PCCResult
        The partial correlation analysis (`partial_correlation`).

    Returns
    -------
    matplotlib.figure.Figure
        One axis per element of the model, rows ε_e (CVs) and columns ε_u (MVs): ρ(k), its
        mean, the significance band and the paper's ±0.01, the verdict in the title; not
        managed by pyplot.

    Examples
    --------
    >>> import mpmkit
    >>> from mpmkit.detection import partial_correlation
    >>> record = mpmkit.simulate(mpmkit.models.wood_berry(), hours=8, seed=0)
    >>> fig = plot_pcc(partial_correlation(record))
    >>> fig.axes[2].get_title()
    'ε_e XB / ε_u R: yes'
    """
    m = result.model
    n_out, n_in = m.G.shape
    fig = Figure(figsize=(3.6 * n_in, 2.4 * n_out))
    axes = fig.subplots(n_out, n_in, sharex=True, sharey=True, squeeze=False)
    lags = result.lags
    for j in range(n_out):
        for i in range(n_in):
            ax = axes[j][i]
            if m.G[j, i] is None:
                ax.set_axis_off()
                continue
            ax.axhspan(-result.band[j, i], result.band[j, i], color="0.85", lw=0, label="band")
            ax.axhline(result.settings.threshold, color="C3", lw=0.6, ls=":", label="±0.01")
            ax.axhline(-result.settings.threshold, color="C3", lw=0.6, ls=":")
            ax.plot(lags, result.corr[j, i], color="C0", lw=1.0, label="ρ(k)")
            ax.axhline(result.mean[j, i], color="C1", lw=1.0, ls="--", label="mean")
            ax.set_title(
                f"ε_e {m.outputs[j].name} / ε_u {m.inputs[i].name}: {result.verdict[j, i]}",
                fontsize=9,
            )
            ax.grid(True, alpha=0.3)
            ax.tick_params(labelsize=7)
            if i == 0:
                ax.set_ylabel("partial correlation [-]", fontsize=8)
            if j == n_out - 1:
                ax.set_xlabel("lag [samples]", fontsize=8)
    axes[0][0].legend(fontsize=7, loc="best")
    fig.suptitle("Partial cross-correlation of ε_u and ε_e", fontsize=11)
    fig.tight_layout()
    return fig
