"""Alarms of the moving-window diagnosis: persistence, the false-alarm rate it implies,
and noise changes told apart from model changes.

A model alarm is raised on one parameter of one channel (gain, time constant or delay)
when the screen (the linearised window fit) shows its interval at the alarm confidence
beyond the verdict tolerance in the same direction for ``persist`` consecutive updates,
and the full time-domain diagnosis of the window (`mpmkit.detection.estimate_pmr`, its
own Table 2 rules and residual tests) confirms a direction in that row: the alarms are the
directions that diagnosis finds, so a delay change the linear screen sees as a gain change
is named a delay change. The diagnosis looks at the data since the change's estimated start
(a window that straddles a change fails its residual tests). An alarm is cleared when the
window's verdict has been ``none`` for ``persist`` updates.

Under the null (plant = model, calibrated Gaussian intervals) one update raises a
direction on a parameter with standard deviation sd with probability at most
p = 2 Φ(−z_alarm − tol/sd); consecutive windows overlap, so the persistence buys little
against chance and the bound counts every update as if it alone could raise the alarm:
the implied rate is Σ_parameters p × updates per 30 days. A row whose residual σ leaves
[1/ratio, ratio] × its reference window's for ``persist`` updates is a noise change: it is
reported as such and is not a model alarm: the fit's intervals use each window's own σ,
so a noisier sensor widens them rather than moving the estimates. (It may also be
dynamics the screen has no column for, such as a pole appearing on an integrating
channel: the text says no model change was confirmed, not that there is none.) It is not
reported on a row with an active model alarm, whose misfit alone makes the residual larger.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from scipy.special import ndtr

__all__ = ["DIRECTIONS", "Alarm", "AlarmRule", "false_alarm_share"]

#: The verdicts that are a direction (a model alarm's).
DIRECTIONS = frozenset({"higher", "lower", "inverted", "faster", "slower", "longer", "shorter"})
_PARTS = ("gain", "dynamics", "delay")


@dataclass(frozen=True)
class Alarm:
    """One alarm: a model change on a channel's parameter, or a noise change on a CV.

    Examples
    --------
    >>> a = Alarm("model", "XD", "R", "gain", "higher", raised_at=850.0, start=600.0,
    ...           start_range=(600.0, 650.0), estimate=1.95, ci=(1.68, 2.22), time_unit="min")
    >>> print(a.text())
    ALARM XD/R gain higher at 850 min: 1.95 [1.68, 2.22] (95 %; plant/model), started ≈ 600
    min (between 600 and 650 min)
    >>> a.to_dict()["start_range"]
    [600.0, 650.0]
    """

    kind: str  # "model" or "noise"
    output: str
    input: str | None
    parameter: str  # "gain", "dynamics", "delay", or "noise"
    direction: str  # a Table 2 direction, or "noisier" / "quieter"
    raised_at: float  # end of the update that raised it, model time unit
    start: float | None  # estimated start of the change, model time unit
    start_range: tuple[float, float] | None
    estimate: float | None
    ci: tuple[float | None, float | None]
    time_unit: str
    #: never seen within tolerance since monitoring began: it may predate the record
    from_start: bool = False
    #: what the change costs the MPC (`mpmkit.relevance.ChannelImpact.to_dict` and the
    #: ``performance_loss``), or None where it was not costed
    control: dict | None = None

    def text(self) -> str:
        """One line an operator reads."""
        u = self.time_unit
        if self.kind == "noise":
            return (
                f"NOISE CHANGE {self.output}: residual σ × {self.estimate:.2f} of the "
                f"reference window ({self.direction}), at {self.raised_at:g} {u}; no model "
                "change confirmed (a noisier sensor, a new disturbance, or dynamics the "
                "model's form does not hold)"
            )
        name = {"gain": "gain", "dynamics": "time constant", "delay": "delay"}[self.parameter]
        lo, hi = self.ci
        when = ""
        if self.start is not None:
            a, b = self.start_range
            when = f", started ≈ {self.start:g} {u} (between {a:g} and {b:g} {u})"
        if self.from_start:
            later = when.removeprefix(",") if when else " begun within the first window"
            when = (
                ", never within tolerance since monitoring began: present from the "
                "start, or" + later
            )
        est = (
            ""
            if self.estimate is None
            else f"{self.estimate:.3g}{' ' + u if self.parameter == 'delay' else ''} "
            f"[{_n(lo)}, {_n(hi)}] (95 %; {'Δθ' if self.parameter == 'delay' else 'plant/model'})"
        )
        return (
            f"ALARM {self.output}/{self.input} {name} {self.direction} at {self.raised_at:g} "
            f"{u}: {est}{when}{_cost_text(self.control)}"
        )

    def to_dict(self) -> dict:
        return {
            "kind": self.kind,
            "output": self.output,
            "input": self.input,
            "parameter": self.parameter,
            "direction": self.direction,
            "raised_at": self.raised_at,
            "start": self.start,
            "start_range": None if self.start_range is None else list(self.start_range),
            "estimate": self.estimate,
            "ci": list(self.ci),
            "time_unit": self.time_unit,
            "from_start": self.from_start,
            "control": self.control,
        }


def _cost_text(control: dict | None) -> str:
    """``; costs the MPC +12.3 % [+8.1 %, +17.0 %] (matters at +10 %)``, or nothing."""
    if not control:
        return ""

    def pct(v) -> str:
        return "unstable" if v is None else f"{100 * v:+.1f} %"

    if control.get("cost_increase") is None and control.get("reason"):
        return f"; cost not known ({control['reason']})"
    lo, hi = control["interval"]
    return (
        f"; costs the MPC {pct(control['cost_increase'])} [{pct(lo)}, {pct(hi)}] "
        f"({control['verdict']} at +{100 * control['performance_loss']:g} %)"
    )


def _n(v: float | None) -> str:
    return "—" if v is None else f"{v:.3g}"


def false_alarm_share(sd: float | None, tol: float, z_alarm: float) -> float:
    """Largest chance that one update shows a direction on a parameter that has not moved:
    2 Φ(−z_alarm − tol/sd) (1 where sd is unknown).

    Returns
    -------
    float
        The probability, in [0, 1]: 0 for ``sd`` = 0, 1 for ``sd`` None, infinite or
        negative.

    Examples
    --------
    >>> round(false_alarm_share(0.1, 0.1, 2.0), 6)
    0.0027
    >>> false_alarm_share(None, 0.1, 2.0), false_alarm_share(0.0, 0.1, 2.0)
    (1.0, 0.0)
    """
    if sd is None or not math.isfinite(sd) or sd <= 0:
        return 0.0 if sd == 0 else 1.0
    return float(2 * ndtr(-(z_alarm + tol / sd)))


class AlarmRule:
    """Persistence of directions and noise ratios over consecutive updates.

    A model alarm's key (output, input, parameter) becomes a candidate when the screen's
    direction at the alarm level has held for ``persist`` updates; it is active once
    confirmed (`activate`), and cleared when the window's verdict on it has been ``none``
    for ``persist`` updates (the plant is back within the tolerance).

    Examples
    --------
    >>> rule = AlarmRule(persist=2, noise_ratio=1.3)
    >>> higher = {"verdict": "higher", "alarm": "higher"}
    >>> channel = {"output": "XD", "input": "R", "gain": higher,
    ...            "dynamics": {"verdict": "none"}, "delay": {"verdict": "none"}}
    >>> rule.candidates(channel, 50.0), rule.candidates(channel, 100.0)
    ([], [('gain', 'higher')])
    >>> rule.activate(("XD", "R", "gain"), "higher")
    >>> rule.direction(("XD", "R", "gain")), rule.row_active("XD")
    ('higher', True)
    """

    def __init__(self, persist: int, noise_ratio: float) -> None:
        self.persist = persist
        self.noise_ratio = noise_ratio
        self._streak: dict[tuple, tuple[str | None, int]] = {}
        self._none: dict[tuple, int] = {}
        self._active: dict[tuple, str] = {}
        self._refused: dict[tuple, int] = {}
        #: per key, the end of the last update whose verdict was ``none``
        self.last_none: dict[tuple, float] = {}
        #: per row, (start, end) of the data of its last look the full fit refused, and
        #: how many looks in a row it refused
        self._looked: dict[str, tuple[float, float, int]] = {}

    def _count(self, key: tuple, word: str | None) -> int:
        last, n = self._streak.get(key, (None, 0))
        if n < 0:  # waiting after a refusal: count the updates, whatever they show
            n += 1
            self._streak[key] = (None if n < 0 else word, n if n < 0 else 1)
            return n if n < 0 else 1
        n = n + 1 if word == last else 1
        self._streak[key] = (word, n)
        return n

    def candidates(self, channel: dict, end: float) -> list[tuple[str, str]]:
        """(parameter, direction) of the channel's parameters to confirm now."""
        out = []
        for part in _PARTS:
            key = (channel["output"], channel["input"], part)
            shown = channel[part]["verdict"]
            if shown == "none":
                self.last_none[key] = end
                self._none[key] = self._none.get(key, 0) + 1
                if key in self._active and self._none[key] >= self.persist:
                    del self._active[key]  # cleared: back within the tolerance
            else:
                self._none[key] = 0
            word = channel[part].get("alarm")
            word = word if word in DIRECTIONS else None
            n = self._count(key, word)
            if word is not None and n >= self.persist and key not in self._active:
                out.append((part, word))
        return out

    def active(self, key: tuple) -> bool:
        return key in self._active

    def direction(self, key: tuple) -> str | None:
        """The direction of the active alarm of ``key`` (None: none is active)."""
        return self._active.get(key)

    def row_active(self, output: str) -> bool:
        """Whether a model alarm of row ``output`` is active."""
        return any(k[0] == output and len(k) == 3 for k in self._active)

    def activate(self, key: tuple, direction: str) -> None:
        self._active[key] = direction
        self._none[key] = 0
        self._refused.pop(key, None)

    def rewind(self, key: tuple) -> None:
        """A candidate the full fit did not confirm: it waits ``persist`` more updates, twice
        as many after each further refusal (up to 64 × ``persist``), so a screen that keeps
        seeing what the full fit keeps refusing costs few confirmations."""
        k = self._refused.get(key, 0)
        self._refused[key] = k + 1
        self._streak[key] = (None, -self.persist * (2 ** min(k, 6) - 1))

    def look(self, output: str, end: float, horizon: float) -> bool:
        """Whether row ``output``'s candidates go to the full fit at ``end``. After a look
        that refused them (`refused`), not until the data since it are half as long as its
        data; past the third refusal in a row, doubled for each, but at most ``horizon``
        (a window): nothing new would support them before. A screen that keeps seeing what
        the full fit keeps refusing (coloured disturbances) then costs a few looks a
        window.

        Examples
        --------
        >>> rule = AlarmRule(persist=3, noise_ratio=1.3)
        >>> rule.refused("PSE", 48.0, 56.0)  # 8 h of data: the next look 4 h on
        >>> rule.look("PSE", 59.0, 24.0), rule.look("PSE", 60.0, 24.0)
        (False, True)
        >>> for end in (60.0, 65.0, 70.0):  # refused again: the fourth look in a row
        ...     rule.refused("PSE", 50.0, end)
        >>> rule.look("PSE", 89.0, 24.0), rule.look("PSE", 90.0, 24.0)  # 20 h: 20 h on
        (False, True)
        """
        last = self._looked.get(output)
        if last is None:
            return True
        s0, e0, k = last
        if k <= 3:
            return end - e0 >= 0.5 * (e0 - s0)
        return end - e0 >= min(0.5 * 2 ** min(k - 3, 6) * (e0 - s0), horizon)

    def refused(self, output: str, start: float | None, end: float) -> None:
        """The full fit of row ``output``'s data from ``start`` (None: all kept) to ``end``
        confirmed none of its candidates (too little data yet, or a contradiction: that
        candidate also waits, `rewind`)."""
        k = self._looked[output][2] + 1 if output in self._looked else 1
        self._looked[output] = (end if start is None else min(start, end), end, k)

    def confirmed(self, output: str) -> None:
        """A look at row ``output`` raised an alarm: its refusals start again."""
        self._looked.pop(output, None)

    def noise(self, row: dict) -> str | None:
        """``noisier`` / ``quieter`` when a row's noise change is raised now."""
        ratio = row["sigma_ratio"]
        word = None
        if ratio is not None and math.isfinite(ratio):
            if ratio > self.noise_ratio:
                word = "noisier"
            elif ratio < 1 / self.noise_ratio:
                word = "quieter"
        key = ("noise", row["output"])
        n = self._count(key, word)
        active = self._active.get(key)
        if active is not None and word != active and n >= self.persist:
            del self._active[key]
            active = None
        if word is not None and active is None and n >= self.persist:
            if self.row_active(row["output"]):
                return None  # the model alarm explains the larger residual of its row
            self._active[key] = word
            return word
        return None
