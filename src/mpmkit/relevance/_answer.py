"""The controller's answer to a diagnosis: the bands used, what each mismatch costs, and
which sub-model to re-identify first (`ControlAnswer`, `control_answer`)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from mpmkit._summary import Summary
from mpmkit.control import MPC, MPCTuning
from mpmkit.relevance._impact import Impact, control_impact, point_plant
from mpmkit.relevance._loop import LinearController, frequency_grid
from mpmkit.relevance._profile import OperatingProfile
from mpmkit.relevance._table import ToleranceTable
from mpmkit.verdicts import MATTERS

__all__ = ["IMPACT_GRID", "ControlAnswer", "control_answer", "impact_of", "tolerance_summary"]

#: Frequencies of the impact's grid (`frequency_grid`).
IMPACT_GRID = 512


@dataclass(frozen=True)
class ControlAnswer:
    """The control-relevant answer of one diagnosis.

    Attributes
    ----------
    table : ToleranceTable
        The bands the verdict words used.
    impact : Impact
        The fitted mismatches' cost, per channel and together, and the ranking.
    profile : OperatingProfile
        The operating profile of the impact (the table's set-points and the disturbances
        the fit estimated).
    tuning_source : str
        Where the MPC's tuning came from (``record``, ``model file``, ``defaults``).

    Examples
    --------
    >>> from mpmkit.models import wood_berry
    >>> from mpmkit.relevance import ChannelImpact, Impact, OperatingProfile, ToleranceTable
    >>> c = ChannelImpact("XB", "S", "matters", 0.45, (0.41, 0.49), recovery=0.44)
    >>> imp = Impact(0.1, 0.45, (0.41, 0.49), (c,), 1.0, 100, 1, "matters")
    >>> prof = OperatingProfile().resolve(wood_berry(), 40)
    >>> answer = ControlAnswer(ToleranceTable("wood-berry", 0.1, 1.0, {}, ()), imp, prof, "record")
    >>> print(answer.summary().as_text().splitlines()[3])
    XB/S     matters    +45.0 %    [+41.0 %, +49.0 %]  +44.0 %
    """

    table: ToleranceTable
    impact: Impact
    profile: OperatingProfile
    tuning_source: str

    def to_dict(self) -> dict:
        d = self.impact.to_dict()
        d["profile"] = self.profile.to_dict()
        d["tuning_source"] = self.tuning_source
        d["nominal_cost"] = self.impact.nominal_cost
        return d

    def channel_dict(self, output: str, input: str) -> dict:
        return self.impact.channel(output, input).to_dict()

    def summary(self) -> Summary:
        """The ranked answer: each channel's relevance verdict and cost, most costly first."""
        imp = self.impact
        thr = imp.threshold
        order = sorted(imp.channels, key=lambda c: _order(c))
        rows = tuple(
            (
                f"{c.output}/{c.input}",
                c.verdict,
                _pct(c.cost_increase),
                f"[{_pct(c.interval[0])}, {_pct(c.interval[1])}]",
                _pct(c.recovery),
            )
            for c in order
        )
        ranked = imp.ranking()
        first = (
            f"Re-identify first: {ranked[0].output}/{ranked[0].input} (correcting it "
            f"{_recovers(ranked[0].recovery)})."
            if ranked and ranked[0].verdict == MATTERS
            else "No sub-model's mismatch is shown to matter."
            if not any(c.verdict == MATTERS for c in imp.channels)
            else ""
        )
        notes = (
            f"Whole plant: cost {_pct(imp.cost_increase)} "
            f"[{_pct(imp.interval[0])}, {_pct(imp.interval[1])}], {imp.verdict}.",
            first,
            f"Cost: the MPC's own objective per sample (its weights) on the operating profile "
            f"(set-point σ {_levels(self.profile)}{_scaled(self.profile)}, mean hold "
            f"{self.profile.hold:g} samples, the fitted disturbances), plant estimate "
            f"against the model as plant; 95 % "
            f"intervals over {imp.draws} parameter draws (seed {imp.seed}), an unstable draw "
            f"counting as +∞. matters: the interval lies beyond +{thr:.0%}; harmless: within. "
            f"Tuning: {self.tuning_source}.",
        )
        return Summary(
            f"Control relevance (performance loss {thr:.0%} of the MPC's cost)",
            ("channel", "relevance", "cost rise", "95 % interval", "recovers"),
            rows,
            tuple(n for n in notes if n),
        )


def _order(c) -> tuple:
    rank = {"matters": 0, "inconclusive": 1, "harmless": 2}.get(c.verdict, 3)
    v = c.cost_increase if math.isfinite(c.cost_increase) else -math.inf
    return (rank, -v)


def _recovers(x: float) -> str:
    if math.isinf(x):
        return "restores the loop's stability"
    return f"recovers {_pct(x)} of the cost"


def _pct(x: float) -> str:
    if math.isnan(x):
        return "n/a"
    if math.isinf(x):
        return "unstable" if x > 0 else "-inf"
    return f"{100 * x:+.1f} %"


def _scaled(profile: OperatingProfile) -> str:
    if profile.scale == 1.0:
        return ""
    return f", {profile.scale:.2g} × 5 % of each range to keep the loop within its limits"


def _levels(profile: OperatingProfile) -> str:
    return ", ".join(f"{k} {v:.3g}" for k, v in (profile.setpoint_std or {}).items())


def control_answer(
    table: ToleranceTable,
    fits,
    rows,
    model,
    tuning: MPCTuning,
    tuning_source: str,
    profile: OperatingProfile | None = None,
) -> ControlAnswer:
    """The impact of a diagnosis's ``fits`` on the table's profile plus the disturbances of
    its noise-model ``rows`` (`mpmkit.detection.PMRResult.rows`).

    Returns
    -------
    ControlAnswer
        The bands, the impact and its profile, and where the tuning came from.

    Examples
    --------
    >>> from mpmkit.detection import estimate_pmr
    >>> from mpmkit.models import wood_berry
    >>> from mpmkit.simulation import ChannelMismatch, Scenario, simulate
    >>> model = wood_berry()  # XB/S gain ×1.6: beyond its band (×0.84 … ×1.27)
    >>> sc = Scenario("s", (ChannelMismatch("XB", "S", gain=1.6),))
    >>> rec = simulate(model, sc, duration=2000, seed=2, noise={"XD": 0.01, "XB": 0.005})
    >>> pmr = estimate_pmr(rec)
    >>> from mpmkit.relevance import control_tolerances
    >>> table = control_tolerances(model, rec.tuning, cache=False)
    >>> answer = control_answer(table, pmr.fits, pmr.rows, model, rec.tuning, "record")
    >>> answer.impact.verdict, answer.to_dict()["ranking"][0]["input"]
    ('matters', 'S')
    """
    impact, prof = impact_of(fits, rows, model, tuning, table.performance_loss, profile)
    return ControlAnswer(table, impact, prof, tuning_source)


def impact_of(
    fits,
    rows,
    model,
    tuning: MPCTuning,
    performance_loss: float,
    profile: OperatingProfile | None = None,
    controller: LinearController | None = None,
) -> tuple[Impact, OperatingProfile]:
    """`control_impact` of a diagnosis's ``fits`` under the MPC ``tuning``, on ``profile``
    (default `OperatingProfile`) plus the disturbances of its noise-model ``rows``, the
    set-points scaled so the loops on the model and on the estimate stay within their
    limits; and that profile. ``controller``: the MPC's `LinearController` on the
    `IMPACT_GRID`, when the caller keeps one (a monitor costs many alarms).

    Returns
    -------
    (Impact, OperatingProfile)

    Examples
    --------
    >>> from mpmkit.detection import estimate_pmr
    >>> from mpmkit.models import wood_berry
    >>> from mpmkit.simulation import ChannelMismatch, Scenario, simulate
    >>> model = wood_berry()  # XB/S gain ×1.6: beyond its band (×0.84 … ×1.27)
    >>> sc = Scenario("s", (ChannelMismatch("XB", "S", gain=1.6),))
    >>> rec = simulate(model, sc, duration=2000, seed=2, noise={"XD": 0.01, "XB": 0.005})
    >>> pmr = estimate_pmr(rec)
    >>> impact, profile = impact_of(pmr.fits, pmr.rows, model, rec.tuning, 0.1)
    >>> c = impact.channel("XB", "S")
    >>> c.verdict, bool(0.3 < c.cost_increase < 0.6), impact.ranking()[0].input
    ('matters', True, 'S')
    """
    # 512 frequencies: the cost rises agree with 4,096 to 1 % of the rise (Wood–Berry's
    # sharpest resonance), far inside the draws' intervals, at half the time of 1,024
    lc = controller or LinearController.of(MPC(model, tuning), frequency_grid(IMPACT_GRID))
    estimate = lc.plant_response(point_plant(model, fits))
    base = (profile or OperatingProfile()).resolve(model, tuning.horizon)
    prof = base.with_disturbances(rows).resolve(model, tuning.horizon)
    prof = prof.within_limits(lc, plants=(estimate,))  # the estimate's loop stays linear too
    shaping = prof.shaping(model, lc.w)
    return control_impact(lc, fits, shaping, performance_loss, rows=rows), prof


def tolerance_summary(
    table: ToleranceTable, time_unit: str, sample_time: float | None = None
) -> Summary:
    """The bands of a tolerance table: one row per channel (``sample_time``: to say the
    cliffs' e-folding times in ``time_unit``).

    Returns
    -------
    Summary
        The table (`mpmkit._summary.Summary`: ``as_text``, ``as_html``).

    Examples
    --------
    >>> from mpmkit.models import wood_berry
    >>> from mpmkit.relevance import control_tolerances
    >>> table = control_tolerances(wood_berry(), MPCTuning(horizon=40), cache=False)
    >>> print(tolerance_summary(table, "min").as_text().splitlines()[0])
    Control-relevant tolerances of wood-berry (cost rise 10%)
    """

    def edge(pair, fmt) -> str:
        lo, hi = pair
        mark = {"unstable": "!", "limit": "", "loss": ""}
        left = ("≤" if lo.kind == "limit" else "") + fmt(lo.value) + mark[lo.kind]
        right = ("≥" if hi.kind == "limit" else "") + fmt(hi.value) + mark[hi.kind]
        return f"{left} … {right}"

    def ratio(v):
        return f"{v:.3g}"

    def samples(v):
        return "-inf" if math.isinf(v) else f"{v:+.2f}"

    rows = []
    slow = [
        (f"{c.output}/{c.input} {p}", e.efold)
        for c in table.channels
        for p in ("gain", "dynamics", "delay")
        for e in getattr(c, p)
        if e.kind == "unstable" and math.isfinite(e.efold)
    ]
    for c in table.channels:
        dyn_fmt = (lambda v: f"{v:.3g} 1/{time_unit}") if c.integrating else ratio
        rows.append(
            (
                f"{c.output}/{c.input}",
                edge(c.gain, ratio),
                edge(c.dynamics, dyn_fmt),
                edge(c.delay, samples),
            )
        )
    return Summary(
        f"Control-relevant tolerances of {table.model} (cost rise {table.performance_loss:.0%})",
        ("channel", "gain ratio", "time constant ratio (integrating: plant pole)",
         "delay (samples)"),
        tuple(rows),
        (
            "Each band is the plant deviation, one parameter of one channel at a time, at "
            f"which the MPC's own cost on the operating profile rises by "
            f"{table.performance_loss:.0%}. '!': the loop loses stability just beyond the "
            "edge (a cliff); '≤', '≥': no such rise within the search range (or the physical "
            "limit: no delay below zero).",
            *(
                ["Just beyond each cliff the loop's growing mode e-folds in "
                 + ", ".join(f"{name} {_efold(n, sample_time, time_unit)}" for name, n in slow)
                 + "."]
                if slow else []
            ),
        ),
    )  # fmt: skip


def _efold(samples: float, ts: float | None, unit: str) -> str:
    """An e-folding time in samples, or in the model's time unit given the sample time."""
    if ts is None:
        return f"{samples:,.0f} samples"
    return f"{samples:,.0f} samples ({samples * ts:.3g} {unit})"
