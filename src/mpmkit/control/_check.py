"""Does a model file's MPC tuning suit its dynamics? (``mpmkit model check``)

The rules are the ones a control engineer applies when a new model is commissioned:

* A move must reach every CV inside the prediction horizon: N_P ≥ the longest delay (in
  samples, with the record's one-sample hold) + the control horizon N_C. Below it the MPC
  does not see some channels at all and acts on the others only: a **warning**.
* The horizon should cover each self-regulating channel's settling, θ + 3τ (95 % of its
  step response; τ = 1/α): a shorter one predicts a truncated response. Integrating
  channels settle to a ramp at once after their delay. Below it: **advice**, with the
  horizon that covers it (at most `mpmkit.limits.MAX_HORIZON`).
* The sample time against the fastest time constant: above τ/2 the response is nearly
  over within a sample, and the data tell a time constant from a delay poorly; a sample
  of τ/10 to τ/3 resolves it.
* A channel without delay: the diagnosis's delay cannot become shorter than zero, so for
  it only ``longer`` or ``none`` can be said, and its interval is one-sided.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from mpmkit._summary import Summary
from mpmkit.control._mpc import MPCTuning
from mpmkit.limits import MAX_HORIZON
from mpmkit.models import ProcessModel, duration_text

__all__ = ["ChannelTiming", "Finding", "TuningCheck", "channel_timings", "check_tuning"]

#: Share of a first-order step response the horizon should cover: θ + 3τ is 95 %.
SETTLING_TAUS = 3.0
#: A pole whose α·ts·`MAX_HORIZON` is below this is an integrator for the horizon rule.
INTEGRATING = 1e-3
#: Above this share of the fastest time constant the sample time is coarse.
COARSE_SAMPLE = 0.5
#: The sample time suggested for a coarse one: this share of the fastest time constant.
SUGGESTED_SAMPLE = (0.1, 1 / 3)


@dataclass(frozen=True)
class ChannelTiming:
    """One channel's timing in samples: its delay, its slowest time constant (inf for an
    integrating channel) and the samples the horizon needs to cover its settling.

    Examples
    --------
    >>> ChannelTiming("T", "F", 6.75, 7.5, 30.25).integrating
    False
    """

    output: str
    input: str
    delay: float
    time_constant: float
    settling: float

    @property
    def integrating(self) -> bool:
        return math.isinf(self.time_constant)


@dataclass(frozen=True)
class Finding:
    """One thing the check found: ``level`` ``warning`` (the MPC misses a channel) or
    ``advice``, its topic and what to do.

    Examples
    --------
    >>> Finding("advice", "horizon", "N_P = 20 samples covers 66% …").level
    'advice'
    """

    level: str
    topic: str
    text: str


@dataclass(frozen=True)
class TuningCheck:
    """What `check_tuning` found, with the values it suggests.

    Examples
    --------
    >>> from mpmkit.models import wood_berry
    >>> check = check_tuning(wood_berry(), MPCTuning(horizon=40))
    >>> check.ok, check.summary().rows[1][:4]
    (True, ('XD/S', '3', '21', '67'))
    """

    model: ProcessModel
    tuning: MPCTuning
    channels: tuple[ChannelTiming, ...]
    findings: tuple[Finding, ...]
    suggested: dict

    @property
    def ok(self) -> bool:
        """No warning (advice may remain)."""
        return not any(f.level == "warning" for f in self.findings)

    def summary(self) -> Summary:
        """Each channel's timing against the horizon, then the findings and suggestions."""
        m, t = self.model, self.tuning
        ts = duration_text(m.sample_time, m.time_unit)
        rows = tuple(
            (
                f"{c.output}/{c.input}",
                f"{c.delay:.3g}",
                "integrating" if c.integrating else f"{c.time_constant:.3g}",
                f"{math.ceil(c.settling)}",
                "yes" if t.horizon >= c.settling else "no",
            )
            for c in self.channels
        )
        head = ("channel", "delay [samples]", "τ [samples]", "θ + 3τ [samples]", "covered")
        notes = [f"{f.level}: {f.topic}: {f.text}" for f in self.findings]
        s = self.suggested
        notes.append(
            f"suggested [mpc]: horizon = {s['horizon']}, control_horizon = "
            f"{s['control_horizon']} (now {t.horizon} and {t.control_horizon})"
        )
        title = (
            f"MPC tuning of {m.name}: sample {ts}, horizon N_P = {t.horizon} samples, "
            f"control horizon N_C = {t.control_horizon}"
        )
        return Summary(title, head, rows, tuple(notes))

    def to_dict(self) -> dict:
        return {
            "model": self.model.name,
            "ok": self.ok,
            "tuning": {
                "horizon": self.tuning.horizon,
                "control_horizon": self.tuning.control_horizon,
            },
            "suggested": dict(self.suggested),
            "channels": [
                {
                    "output": c.output,
                    "input": c.input,
                    "delay_samples": c.delay,
                    "time_constant_samples": None if c.integrating else c.time_constant,
                    "settling_samples": c.settling,
                }
                for c in self.channels
            ],
            "findings": [f.__dict__ for f in self.findings],
        }


def channel_timings(
    model: ProcessModel, taus: float = SETTLING_TAUS, span: int = MAX_HORIZON
) -> list[ChannelTiming]:
    """Each channel's timing in samples: delay, slowest time constant and the samples
    after a move until ``taus`` time constants have passed (θ + the one-sample hold +
    ``taus`` τ; a sum: its slowest part and longest delay). A pole with α·ts·``span``
    below `INTEGRATING` is an integrator over ``span`` samples: its settling is its delay.

    Returns
    -------
    list of ChannelTiming
        One per element, in the model's row order.

    Examples
    --------
    >>> from mpmkit.models import wood_berry
    >>> round(channel_timings(wood_berry())[1].settling, 1)  # XD/S: 3 + 1 + 3 × 21
    67.0
    """
    ts = model.sample_time
    out = []
    for i, j, e in model.G:
        if e is None:
            continue
        delay, tau, settle = 0.0, 0.0, 0.0
        for p in e.parts:
            slow = p.alpha * ts * span < INTEGRATING
            t_p = math.inf if slow else 1.0 / (p.alpha * ts)
            s_p = p.theta / ts + 1 + (0.0 if slow else taus * t_p)
            delay, tau, settle = max(delay, p.theta / ts), max(tau, t_p), max(settle, s_p)
        out.append(ChannelTiming(model.outputs[i].name, model.inputs[j].name, delay, tau, settle))
    return out


def _horizon_findings(chans, tuning: MPCTuning, model: ProcessModel) -> tuple[list[Finding], int]:
    ts, unit = model.sample_time, model.time_unit
    ts_text = duration_text(ts, unit)
    n_c = tuning.control_horizon
    reach = max(chans, key=lambda c: c.delay)
    needed = math.ceil(reach.delay) + 1 + n_c
    slow = max(chans, key=lambda c: c.settling)
    settle = math.ceil(slow.settling)
    found = []
    if tuning.horizon < needed:
        found.append(
            Finding(
                "warning",
                "horizon",
                f"N_P = {tuning.horizon} samples does not reach past {reach.output}/"
                f"{reach.input}'s delay ({reach.delay:.3g} samples + the one-sample hold) "
                f"plus N_C = {n_c}: the MPC does not see what its moves do there; "
                f"N_P ≥ {needed} samples",
            )
        )
    if tuning.horizon < settle:
        more = (
            ""
            if settle <= MAX_HORIZON
            else (
                f"; that is beyond the longest horizon the tool runs ({MAX_HORIZON}): a "
                "longer sample time shortens it"
            )
        )
        found.append(
            Finding(
                "advice",
                "horizon",
                f"N_P = {tuning.horizon} samples covers {tuning.horizon / settle:.0%} of "
                f"{slow.output}/{slow.input}'s settling (θ + 3τ = {settle} samples of "
                f"{ts_text}, {duration_text(settle * ts, unit)}): the MPC predicts a "
                f"truncated response{more}",
            )
        )
    return found, min(max(needed, settle, tuning.horizon), MAX_HORIZON)


def _sample_findings(chans, model: ProcessModel) -> list[Finding]:
    found = []
    regulating = [c for c in chans if not c.integrating]
    if regulating:
        fast = min(regulating, key=lambda c: c.time_constant)
        if fast.time_constant < 1 / COARSE_SAMPLE:
            tau = fast.time_constant * model.sample_time
            lo, hi = (f * tau for f in SUGGESTED_SAMPLE)
            found.append(
                Finding(
                    "advice",
                    "sample time",
                    f"{duration_text(model.sample_time, model.time_unit)} is "
                    f"{1 / fast.time_constant:.2g}× "
                    f"{fast.output}/{fast.input}'s time constant ({tau:.3g} "
                    f"{model.time_unit}): its response is nearly over within a sample, and "
                    "the data tell its time constant from its delay poorly; a sample of "
                    f"{lo:.3g}–{hi:.3g} {model.time_unit} resolves it",
                )
            )
    zero = [f"{c.output}/{c.input}" for c in chans if c.delay == 0.0]
    if zero:
        found.append(
            Finding(
                "advice",
                "no delay",
                f"{', '.join(zero)} have no delay: a diagnosis can say only 'longer' or "
                "'none' of their delay (it cannot become shorter than zero), and the "
                "interval is one-sided; the record's one-sample hold is the loop's only "
                "dead time there",
            )
        )
    return found


def check_tuning(model: ProcessModel, tuning: MPCTuning) -> TuningCheck:
    """Whether ``tuning`` suits ``model``'s dynamics (the module's rules), with the
    horizon that suits them.

    Returns
    -------
    TuningCheck
        Each channel's timing, the findings (warnings first) and the suggested
        ``horizon`` and ``control_horizon``.

    Examples
    --------
    >>> from mpmkit.models import wood_berry
    >>> check = check_tuning(wood_berry(), MPCTuning(horizon=20))
    >>> [f.level for f in check.findings], check.suggested["horizon"]
    (['advice'], 67)
    >>> check_tuning(wood_berry(), MPCTuning(horizon=10)).ok
    False
    """
    chans = channel_timings(model)
    found, horizon = _horizon_findings(chans, tuning, model) if chans else ([], tuning.horizon)
    found += _sample_findings(chans, model)
    found.sort(key=lambda f: f.level != "warning")
    suggested = {"horizon": horizon, "control_horizon": min(tuning.control_horizon, horizon)}
    return TuningCheck(model, tuning, tuple(chans), tuple(found), suggested)
