"""The monitor's timeline: per channel the gain ratio (and time-constant ratio) with its
95 % interval against time, the tolerance band and the alarms; and a self-contained page."""

from __future__ import annotations

import base64
import html
import io
import json

import numpy as np
from matplotlib.figure import Figure

from mpmkit.monitoring._alarms import Alarm
from mpmkit.monitoring._monitor import Monitor
from mpmkit.monitoring._window import SERIES

__all__ = ["plot_timeline", "timeline_html"]


def _series(monitor: Monitor, n: int, k: int):
    """(window ends, estimate, ci low, ci high) of channel ``n`` (model order), the
    ``k``-th of `SERIES`, from the monitor's compact record of every update."""
    if not monitor.series:
        return (np.zeros(0),) * 4
    a = np.vstack(monitor.series)
    col = 1 + 3 * (len(SERIES) * n + k)
    return a[:, 0], a[:, col], a[:, col + 1], a[:, col + 2]


def plot_timeline(monitor: Monitor) -> Figure:
    """One panel per channel of the model grid: the gain ratio K_p/K_m (blue) and, where
    the channel has a time constant, τ_p/τ_m (orange) with their 95 % intervals at each
    update's window end; the tolerance band; model alarms (red lines, the estimated start
    dashed) and noise changes of the row (grey lines). Not managed by pyplot.

    Returns
    -------
    matplotlib.figure.Figure
        One axes per element of the model grid (those without an element switched off).

    Examples
    --------
    >>> from mpmkit.models import wood_berry
    >>> from mpmkit.monitoring import MonitorSettings
    >>> from mpmkit.simulation import simulate
    >>> model = wood_berry()
    >>> rec = simulate(model, "none", duration=400, seed=1, noise={"XD": 0.01, "XB": 0.005})
    >>> monitor = Monitor(model, MonitorSettings(window=200, every=50, warmup=0))
    >>> _ = monitor.run(rec)
    >>> len(plot_timeline(monitor).axes)
    4
    """
    m = monitor.model
    n_y, n_u = len(m.outputs), len(m.inputs)
    fig = Figure(figsize=(3.8 * n_u, 2.4 * n_y), layout="constrained")
    axes = fig.subplots(n_y, n_u, squeeze=False, sharex=True)
    tol = monitor.settings.tolerances
    unit = m.time_unit
    order = [(i, j) for i in range(n_y) for j in range(n_u) if m.G[i, j] is not None]
    for i, yv in enumerate(m.outputs):
        for j, uv in enumerate(m.inputs):
            ax = axes[i][j]
            if m.G[i, j] is None or not monitor.series:
                ax.set_axis_off()
                continue
            n = order.index((i, j))
            ax.axhspan(1 - tol.gain, 1 + tol.gain, color="C2", alpha=0.15, lw=0)
            for k, (col, label) in enumerate((("C0", "K ratio"), ("C1", "τ ratio"))):
                t, est, lo, hi = _series(monitor, n, k)
                if np.all(np.isnan(est)):
                    continue
                ax.fill_between(t, lo, hi, color=col, alpha=0.2, lw=0)
                ax.plot(t, est, color=col, lw=1.0, label=label)
            for a in monitor.alarms:
                if a.kind == "model" and (a.output, a.input) == (yv.name, uv.name):
                    ax.axvline(a.raised_at, color="C3", lw=1.2)
                    if a.start is not None:
                        ax.axvline(a.start, color="C3", lw=0.8, ls="--")
                elif a.kind == "noise" and a.output == yv.name:
                    ax.axvline(a.raised_at, color="0.5", lw=1.0, ls=":")
            ax.set_ylim(0.0, 2.0)
            ax.set_title(f"{yv.name}/{uv.name}", fontsize=9)
            ax.grid(True, alpha=0.3)
            if j == 0:
                ax.set_ylabel("plant / model [–]", fontsize=8)
            if i == n_y - 1:
                ax.set_xlabel(f"window end [{unit}]", fontsize=8)
            ax.tick_params(labelsize=7)
    first = next((ax for row in axes for ax in row if ax.lines), None)
    if first is not None:
        first.legend(fontsize=7, loc="lower left")
    fig.suptitle(
        f"{m.name}: {monitor.settings.window} windows every {monitor.settings.every}\n"
        "band: tolerance; red: model alarm (any parameter), dashed: its estimated start; "
        "grey dotted: noise change",
        fontsize=9,
    )
    return fig


def timeline_html(monitor: Monitor, source: str, figure: Figure | None = None) -> str:
    """The timeline as one self-contained HTML page: the figure (``figure``, else
    `plot_timeline`'s: a caller writing both draws it once), the alarms, the settings.

    Returns
    -------
    str
        The page, the `plot_timeline` figure embedded as a PNG; ``source`` names the data.

    Examples
    --------
    >>> from mpmkit.models import wood_berry
    >>> from mpmkit.monitoring import MonitorSettings
    >>> from mpmkit.simulation import simulate
    >>> model = wood_berry()
    >>> rec = simulate(model, "none", duration=400, seed=1, noise={"XD": 0.01, "XB": 0.005})
    >>> monitor = Monitor(model, MonitorSettings(window=200, every=50, warmup=0))
    >>> _ = monitor.run(rec)
    >>> page = timeline_html(monitor, "wb.csv")
    >>> page.startswith("<!DOCTYPE html>"), "no alarm" in page
    (True, True)
    """
    buf = io.BytesIO()
    (figure or plot_timeline(monitor)).savefig(buf, format="png", dpi=90)
    img = base64.b64encode(buf.getvalue()).decode("ascii")
    rows = "".join(_alarm_row(a) for a in monitor.alarms) or (
        "<tr><td colspan=6>no alarm</td></tr>"
    )
    rate = monitor.rates
    st = monitor.settings
    settings = {
        "data": source,
        "model": monitor.model.name,
        "window": st.window,
        "every": st.every,
        "persist": st.persist,
        "alarm_confidence": st.alarm_confidence,
        "noise_ratio": st.noise_ratio,
        "alarm_on": st.alarm_on,
        "performance_loss": st.performance_loss,
        "reference_window": monitor.reference,
        "updates": monitor.updates,
    }
    implied = f"{np.median(rate):.3g}" if rate else "—"
    return (
        "<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>"
        "<title>mpmkit monitor timeline</title><style>body{font-family:system-ui,sans-serif;"
        "max-width:1200px;margin:2em auto;padding:0 1em}table{border-collapse:collapse;"
        "margin:1em 0}td,th{border:1px solid #ccc;padding:.2em .5em;text-align:left}"
        "img{max-width:100%}</style></head><body>"
        f"<h1>Model monitor: {html.escape(monitor.model.name)}</h1>"
        f"<p>{monitor.updates} updates of {html.escape(str(st.window))} windows every "
        f"{html.escape(str(st.every))} over {html.escape(source)}. The intervals imply at most "
        f"{implied} false model alarms per 30 days (median over the updates).</p>"
        f"<img alt='timeline of the plant-model ratios' src='data:image/png;base64,{img}'>"
        "<h2>Alarms</h2><table><tr><th>kind</th><th>channel / CV</th><th>parameter</th>"
        f"<th>direction</th><th>raised at [{html.escape(monitor.model.time_unit)}]</th>"
        "<th>evidence</th></tr>" + rows + "</table>"
        "<h2>Settings</h2><pre>" + html.escape(json.dumps(settings, indent=2)) + "</pre>"
        "<script>window.addEventListener('load',function(){var i=document.images,ok=0;"
        "for(var k=0;k<i.length;k++){if(i[k].complete&&i[k].naturalWidth>0){ok++;}}"
        "document.body.setAttribute('data-images-loaded',ok+'/'+i.length);});</script>"
        "</body></html>"
    )


def _alarm_row(a: Alarm) -> str:
    where = a.output if a.input is None else f"{a.output}/{a.input}"
    cells = [a.kind, where, a.parameter, a.direction, f"{a.raised_at:g}", a.text()]
    return "<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in cells) + "</tr>"
