"""The monitor's timeline: per channel and parameter (gain ratio, time-constant ratio,
delay difference) the screen's estimate with its 95 % interval against time, the readings
the full diagnosis confirmed, the candidates it withheld, the tolerance band and the
alarms; and a self-contained page."""

from __future__ import annotations

import base64
import html
import io
import json
import math

import numpy as np
from matplotlib.figure import Figure

from mpmkit.monitoring._alarms import Alarm
from mpmkit.monitoring._monitor import Monitor
from mpmkit.monitoring._window import FIELDS, SERIES, STATUS

__all__ = ["plot_timeline", "timeline_data", "timeline_html"]

#: Past this many tolerances of 95 % half-width in the median update, a parameter
#: "cannot be estimated from these data": its panel says so rather than draw noise.
UNESTIMABLE = 10.0

_LABELS = {"gain": "K ratio [–]", "dynamics": "τ ratio [–]", "delay": "Δθ [samples]"}


def timeline_data(monitor: Monitor) -> dict[tuple[str, str, str], dict]:
    """What the timeline draws, per (output, input, parameter): window ends ``t``, the
    screen's ``screen``/``screen_low``/``screen_high``, the confirmed ``value``/``low``/
    ``high`` (NaN where not confirmed), ``status`` (`mpmkit.monitoring._window.STATUS`),
    the tolerance band ``band`` and ``estimable`` (False when the median 95 % half-width
    is more than `UNESTIMABLE` tolerances; NaN-only parameters are left out).

    Returns
    -------
    dict
        Per (output, input, parameter) a dict of arrays over the updates (a delay in
        samples) and the band and ``estimable`` flag; empty before the first update.

    Examples
    --------
    >>> from mpmkit.models import wood_berry
    >>> from mpmkit.monitoring import MonitorSettings
    >>> from mpmkit.simulation import simulate
    >>> model = wood_berry()
    >>> rec = simulate(model, "none", duration=400, seed=1, noise={"XD": 0.01, "XB": 0.005})
    >>> monitor = Monitor(model, MonitorSettings(window=200, every=50, warmup=0))
    >>> _ = monitor.run(rec)
    >>> d = timeline_data(monitor)[("XD", "R", "delay")]
    >>> d["band"], d["estimable"], d["t"].size
    ((-0.3, 0.3), True, 5)
    """
    m = monitor.model
    if not monitor.series:
        return {}
    a = np.vstack(monitor.series)
    tol = monitor.settings.tolerances
    bands = {"gain": (1 - tol.gain, 1 + tol.gain),
             "dynamics": (1 - tol.time_constant, 1 + tol.time_constant),
             "delay": (-tol.delay_samples, tol.delay_samples)}  # fmt: skip
    widths = {"gain": tol.gain, "dynamics": tol.time_constant, "delay": tol.delay_samples}
    out = {}
    order = [(i, j) for i in range(len(m.outputs)) for j in range(len(m.inputs))
             if m.G[i, j] is not None]  # fmt: skip
    for n, (i, j) in enumerate(order):
        for k, part in enumerate(SERIES):
            at = 1 + len(FIELDS) * (len(SERIES) * n + k)
            d = {f: a[:, at + q] for q, f in enumerate(FIELDS)}
            if np.all(np.isnan(d["screen"])) and np.all(np.isnan(d["value"])):
                continue
            half = np.nanmedian((d["screen_high"] - d["screen_low"]) / 2)
            ok = bool(math.isfinite(half) and half <= UNESTIMABLE * widths[part])
            d |= {"t": a[:, 0], "band": bands[part], "estimable": ok}
            out[(m.outputs[i].name, m.inputs[j].name, part)] = d
    return out


def _limits(d: dict) -> tuple[float, float]:
    """A panel's y range: the band and the central estimates, within reason."""
    lo, hi = d["band"]
    x = np.concatenate([d["screen"], d["value"]])
    x = x[np.isfinite(x)]
    if x.size:
        lo, hi = min(lo, np.percentile(x, 2)), max(hi, np.percentile(x, 98))
    pad = 0.1 * (hi - lo)
    return lo - pad, hi + pad


def plot_timeline(monitor: Monitor) -> Figure:
    """One row of panels per channel, one column per parameter (gain ratio K_p/K_m,
    time-constant ratio τ_p/τ_m, delay difference θ_p − θ_m in samples): the screen's
    estimate (blue) with its 95 % interval at each update's window end; orange crosses
    where its direction was withheld (a candidate not confirmed by the full diagnosis);
    black points with bars, the confirmed readings; the tolerance band (green); the
    channel's model alarms of that parameter (red, the estimated start dashed) and the
    row's noise changes (grey dotted). A parameter the data cannot estimate says so.
    Not managed by pyplot.

    Returns
    -------
    matplotlib.figure.Figure
        One axes per channel and parameter (an integrating channel's τ panel switched off).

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
    12
    """
    m = monitor.model
    data = timeline_data(monitor)
    channels = [(yv.name, uv.name) for i, yv in enumerate(m.outputs)
                for j, uv in enumerate(m.inputs) if m.G[i, j] is not None]  # fmt: skip
    height = 1.55 * max(len(channels), 1) + 0.8
    fig = Figure(figsize=(11.0, height))
    axes = fig.subplots(max(len(channels), 1), 3, squeeze=False, sharex=True)
    # fixed margins: a constrained layout of 27 panels took half the time to draw
    fig.subplots_adjust(left=0.07, right=0.99, top=1 - 0.75 / height, bottom=0.55 / height,
                        hspace=0.55, wspace=0.22)  # fmt: skip
    unit = m.time_unit
    for r, (yn, un) in enumerate(channels):
        for k, part in enumerate(SERIES):
            ax = axes[r][k]
            d = data.get((yn, un, part))
            if d is None:
                ax.set_axis_off()
                continue
            mine = [a for a in monitor.alarms
                    if (a.kind == "model" and (a.output, a.input, a.parameter) == (yn, un, part))
                    or (a.kind == "noise" and a.output == yn)]  # fmt: skip
            _panel(ax, d, mine)
            ax.set_title(f"{yn}/{un} {part}", fontsize=8)
            if k == 0 or r == 0:
                ax.set_ylabel(_LABELS[part], fontsize=7)
            if r == len(channels) - 1:
                ax.set_xlabel(f"window end [{unit}]", fontsize=7)
    fig.suptitle(
        f"{m.name}: {monitor.settings.window} windows every {monitor.settings.every}. "
        "Blue: screen with 95 % interval; orange ×: direction withheld (not confirmed); "
        "black: confirmed reading;\ngreen: tolerance band; red: model alarm, dashed: its "
        "estimated start; grey dotted: noise change",
        fontsize=8,
    )
    return fig


def _panel(ax, d: dict, alarms: list[Alarm]) -> None:
    t = d["t"]
    ax.axhspan(*d["band"], color="C2", alpha=0.15, lw=0)
    if not d["estimable"]:
        half = np.nanmedian((d["screen_high"] - d["screen_low"]) / 2)
        ax.text(0.5, 0.5, f"cannot be estimated from these data\n(median 95 % half-width "
                f"{half:.3g})", transform=ax.transAxes, ha="center", va="center",
                fontsize=7, color="0.35")  # fmt: skip
        mid, w = sum(d["band"]) / 2, (d["band"][1] - d["band"][0]) / 2
        ax.set_ylim(mid - 4 * w, mid + 4 * w)
    else:
        ax.fill_between(t, d["screen_low"], d["screen_high"], color="C0", alpha=0.2, lw=0)
        ax.plot(t, d["screen"], color="C0", lw=0.9)
        held = d["status"] == STATUS["withheld"]
        ax.plot(t[held], d["screen"][held], "x", color="C1", ms=3.5, lw=0)
        ax.set_ylim(*_limits(d))
    ok = d["status"] == STATUS["confirmed"]
    if ok.any():
        v = d["value"][ok]
        err = np.abs(np.vstack([v - d["low"][ok], d["high"][ok] - v]))
        ax.errorbar(t[ok], v, yerr=np.where(np.isfinite(err), err, 0), fmt="o", ms=2.2,
                    color="k", elinewidth=0.6, capsize=0)  # fmt: skip
    for a in alarms:
        if a.kind == "model":
            ax.axvline(a.raised_at, color="C3", lw=1.1)
            if a.start is not None:
                ax.axvline(a.start, color="C3", lw=0.7, ls="--")
        else:
            ax.axvline(a.raised_at, color="0.5", lw=0.9, ls=":")
    ax.grid(True, alpha=0.3)
    ax.tick_params(labelsize=6)


def timeline_html(
    monitor: Monitor, source: str, figure: Figure | None = None, png: bytes | None = None
) -> str:
    """The timeline as one self-contained HTML page: the figure (``png``, its PNG already
    rendered, else ``figure``, else `plot_timeline`'s: a caller writing both renders it
    once), the alarms, the settings.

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
    if png is None:
        buf = io.BytesIO()
        (figure or plot_timeline(monitor)).savefig(buf, format="png", dpi=90)
        png = buf.getvalue()
    img = base64.b64encode(png).decode("ascii")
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
