"""The self-contained HTML report of the case study (figures embedded, no network)."""

from __future__ import annotations

import base64
import html
import json
import math
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from mpmkit.detection import duration_text, parameter_cells
from mpmkit.report._paper import PAPER_TABLE3

__all__ = ["PAGE_CSS", "render_report"]

_CSS = """
body { font-family: system-ui, sans-serif; margin: 2em auto; max-width: 1150px; color: #222;
       line-height: 1.45; padding: 0 1em; }
h1 { font-size: 1.6em; } h2 { border-bottom: 1px solid #ccc; padding-bottom: .2em; }
table { border-collapse: collapse; margin: .8em 0; font-size: .88em; }
th, td { border: 1px solid #ccc; padding: .25em .55em; text-align: left; vertical-align: top; }
th { background: #f2f2f2; } caption { text-align: left; font-weight: 600; padding: .3em 0; }
td.yes { background: #fde2e1; } td.no { background: #e3f4e1; }
td.inconclusive { background: #fff4d6; } td.wrong { outline: 2px solid #c00; }
figure { margin: 1em 0; } figure img { max-width: 100%; border: 1px solid #ddd; }
figcaption { font-size: .85em; color: #555; } .note { font-size: .85em; color: #444; }
code, pre { background: #f6f6f6; padding: .1em .3em; } pre { padding: .6em; overflow-x: auto; }
"""

#: The report pages' style sheet (the audit's dashboard shares it).
PAGE_CSS = _CSS

_CHECK_IMAGES = """
window.addEventListener('load', function () {
  var imgs = document.images, ok = 0;
  for (var k = 0; k < imgs.length; k++) {
    if (imgs[k].complete && imgs[k].naturalWidth > 0) { ok++; }
    else { imgs[k].alt = 'figure failed to load: ' + imgs[k].alt; }
  }
  document.body.setAttribute('data-images-loaded', ok + '/' + imgs.length);
});
"""


def _img(path: Path, caption: str) -> str:
    data = base64.b64encode(Path(path).read_bytes()).decode("ascii")
    alt = html.escape(caption)
    return (
        f"<figure><img src='data:image/png;base64,{data}' alt='{alt}'>"
        f"<figcaption>{alt} (also <code>{html.escape(Path(path).name)}</code>)</figcaption>"
        "</figure>"
    )


def _fmt(v: float, digits: int = 3) -> str:
    if v is None or not math.isfinite(v):
        return "—"
    if v != 0 and (abs(v) < 1e-3 or abs(v) >= 1e4):
        return f"{v:.{digits}e}"
    return f"{v:.{digits}f}"


def _cell(text: str, cls: str = "", rows: int = 1) -> str:
    """A table cell; ``rows`` > 1 spans that many rows."""
    attrs = (f" class='{cls}'" if cls else "") + (f" rowspan={rows}" if rows > 1 else "")
    return f"<td{attrs}>{html.escape(text)}</td>"


def _verdict_cls(v: str) -> str:
    if v in ("yes", "no", "inconclusive"):
        return v
    return "" if v == "none" else "yes"


def _estimates(case) -> list[tuple[str, object]]:
    """The PMR estimates of the dither run, the default (time-domain) one first."""
    out = [("time-domain", case.pmr)]
    if getattr(case, "pmr_spectral", None) is not None:
        out.append(("spectral", case.pmr_spectral))
    return out


def _pmr_cells(result, c: dict, want: tuple, flag: str) -> list[str]:
    """Mismatch and the three parameters of one channel of one PMR estimate, as the text
    table prints them (`parameter_cells`: delays in samples), a delay's estimate also in
    the model's time unit."""
    cls = _verdict_cls(c["mismatch"]) + (
        " wrong" if c["mismatch"] not in (flag, "inconclusive") else ""
    )
    cells = [_cell(c["mismatch"], cls)]
    texts = list(parameter_cells(result, c))
    delay = c["delay"].get("difference")
    if delay is not None and math.isfinite(delay) and "not estimable" not in texts[2]:
        samples = round(delay / result.model.sample_time, 2)  # as printed: 0.01 sample
        if samples:
            took = duration_text(samples * result.model.sample_time, result.model.time_unit)
            texts[2] += f" ({took})"
    for part, text, want_v in zip(("gain", "dynamics", "delay"), texts, want, strict=True):
        d = c[part]
        ok = d["verdict"] in ("none", "inconclusive") if want_v is None else d["verdict"] == want_v
        cells.append(_cell(text, _verdict_cls(d["verdict"]) + ("" if ok else " wrong")))
    return cells


def _pcc_cells(p: dict | None, flag: str, rows: int) -> list[str]:
    """Partial correlation of one channel, spanning the channel's ``rows``."""
    if not p:
        return [_cell("—", rows=rows)] * 3
    return [
        _cell(
            p["mismatch"],
            _verdict_cls(p["mismatch"]) + ("" if p["mismatch"] == flag else " wrong"),
            rows,
        ),
        _cell(
            f"{p['average_partial_correlation']:+.3f} (band ±{p['significance_band']:.3f})",
            rows=rows,
        ),
        _cell(p["mismatch_paper_rule"], _verdict_cls(p["mismatch_paper_rule"]), rows),
    ]


def _diagnosis_table(case) -> str:
    """One row per channel and PMR estimate (time-domain first, spectral beneath), with the
    truth and partial correlation spanning the channel's rows."""
    model = case.pmr.model
    pcc = {(c["output"], c["input"]): c for c in case.pcc.channels()}
    estimates = [
        (name, r, {(c["output"], c["input"]): c for c in r.channels()})
        for name, r in _estimates(case)
    ]
    n = len(estimates)
    head = (
        "<tr><th rowspan=2>channel</th><th rowspan=2>truth (paper eq. 18)<br>"
        "gain / dynamics / delay</th><th colspan=5>plant-model ratio (dither run)</th>"
        "<th colspan=3>partial correlation (step run)</th></tr>"
        "<tr><th>estimate</th><th>mismatch</th><th>gain K<sub>p</sub>/K<sub>m</sub> [95% CI]</th>"
        f"<th>dynamics τ<sub>p</sub>/τ<sub>m</sub> or α<sub>p</sub> [1/{model.time_unit}]</th>"
        "<th>delay θ<sub>p</sub>−θ<sub>m</sub> [samples of "
        f"{duration_text(model.sample_time, model.time_unit)}]</th>"
        "<th>mismatch</th><th>mean ρ [-]</th><th>0.01 rule</th></tr>"
    )
    rows = []
    for c in case.pmr.channels():
        key = (c["output"], c["input"])
        t = case.truth.get(key, {})
        want = tuple(t.get(p) for p in ("gain", "dynamics", "delay"))
        flag = "yes" if any(w not in (None, "none") for w in want) else "no"
        first = [
            _cell(f"{key[0]}/{key[1]}", rows=n),
            _cell(" / ".join(w or "not visible" for w in want), rows=n),
        ]
        for k, (name, result, by_key) in enumerate(estimates):
            cells = [_cell(name), *_pmr_cells(result, by_key[key], want, flag)]
            if k == 0:
                cells = first + cells + _pcc_cells(pcc.get(key), flag, n)
            rows.append("<tr>" + "".join(cells) + "</tr>")
    return (
        "<table><caption>Diagnosis per channel, both methods side by side (plant relative to "
        "model); the plant-model ratio by both of its estimators, the time-domain fit (the "
        "default of <code>mpmkit diagnose</code>) first. A red outline marks a verdict that "
        "disagrees with the truth.</caption>"
        f"<thead>{head}</thead><tbody>{''.join(rows)}</tbody></table>"
    )


def _matrix_table(title: str, model, blocks: list[tuple[str, np.ndarray]], digits=3) -> str:
    cvs, mvs = model.output_names, model.input_names
    head = (
        "<tr><th>CV \\ MV</th>"
        + "".join(
            f"<th>{html.escape(name)}<br>{html.escape(mv)}</th>"
            for name, _ in blocks
            for mv in mvs
        )
        + "</tr>"
    )
    rows = []
    for i, cv in enumerate(cvs):
        cells = [f"<th>{html.escape(cv)}</th>"]
        for _, arr in blocks:
            cells += [_cell(_fmt(arr[i][j], digits)) for j in range(len(mvs))]
        rows.append("<tr>" + "".join(cells) + "</tr>")
    body = "".join(rows)
    return (
        f"<table><caption>{html.escape(title)}</caption><thead>{head}</thead>"
        f"<tbody>{body}</tbody></table>"
    )


def _intro(case) -> list[str]:
    s = case.settings
    when = datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC")
    return [
        "<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>",
        "<title>mpmkit — grinding mill case study</title>",
        f"<style>{_CSS}</style></head><body>",
        "<h1>Model-plant mismatch in the grinding mill circuit under MPC</h1>",
        "<p>The controller's model of the run-of-mine ore grinding mill circuit (paper eq. 2) "
        "is compared with a plant that differs from it as in the paper's eq. 18: "
        "gains and poles of rows PSE and JT changed, the PSE/CFF delay 27 % longer, row SLEV "
        "exact. Two experiments are simulated under constrained MPC, as in paper §6: a JT "
        "set-point step analysed by partial correlation, and white-noise set-point dither "
        "analysed by the plant-model ratio (PMR), estimated twice: by a time-domain "
        "prediction-error fit of each CV row (the default of <code>mpmkit diagnose</code>) "
        "and by the spectral estimate (<code>mpmkit diagnose --estimator spectral</code>). "
        "Every verdict below is what <code>mpmkit diagnose</code> says of the data files "
        "written next to this report.</p>",
        f"<p class='note'>Generated {when} by mpmkit {html.escape(s['versions']['mpmkit'])} "
        f"in {case.timings['total']:.1f} s.</p>",
    ]


def _experiment_step(case, figures: dict[str, Path]) -> list[str]:
    """Section 2: the JT step and partial correlation (with the diagnosis, section 1)."""
    model = case.pmr.model
    pcc_mean = case.pcc.mean
    paper_rule = np.abs(pcc_mean) > case.pcc.settings.threshold
    flagged = ", ".join(
        f"{model.output_names[i]}/{model.input_names[j]}"
        for i, j in zip(*np.nonzero(paper_rule), strict=True)
    )
    return [
        "<h2>1. Diagnosis</h2>",
        _diagnosis_table(case),
        "<p class='note'>How to read: <b>mismatch</b> is <i>yes</i> when at least one parameter "
        "shows a direction, <i>no</i> when all three are within tolerance, <i>inconclusive</i> "
        "when the data cannot decide. PMR gives a direction only when the whole 95 % interval "
        "lies beyond the tolerance (gain ±5 %, time constant ±5 %, delay ±0.3 sample) and "
        "<i>none</i> only when it lies within. For the integrating rows JT and SLEV "
        "(poles at 1e-6 1/h) the gain is the integrator gain and the dynamics column gives the "
        "plant pole α<sub>p</sub>: the pole changes of row JT act on a pole no finite record "
        "can see, so <i>none</i> there means 'not visible'. Partial correlation finds the "
        "channel but says nothing of parameter or direction.</p>",
        "<h2>2. Experiment 1 — JT set-point step, partial correlation (paper §6.1)</h2>",
        _img(figures["trajectories_step"], "Closed loop during the JT step (step run)"),
        _img(
            figures["fig3_partial_correlation"],
            "Fig. 3 analogue: partial cross-correlation of ε_u and ε_e at lags 0–50 samples",
        ),
        _matrix_table(
            "Table 3: mean partial cross-correlation over lags 0–50 (rows ε_e, columns ε_u)",
            model,
            [("ours", pcc_mean), ("paper", PAPER_TABLE3)],
        ),
        f"<p class='note'>Our verdict is a significance test of the mean against Bartlett's "
        f"band for autocorrelated residuals; the paper's rule |mean| &gt; 0.01 gives "
        f"<b>{int(paper_rule.sum())} of 9</b> channels <i>yes</i> on these data "
        f"({flagged or 'none'}). "
        "Row SLEV is exact in this scenario, so its residual is zero and its correlations are "
        "0; the paper's own Table 3 has 0.026 there, above its threshold, yet calls row 3 "
        "clean. Signs and sizes differ from the paper's: the paper does not give "
        "its regression lags, and with one step the MVs CFF and SFW move almost together: "
        f"after partialling the other MVs only {_shares(case)} of their variance is left, so "
        "their columns are noise and our verdict there is <i>inconclusive</i> (below a share "
        "of 1e-3). Residuals and MVs are differenced before the regressions (integrating "
        "rows give ramp-like residuals).</p>",
    ]


def _shares(case) -> str:
    """The share of each MV's variance left after partialling the others, in words."""
    left = case.pcc.share_left
    if left is None:
        return "a small share"
    names = case.pcc.model.input_names
    return ", ".join(f"{names[j]} {left[j]:.1e}" for j in range(len(names)))


def _table4_blocks(t4: dict, key: str) -> list[tuple[str, np.ndarray]]:
    """Paper, truth and ours of one Table 4 step: ours by each estimate present."""
    blocks = [("paper", t4[key]["paper"]), ("truth", t4[key]["truth"])]
    blocks.append(("ours, time-domain", t4[key]["ours"]))
    if "ours_spectral" in t4[key]:
        blocks.append(("ours, spectral", t4[key]["ours_spectral"]))
    return blocks


def _experiment_dither(case, figures: dict[str, Path]) -> list[str]:
    """Section 3: the dither run and the plant-model ratio (Table 4)."""
    model = case.pmr.model
    t4 = case.table4
    unit = model.time_unit
    return [
        "<h2>3. Experiment 2 — set-point dither, plant-model ratio (paper §6.2)</h2>",
        _img(figures["trajectories_dither"], "Closed loop under set-point dither (dither run)"),
        _img(
            figures["fig4_pmr_magnitude"],
            "Fig. 4 analogue: spectral M(ω) = |Π(ω)| with its 95 % band (orange) and its "
            "fitted ratio (dashed), over each row's coherent band; the time-domain fitted "
            "ratio G(p̂)/Ĝ with its 95 % band (green); the analytic truth (black)",
        ),
        _img(
            figures["fig5_pmr_phase"],
            "Fig. 5 analogue: ΔP(ω) = arg Π(ω) [rad], same curves",
        ),
        _matrix_table(
            "Table 4, step 1: M(0) — static-gain ratio (integrator-gain ratio for rows JT, SLEV)",
            model,
            _table4_blocks(t4, "M(0)"),
        ),
        _matrix_table(
            f"Table 4, step 2: slope of M(ω) over 0–2 rad/{unit} [1/(rad/{unit})]",
            model,
            _table4_blocks(t4, "M slope"),
        ),
        _matrix_table(
            f"Table 4, step 3: slope of ΔP(ω) over 10–300 rad/{unit} [rad/(rad/{unit}) = {unit}]",
            model,
            _table4_blocks(t4, "dP slope"),
        ),
        "<p class='note'>Ours twice: from the time-domain fit (the default estimate, whose "
        "verdicts lead the diagnosis) and from the spectral estimate; slopes of both are "
        "taken on their fitted ratios over the truth's grid.</p>",
        "<p class='note'>Why the columns differ: the paper's step-1 rows repeat "
        "Π<sub>12</sub> and Π<sub>22</sub> across each row (1.144, 0.89), where the truth "
        "is 1.110 / 1.140 / 1.101 and 0.35 / 0.89 / 0.84. The paper credits the positive "
        "low-frequency ΔP<sub>11</sub> slope to the delay; by §5's signatures it comes from "
        "the faster pole, and the longer delay shows as a <i>negative</i> slope at high "
        "frequency, as in our step-3 column. The paper's slope units are not stated; ours "
        "are given in the captions. Our numbers are never adjusted toward the paper's.</p>",
    ]


def _experiment_excitation(case, figures: dict[str, Path]) -> list[str]:
    """Section 4: the designed excitation beside the paper dither under realistic noise."""
    ex = case.excitation
    if not ex:
        return []
    m = ex["measured"]

    def share(k: str) -> str:
        tot = sum(m[k].values())
        return f"{m[k]['right']} of {tot} right, {m[k]['wrong']} wrong"

    noise = ", ".join(f"{k} = {v:g}" for k, v in ex["noise"].items())
    return [
        f"<h2>4. Experiment 3 — designed excitation vs paper dither, {ex['hours']:g} h "
        "with realistic noise</h2>",
        f"<p>Both runs: the paper scenario, measurement noise σ {html.escape(noise)} (model "
        f"units), seed {ex['seed']}, diagnosed by the time-domain PMR. Paper dither: "
        f"{share('paper')}; designed excitation: {share('design')}. The prediction below "
        "was computed before either run (Cramér–Rao bound of the time-domain fit from the "
        "closed loop's Fisher information; no Monte Carlo).</p>",
        "<pre>" + html.escape(ex["prediction_text"]) + "</pre>",
        _img(
            figures["fig_excitation_design"],
            "Top: set-point spectra, paper dither (dashed) and design (solid), with channel "
            "corner frequencies. Below: predicted 95 % half-width over the gap to the "
            "tolerance against test length per channel (below 1: decidable)",
        ),
    ]


def _settings(case) -> list[str]:
    s = case.settings
    return [
        "<h2>5. Settings</h2>",
        "<pre>" + html.escape(json.dumps(s, indent=2)) + "</pre>",
        "<p class='note'>Timings [s]: "
        + html.escape(", ".join(f"{k} {v:.2f}" for k, v in case.timings.items()))
        + ". Files next to this report: "
        + html.escape(
            ", ".join(sorted(p.name for p in case.files.values() if p.name != "report.html"))
        )
        + ".</p>",
    ]


def render_report(case, figures: dict[str, Path]) -> str:
    """The whole report as one HTML string."""
    from mpmkit.report._control import control_section

    fig0 = figures.get("fig0_control_cost")
    fig0 = fig0 and _img(fig0, "Cost rise of each fitted mismatch alone, ranked")
    parts = [
        *_intro(case),
        *control_section(case.control, case.pmr.model, fig0),
        *_experiment_step(case, figures),
        *_experiment_dither(case, figures),
        *_experiment_excitation(case, figures),
        *_settings(case),
        f"<script>{_CHECK_IMAGES}</script>",
        "</body></html>",
    ]
    return "\n".join(parts)
