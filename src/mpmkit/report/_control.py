"""The case study's control-relevant answer: the dither run diagnosed under the bands from
the controller, the true cost of each of the paper's mismatches for comparison, the
ranked figure and the report's section."""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

from mpmkit.data import Record
from mpmkit.diagnosis import Diagnosis, Question, diagnose_record
from mpmkit.relevance import LinearController, replace_element, tolerance_summary
from mpmkit.verdicts import HARMLESS, INCONCLUSIVE, MATTERS

__all__ = ["ControlRun", "control_run", "plot_control", "plot_cost", "relevance_score"]


@dataclass
class ControlRun:
    """A record diagnosed under the control-relevant bands, and each channel's true cost
    rise (the scenario's change of that channel alone, same profile) for comparison."""

    diagnosis: Diagnosis
    truth: dict[tuple[str, str], float]
    truth_whole: float

    @property
    def answer(self):
        return self.diagnosis.control

    def score(self) -> dict[str, int]:
        return relevance_score(self.answer.impact, self.truth)


def control_run(record: Record, plant) -> ControlRun:
    """``record`` diagnosed with the control answer; the true rises of ``plant`` (the
    scenario's plant model) on the answer's own profile."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        diag = diagnose_record(record, "pmr", question=Question("control"))
    ans = diag.control
    model, tuning = record.model, record.tuning
    from mpmkit.control import MPC, MPCTuning

    lc = LinearController.of(MPC(model, tuning or MPCTuning()))
    sh = ans.profile.shaping(model, lc.w)
    J0 = float(lc.cost(lc.plant_response(model.G), *sh))
    truth = {}
    for i, j, e in model.G:
        if e is None:
            continue
        G = replace_element(model.G, i, j, plant.G[i, j])
        rise = float(lc.cost(lc.plant_response(G), *sh)) / J0 - 1
        truth[model.outputs[i].name, model.inputs[j].name] = rise if lc.stable(G) else math.inf
    whole = float(lc.cost(lc.plant_response(plant.G), *sh)) / J0 - 1
    return ControlRun(diag, truth, whole if lc.stable(plant.G) else math.inf)


def relevance_score(impact, truth: dict) -> dict[str, int]:
    """Right, wrong and undecided relevance words against the true rises. Wrong: the true
    rise is above 1.5 × the threshold and the word says ``harmless``, or below 0.67 × and it
    says ``matters``; right: a decided word on the true side of the threshold."""
    thr = impact.threshold
    out = {"right": 0, "wrong": 0, "inconclusive": 0, "unscored": 0}
    for c in impact.channels:
        t = truth[c.output, c.input]
        if c.verdict == INCONCLUSIVE:
            out["inconclusive"] += 1
        elif (c.verdict == HARMLESS and t > 1.5 * thr) or (
            c.verdict == MATTERS and t < 0.67 * thr
        ):
            out["wrong"] += 1
        elif (c.verdict == HARMLESS) == (t < thr):
            out["right"] += 1
        else:
            out["unscored"] += 1  # a decided word within the ±50 % / −33 % grey zone
    return out


def plot_control(run: ControlRun):
    """Each channel's cost rise alone, ranked, with its 95 % interval, the true rise and
    the threshold; the whole plant on top. Returns the Figure."""
    return plot_cost(run.answer, run.truth, run.truth_whole)


def plot_cost(answer, truth: dict | None = None, truth_whole: float = math.nan):
    """Each channel's cost rise alone (``answer``: a `mpmkit.relevance.ControlAnswer`),
    most costly first, with its 95 % interval and the threshold; the whole plant on top;
    ``truth``, (output, input) → true rise, where known.

    Returns
    -------
    matplotlib.figure.Figure
        One row per channel, the cost rise in % of the MPC's cost on the x axis.

    Examples
    --------
    >>> from mpmkit.models import wood_berry
    >>> from mpmkit.relevance import (ChannelImpact, ControlAnswer, Impact,
    ...                               OperatingProfile, ToleranceTable)
    >>> c = ChannelImpact("XB", "S", "matters", 0.45, (0.41, 0.49), recovery=0.44)
    >>> imp = Impact(0.1, 0.45, (0.41, 0.49), (c,), 1.0, 100, 1, "matters")
    >>> prof = OperatingProfile().resolve(wood_berry(), 40)
    >>> table = ToleranceTable("wood-berry", 0.1, 1.0, {}, ())
    >>> fig = plot_cost(ControlAnswer(table, imp, prof, "record"))
    >>> [t.get_text() for t in fig.axes[0].get_yticklabels()]
    ['XB/S', 'whole plant']
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    imp = answer.impact
    chans = sorted(imp.channels, key=lambda c: -_finite_or(c.cost_increase, -1.0))
    names = ["whole plant"] + [f"{c.output}/{c.input}" for c in chans]
    est = [imp.cost_increase] + [c.cost_increase for c in chans]
    ivs = [imp.interval] + [c.interval for c in chans]
    known = truth or {}
    truths = [truth_whole] + [known.get((c.output, c.input), math.nan) for c in chans]
    words = [imp.verdict] + [c.verdict for c in chans]
    top = max([0.3] + [100 * v for iv in ivs for v in iv if math.isfinite(v)]) * 1.15
    colours = {MATTERS: "C3", HARMLESS: "C2", INCONCLUSIVE: "C1"}
    fig, ax = plt.subplots(figsize=(8, 0.42 * len(names) + 1.4))
    for k, (e, (lo, hi), t, w) in enumerate(zip(est, ivs, truths, words, strict=True)):
        y = len(names) - 1 - k
        hi_plot = 100 * hi if math.isfinite(hi) else top
        ax.plot([100 * lo, hi_plot], [y, y], color=colours.get(w, "k"), lw=3, alpha=0.6)
        if not math.isfinite(hi):
            ax.annotate("unstable", (top, y), fontsize=7, ha="right", va="bottom")
        ax.plot(100 * e, y, "o", color=colours.get(w, "k"))
        if math.isfinite(t):
            ax.plot(100 * t, y, "kx", ms=7)
    ax.axvline(100 * imp.threshold, color="k", ls="--", lw=1)
    ax.axvline(0, color="0.6", lw=0.8)
    ax.set_yticks(range(len(names)), names[::-1])
    ax.set_xlim(min(-1.0, ax.get_xlim()[0]), top)
    ax.set_xlabel("rise of the MPC's cost on the operating profile [%]")
    shown_truth = ", truth (x)" if truth else ""
    ax.set_title(
        "What each fitted mismatch costs: estimate (dot), 95 % interval\n(bar: red matters, "
        f"green harmless, orange inconclusive){shown_truth}, threshold (dashed)",
        fontsize=8,
    )
    fig.tight_layout()
    return fig


def _finite_or(v: float, default: float) -> float:
    return v if math.isfinite(v) else default


def control_section(run: ControlRun | None, model, figure: str | None) -> list[str]:
    """The report's section of the control-relevant answer; ``figure``: the ranked figure
    as the report's HTML."""
    if run is None:
        return []

    ans = run.answer
    s = run.score()
    parts = [
        "<h2>0. The controller's question: what does each mismatch cost?</h2>",
        "<p>The dither run diagnosed with each channel's gain, dynamics and delay judged "
        "against the band at which the MPC's own cost rises by "
        f"{ans.impact.threshold:.0%} (the tolerance table below), and the fitted plant's cost "
        "against the model's. Relevance against the true rises of the paper's mismatches: "
        f"{s['right']} right, {s['wrong']} wrong, {s['inconclusive']} inconclusive"
        f"{', ' + str(s['unscored']) + ' in the grey zone' if s['unscored'] else ''}. The "
        "strict answer (±5 % / ±0.3 sample, the paper's question) follows in sections 1–3."
        "</p>",
        ans.summary().as_html(),
        tolerance_summary(ans.table, model.time_unit, model.sample_time).as_html(),
    ]
    if figure is not None:
        parts.append(figure)
    return parts
