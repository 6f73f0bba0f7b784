"""What the monitor is set to (`MonitorSettings`) and what each update says
(`WindowResult`), with the pieces a channel's estimate is written in."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from mpmkit._json import finite
from mpmkit.detection import Tolerances
from mpmkit.errors import SettingsError
from mpmkit.models import ProcessModel, parse_duration
from mpmkit.monitoring._alarms import Alarm

__all__ = ["SERIES", "MonitorSettings", "WindowResult"]


@dataclass(frozen=True)
class MonitorSettings:
    """How the record is rolled through.

    Parameters
    ----------
    window, every : float or str
        Window length and update interval: a number in the model's time unit or a
        duration (``"24h"``, ``"1h"``). ``window`` must be a whole number of ``every``.
    tolerances : Tolerances
        The verdicts' tolerances and confidence levels (paper Table 2 rules).
    persist : int
        An alarm needs the same direction in this many consecutive updates.
    alarm_confidence : float
        Level of the interval an alarm's direction must clear (the verdicts of each
        window use ``tolerances``' own levels); see `mpmkit.monitoring` for the false-alarm
        rate it implies.
    noise_ratio : float
        A row whose residual σ leaves [1/noise_ratio, noise_ratio] × the reference
        window's for ``persist`` updates is reported as a noise change.
    history : int or None
        Updates kept in `Monitor.results` (None: all). A run of months keeps only the last
        ones whole; `Monitor.series` keeps every update's ratios for the timeline.
    alarm_on : {"any", "matters"}
        ``any``: every confirmed change is an alarm, with what it costs the MPC (when
        ``costs``); ``matters``: only a change whose cost's 95 % interval lies beyond
        ``performance_loss`` (`mpmkit.relevance.relevance_verdict`), the others listed in
        the update's ``below_loss``. A change is costed once, when it is confirmed.
    performance_loss : float or None
        The rise of the MPC's own cost that matters (0.1: +10 %; None: the default of
        `mpmkit.relevance`).
    costs : bool
        Cost each model alarm on the operating profile (`mpmkit.relevance.impact_of`).
    profile : OperatingProfile or None
        The operating profile of the costs (None: `mpmkit.relevance.OperatingProfile`).
    warmup : float or str or None
        Samples left out at the start (the model's response to MV moves made before the
        record began is unknown): default three times the slowest time constant, at most a
        quarter of the window.

    Examples
    --------
    >>> from mpmkit.models import mill
    >>> MonitorSettings(window="24h", every="1h", warmup=0).samples(mill())
    (8640, 360, 0)
    """

    window: float | str = "24h"
    every: float | str = "1h"
    tolerances: Tolerances = field(default_factory=Tolerances)
    persist: int = 3
    alarm_confidence: float = 0.999999
    noise_ratio: float = 1.3
    warmup: float | str | None = None
    history: int | None = None
    alarm_on: str = "any"
    performance_loss: float | None = None
    costs: bool = True
    profile: object = None

    def samples(self, model: ProcessModel) -> tuple[int, int, int]:
        """(window, every, warm-up) in samples of ``model``; `SettingsError` if unusable."""
        ts, unit = model.sample_time, model.time_unit
        w = parse_duration(self.window, unit, "window") / ts
        e = parse_duration(self.every, unit, "every") / ts
        for name, v in (("window", w), ("every", e)):
            if abs(v - round(v)) > 1e-6 or round(v) < 1:
                raise SettingsError(
                    f"{name}={self.window if name == 'window' else self.every!r}: not a whole "
                    f"number of samples of {ts:g} {unit}",
                    parameter=name,
                )
        w, e = round(w), round(e)
        if w % e or w // e < 2:
            raise SettingsError(
                f"window={self.window!r} must be a whole number (at least 2) of every="
                f"{self.every!r}",
                parameter="window",
            )
        if not (isinstance(self.persist, int) and 1 <= self.persist <= 100):
            raise SettingsError(f"persist={self.persist!r}: 1 to 100", parameter="persist")
        if self.history is not None and not (isinstance(self.history, int) and self.history >= 1):
            raise SettingsError(f"history={self.history!r}: None or >= 1", parameter="history")
        if self.alarm_on not in ("any", "matters"):
            raise SettingsError(
                f"alarm_on={self.alarm_on!r}: 'any' or 'matters'", parameter="alarm_on"
            )
        if self.alarm_on == "matters" and not self.costs:
            raise SettingsError("alarm_on='matters' needs costs=True", parameter="alarm_on")
        loss = self.performance_loss
        if loss is not None and not (isinstance(loss, int | float) and 0 < loss < 100):
            raise SettingsError(
                f"performance_loss={loss!r} must be a share > 0 (0.1 is +10 %)",
                parameter="performance_loss",
            )
        if not (math.isfinite(self.noise_ratio) and self.noise_ratio > 1):
            raise SettingsError(
                f"noise_ratio={self.noise_ratio!r} must be > 1", parameter="noise_ratio"
            )
        if self.warmup is None:
            taus = [1 / el.alpha for _, _, el in model.G if el is not None and el.alpha > 0]
            warm = min(3 * max(taus, default=0.0) / ts, w / 4)
        else:
            zero = self.warmup in (0, "0") or str(self.warmup).strip() in ("0h", "0min", "0s")
            warm = 0.0 if zero else parse_duration(self.warmup, unit, "warmup") / ts
        # whole blocks: updates then fall on whole multiples of ``every`` from the start
        return w, e, math.ceil(math.ceil(warm) / e) * e


@dataclass
class WindowResult:
    """One update: the window [start, end) (model time unit), per channel the estimates and
    verdicts, per row the noise, the alarms raised by it, and the false-alarm rate that
    its intervals imply (alarms per 30 days, at most).

    Examples
    --------
    >>> WindowResult(0.0, 24.0, [], []).to_dict()["end"]
    24.0
    """

    start: float
    end: float
    channels: list[dict]
    rows: list[dict]
    alarms: list[Alarm] = field(default_factory=list)
    false_alarms_per_30_days: float = math.nan
    #: screened directions the full diagnosis of the window did not confirm
    unconfirmed: list[str] = field(default_factory=list)
    #: confirmed changes not raised: their cost lies within the performance loss, or is
    #: not shown to lie beyond it (``alarm_on="matters"``), each as its alarm's text
    below_loss: list[str] = field(default_factory=list)
    #: model alarms active after this update (raised by it or before, not yet cleared)
    active: int = 0

    def to_dict(self) -> dict:
        return {
            "start": self.start,
            "end": self.end,
            "rows": self.rows,
            "channels": self.channels,
            "alarms": [a.to_dict() for a in self.alarms],
            "unconfirmed": self.unconfirmed,
            "below_loss": self.below_loss,
            "active_alarms": self.active,
            "false_alarms_per_30_days": self.false_alarms_per_30_days,
        }

    def line(self, time_unit: str) -> str:
        """The running text line of the update."""
        names = {"gain": "gain", "dynamics": "τ", "delay": "delay"}
        flagged = [
            f"{c['output']}/{c['input']} "
            + " ".join(
                f"{name} {c[p]['verdict']}"
                for p, name in names.items()
                if c[p]["verdict"] not in (None, "none")
            )
            for c in self.channels
            if c["mismatch"] == "yes"
        ]
        noise = ", ".join(
            f"{r['output']} σ×{r['sigma_ratio']:.2f}" if r["sigma_ratio"] is not None
            else f"{r['output']} σ –"
            for r in self.rows
        )  # fmt: skip
        return (
            f"[{self.start:g}, {self.end:g}) {time_unit}: yes {len(flagged)}"
            f"{' (' + '; '.join(flagged) + ')' if flagged else ''}; noise {noise}; "
            f"alarms {self.active} active, {len(self.alarms)} new"
        )


#: The parameters of a `Monitor.series` row, per channel in the model's order (a delay in
#: samples), each with the values of `FIELDS`.
SERIES = ("gain", "dynamics", "delay")

#: Per parameter of a `Monitor.series` row: the screen's estimate and 95 % interval, the
#: update's settled reading where it is confirmed (a full diagnosis of the data since a
#: change, or an active alarm's), and the reading's `STATUS`.
FIELDS = ("screen", "screen_low", "screen_high", "value", "low", "high", "status")

#: 0: the screen's reading; 1: its direction withheld (a candidate the full diagnosis has
#: not confirmed); 2: a confirmed reading (its numbers in ``value``, ``low``, ``high``).
STATUS = {"screen": 0, "withheld": 1, "confirmed": 2}


def _estimate_key(part: str, channel: dict) -> str:
    """The key of a channel part's estimate, as the full diagnosis names it."""
    if part == "gain":
        return "ratio"
    if part == "delay":
        return "difference"
    return "plant_pole" if channel.get("integrating") else "time_constant_ratio"


def _numbers(channel: dict, part: str, ts: float) -> list[float]:
    """Estimate and 95 % interval of a channel's part (a delay in samples of ``ts``)."""
    v = channel[part]
    if part == "dynamics" and channel.get("integrating"):
        return [math.nan] * 3  # an integrator's pole: not a time-constant ratio
    ci = v.get("ci") or [None, None]
    x = [math.nan if x is None else float(x) for x in (v.get(_estimate_key(part, channel)), *ci)]
    return [e / ts for e in x] if part == "delay" else x


def _compact(res: WindowResult, ts: float) -> np.ndarray:
    """[end, then per channel and `SERIES` part: the screen's three numbers]; called before
    the update settles its words (`_settled` adds the rest of `FIELDS`)."""
    out = [res.end]
    for c in res.channels:
        for part in SERIES:
            out += _numbers(c, part, ts) + [math.nan] * 4
    return np.array(out, dtype=float)


def _settled(row: np.ndarray, res: WindowResult, ts: float) -> np.ndarray:
    """`_compact`'s ``row`` with the settled readings and their status filled in."""
    w = len(FIELDS)
    for n, c in enumerate(res.channels):
        for k, part in enumerate(SERIES):
            at = 1 + w * (len(SERIES) * n + k)
            v = c[part]
            if c.get("source", "").startswith("full") or "screen" in v:  # an active alarm's
                row[at + 3 : at + 7] = [*_numbers(c, part, ts), STATUS["confirmed"]]
            else:
                withheld = "screen_verdict" in v
                row[at + 6] = STATUS["withheld" if withheld else "screen"]
    return row


def _part(est: float, sd: float, z: float, verdict: str, name: str) -> dict:
    return {
        "verdict": verdict,
        name: finite(est),
        "sd": finite(sd),
        "ci": [finite(est - z * sd), finite(est + z * sd)],
    }
