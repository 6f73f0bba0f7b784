"""The nonlinear mill case study's page: its tables as text and as HTML, and the report."""

from __future__ import annotations

import html
import json
import math
from typing import TYPE_CHECKING

from mpmkit.report._html import _CHECK_IMAGES, _CSS, _img

if TYPE_CHECKING:
    from mpmkit.report._nonlinear import NonlinearRun, NonlinearStudy

__all__ = ["render_nonlinear"]

#: The closed-loop set-point step (the model's: JT from Survey 3 to 0.35) after 1 h, of 12 h.
STEP_AT, STEP_HOURS = 1.0, 12.0
#: Settling band of the step, share of the step.
SETTLE_BAND = 0.05
_PARTS = ("gain", "dynamics", "delay")


def _channel_table(run: NonlinearRun) -> str:
    """Truth ratios and words beside the diagnosis's, ≤ 100 columns."""
    head = (
        f"  {'channel':<9} {'truth K, τ ratio, Δθ [min]':<27} {'truth':<8} "
        f"{'diagnosed K, τ ratio':<21} {'verdict':<12} reason"
    )
    rows = [head]
    diag = {(c["output"], c["input"]): c for c in run.result.channels()}
    for (o, i), t in run.truth.channels.items():
        r = t["ratios"]
        c = diag[(o, i)]
        tau = r["time_constant"]
        truth = (
            f"{r['gain']:.3f}, {'—' if math.isnan(tau) else f'{tau:.3f}'}, "
            f"{60 * r['delay_difference']:+.2f}"
        )
        est_t = c["dynamics"].get("time_constant_ratio")
        est = f"{_num(c['gain']['ratio'])}, {_num(est_t)}"
        reason = "row's residuals fail" if c.get("reason") else ""
        rows.append(
            f"  {o + '/' + i:<9} {truth:<27} {t['mismatch']:<8} {est:<21} "
            f"{c['mismatch']:<12} {reason}"
        )
    return "\n".join(rows)


def _num(v: float | None) -> str:
    if v is None or not math.isfinite(v):
        return "—"
    return f"{v:.3f}" if abs(v) < 100 else f"{v:.3g}"


def _verdict_cell(word: str | None) -> str:
    w = "—" if word is None else word
    return f"<td class='{html.escape(w)}'>{html.escape(w)}</td>"


def _run_table(run: NonlinearRun) -> str:
    diag = {(c["output"], c["input"]): c for c in run.result.channels()}
    head = (
        "<tr><th rowspan=2>channel</th><th colspan=3>re-linearised truth: ratio / Δθ</th>"
        "<th colspan=4>truth</th><th colspan=4>diagnosis</th><th rowspan=2>estimates "
        "(95 % interval)</th></tr><tr><th>K</th><th>τ</th><th>Δθ [min]</th>"
        + "<th>mismatch</th><th>gain</th><th>τ</th><th>delay</th>" * 2
        + "</tr>"
    )
    rows = [f"<table><caption>{html.escape(run.scenario)}: "
            f"{html.escape(run.description)}</caption>", head]  # fmt: skip
    for (o, i), t in run.truth.channels.items():
        r, c = t["ratios"], diag[(o, i)]
        g, d = c["gain"], c["dynamics"]
        dyn = (
            f"plant pole α_p {_num(d.get('plant_pole'))} [{_num(d['ci'][0])}, "
            f"{_num(d['ci'][1])}] 1/{run.result.model.time_unit}"
            if c["integrating"]
            else f"τ {_num(d.get('time_constant_ratio'))} [{_num(d['ci'][0])}, {_num(d['ci'][1])}]"
        )
        est = f"K {_num(g['ratio'])} [{_num(g['ci'][0])}, {_num(g['ci'][1])}]; {dyn}"
        cells = [
            f"<td>{o}/{i}</td>",
            f"<td>{r['gain']:.3f}</td>",
            f"<td>{_num(r['time_constant'])}</td>",
            f"<td>{60 * r['delay_difference']:+.2f}</td>",
            *(_verdict_cell(t[p]) for p in ("mismatch", *_PARTS)),
            *(_verdict_cell(w) for w in (c["mismatch"], *(c[p]["verdict"] for p in _PARTS))),
            f"<td>{html.escape(est)}</td>",
        ]
        rows.append("<tr>" + "".join(cells) + "</tr>")
    reasons: dict[str, list[str]] = {}
    for (o, _inp), c in diag.items():
        if c.get("reason"):
            reasons.setdefault(o, [])
            if c["reason"] not in reasons[o]:
                reasons[o].append(c["reason"])
    rows.append("</table>")
    if reasons:
        rows.append(
            "<p class='note'>Why verdicts are withheld: "
            + "; ".join(
                f"row {html.escape(o)}: " + " / ".join(map(html.escape, why))
                for o, why in reasons.items()
            )
            + ".</p>"
        )
    return "\n".join(rows)


def _step_text(study: NonlinearStudy) -> str:
    """What the closed-loop step shows: tracking, the other CVs' excursions, the limits."""
    st, m = study.step, study.model
    unit = m.outputs[m.output_index(st["stepped"])].unit
    settle = (
        f"settles within {100 * SETTLE_BAND:g} % of the step {st['jt_settling_h']:.2f} h after it"
        if math.isfinite(st["jt_settling_h"])
        else f"does not settle within {100 * SETTLE_BAND:g} % of the step in the run"
    )
    ends = ", ".join(
        f"{k} {v:+.2g} {m.outputs[m.output_index(k)].unit}" for k, v in st["final_errors"].items()
    )
    others = "; ".join(
        f"{k} moves up to {v['peak_deviation']:.2g} {v['unit']} from its set-point "
        f"({v['peak_at_h']:.2f} h after the step) and is back within a tenth of that after "
        f"{v['within_a_tenth_of_its_peak_after_h']:.2f} h"
        for k, v in st["other_cvs"].items()
    )
    return (
        f"<p>{html.escape(st['stepped'])} set-point step to {st['step_to']:g} {html.escape(unit)} "
        f"at {STEP_AT:g} h: {html.escape(st['stepped'])} {settle}, and ends "
        f"{100 * st['jt_final_error_share']:.1f} % of the step from its set-point at "
        f"{STEP_HOURS:g} h (errors then: {html.escape(ends)}): a slow closed-loop mode of "
        f"several hours takes the last per cent away. {html.escape(others)}. The other CVs' "
        "excursions are the MPC answering the step through the coupled circuit (PSE first "
        "moves the wrong way after a CFF move, which the first-order model lacks). MV "
        f"samples outside their limits: {st['mv_samples_outside_limits']}; CV samples "
        f"outside their limits: {st['cv_samples_outside_limits']}.</p>"
    )


def render_nonlinear(study: NonlinearStudy) -> str:
    """The nonlinear case study as one self-contained HTML page."""
    s, f = study.settings, study.files
    id_rows, scores = _html_rows(study)
    parts = [
        *_html_head(study),
        "<h2>1. The model: identified from step tests</h2>",
        "<table><tr><th>row</th><th>R²</th><th>residual σ</th><th>Ljung–Box p</th></tr>"
        + id_rows
        + "</table>",
        "<p class='note'>The fit explains 99.7–99.9 % of each row, but its residuals are not "
        "white: the circuit's responses are not first order (PSE first moves the wrong way "
        "after a CFF step; the sump level mixes an integrator with the return through the "
        "mill). "
        + (
            "The identification reproduces the shipped model file exactly."
            if s["model_is_shipped_identification"]
            else "<b>The identification differs from the shipped model file.</b>"
        )
        + "</p>",
        _img(f["fig_identification"], "Step tests of the circuit (data) and the model's fit"),
        "<h2>2. Closed loop on the circuit</h2>",
        _step_text(study),
        _img(f["fig_step"], "JT set-point step on the nonlinear circuit under the MPC"),
        "<h2>3. Diagnosis against the re-linearised truth</h2>",
        "<table><tr><th>scenario</th><th>channels beyond tolerance (truth)</th>"
        "<th>channels diagnosed yes</th><th>verdicts right</th><th>wrong</th>"
        "<th>inconclusive</th></tr>" + scores + "</table>",
        _img(f["fig_truth"], "Diagnosed ratios (95 % intervals) against the truth"),
        *(_run_table(r) for r in study.runs),
        "<p class='note'>What it would take to decide: the diagnosis withholds a row's "
        "verdicts when the row's residuals are not white or still correlate with past MVs, "
        "which on this circuit is the first-order form failing, not noise (the same fits "
        "on noise-free data at a quarter of the excitation give the same ratios, so it is "
        "not nonlinearity over the amplitude). Deciding here needs a richer element form "
        "in the model (a lead-lag or a second time constant).</p>",
        "<h2>4. Settings</h2>",
        "<pre>" + html.escape(json.dumps(s, indent=2)) + "</pre>",
        "<p class='note'>Timings [s]: "
        + html.escape(", ".join(f"{k} {v:.2f}" for k, v in study.timings.items()))
        + ". Files next to this report: "
        + html.escape(", ".join(sorted(p.name for p in f.values() if p.name != "report.html")))
        + ".</p>",
        f"<script>{_CHECK_IMAGES}</script>",
        "</body></html>",
    ]
    return "\n".join(parts)


def _html_head(study: NonlinearStudy) -> list[str]:
    """The page's head, title and opening paragraphs (what the study is, its command)."""
    s = study.settings
    return [
        "<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>",
        "<title>mpmkit: the nonlinear grinding mill case study</title>",
        f"<style>{_CSS}</style></head><body>",
        "<h1>Model-plant mismatch on the nonlinear grinding mill</h1>",
        "<p>The plant is the le Roux et al. (2013) run-of-mine milling circuit (mill, sump, "
        "hydrocyclone; 8 states, measurement delays of 1 min on PSE and JT). The MPC runs on "
        f"<code>{html.escape(study.model.name)}</code>, the first-order-plus-delay model "
        "identified from its step tests at Survey 3. The mismatch is physics: harder ore and "
        "worn liners. The truth of each scenario is the circuit re-linearised where the MPC "
        "takes it (the steady state with the CVs at their set-points), identified exactly "
        "as the model was, and set against the model channel by channel.</p>",
        f"<p>Command: <code>{html.escape(s['command'])}</code>. Each scenario: "
        f"{s['hours']:g} h, {html.escape(s['excitation'])} excitation, noise "
        f"{html.escape(', '.join(f'{k} {v:g}' for k, v in s['noise'].items()))} "
        f"(σ, model units), seed {s['seed']}.</p>",
    ]


def _html_rows(study: NonlinearStudy) -> tuple[str, str]:
    """The table rows of the identification (one per CV row) and of the scores (one per
    scenario)."""
    id_rows = "".join(
        f"<tr><td>{html.escape(r['output'])}</td><td>{r['r_squared']:.4f}</td>"
        f"<td>{r['residual_sigma']:.3g} {html.escape(r['unit'])}</td>"
        f"<td>{r['ljung_box_p']:.2g}</td></tr>"
        for r in study.identification.rows
    )
    scores = "".join(
        f"<tr><td>{html.escape(r.scenario)}</td><td>{len(r.beyond_tolerance())}</td>"
        f"<td>{html.escape(', '.join(r.flagged()) or 'none')}</td><td>{r.score['right']}</td>"
        f"<td>{r.score['wrong']}</td><td>{r.score['inconclusive']}</td></tr>"
        for r in study.runs
    )
    return id_rows, scores
