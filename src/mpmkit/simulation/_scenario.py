"""Mismatch scenarios: the plant is the model with some parameters changed (as in eq. 18)."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from mpmkit.errors import ScenarioError, SettingsError
from mpmkit.limits import MAX_DELAY_SAMPLES, count_text
from mpmkit.models import (
    PAPER_DESCRIPTION,
    PAPER_MISMATCH,
    WOOD_BERRY_DESCRIPTION,
    WOOD_BERRY_DRIFT,
    Element,
    ProcessModel,
    TomlSource,
    dump_toml,
    load_builtin_or_file,
    parse_duration,
)

__all__ = [
    "BUILTIN_SCENARIOS",
    "ChannelMismatch",
    "Scenario",
    "channel_truth",
    "check_scenario_file",
    "load_scenario",
    "scenario_from_meta",
]

_CHANNEL_KEYS = (
    "output", "input", "gain", "pole", "delay", "delay_shift", "time_constant", "start", "ramp"
)  # fmt: skip
_NUMBER_KEYS = _CHANNEL_KEYS[2:7]
_TIME_KEYS = ("start", "ramp")
_TOP_KEYS = ("name", "description", "channel")


@dataclass(frozen=True)
class ChannelMismatch:
    """Plant element (output, input) = model element with k·gain, α·pole, θ·delay + delay_shift,
    and the time constant τ = 1/α times ``time_constant`` at the same static gain.

    ``delay_shift`` is in the model's time unit. A negative ``gain`` inverts the channel.
    ``pole`` alone also changes the static gain K = k/α; ``time_constant`` does not (it
    divides both k and α by its value), so ``gain`` stays the static-gain ratio of a
    first-order channel. ``time_constant`` needs a pole (not on a pure integrator).

    ``start`` and ``ramp`` make the change happen during a run: the channel is the model's
    until ``start``; from then on the change (G_after − G_before) acts on the MV weighted
    by its share s(t), which rises from 0 to 1 over ``ramp`` (0: a step), through the
    channel's own dynamics (`varying_run`: an integrating channel's rate changes, not the
    level it has reached). A number is in the model's time unit, a string a duration
    (``"72h"``, ``"7d"``).

    Examples
    --------
    >>> c = ChannelMismatch("XD", "R", gain=1.3, start="2h")
    >>> c.varying, c.time_in("start", "min")
    (True, 120.0)
    >>> c.element_factors
    {'gain': 1.3, 'pole': 1.0, 'delay': 1.0, 'delay_shift': 0.0}
    """

    output: str
    input: str
    gain: float = 1.0
    pole: float = 1.0
    delay: float = 1.0
    delay_shift: float = 0.0
    time_constant: float = 1.0
    start: float | str = 0.0
    ramp: float | str = 0.0

    def __post_init__(self) -> None:
        for key in _TIME_KEYS:
            self.time_in(key, "h")  # checks the value
        for key in _NUMBER_KEYS:
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise ScenarioError(
                    f"channel {self.output}/{self.input}: {key}={v!r} is not a finite number"
                )
        if self.gain == 0:
            raise ScenarioError(f"channel {self.output}/{self.input}: gain=0 removes the channel")
        if self.pole < 0 or self.delay < 0:
            raise ScenarioError(
                f"channel {self.output}/{self.input}: pole and delay multipliers must be >= 0"
            )
        if self.time_constant <= 0:
            raise ScenarioError(
                f"channel {self.output}/{self.input}: time_constant={self.time_constant!r} "
                "must be > 0"
            )

    def time_in(self, key: str, unit: str) -> float:
        """``start`` or ``ramp`` in time unit ``unit`` (a number is already in it)."""
        v = getattr(self, key)
        if isinstance(v, str):
            try:
                return parse_duration(v, unit, key) if v.strip() not in ("0", "") else 0.0
            except SettingsError as exc:
                raise ScenarioError(f"channel {self.output}/{self.input}: {exc}") from None
        if (
            isinstance(v, bool)
            or not isinstance(v, int | float)
            or not (math.isfinite(v) and v >= 0)
        ):
            raise ScenarioError(
                f"channel {self.output}/{self.input}: {key}={v!r} must be a duration >= 0"
            )
        return float(v)

    @property
    def varying(self) -> bool:
        """True when the change starts after the run does or ramps in."""
        return self.time_in("start", "h") > 0 or self.time_in("ramp", "h") > 0

    def share(self, t: np.ndarray, unit: str) -> np.ndarray:
        """How far the change has gone at times ``t`` (time unit ``unit``): 0 to 1."""
        start, ramp = self.time_in("start", unit), self.time_in("ramp", unit)
        if ramp == 0:
            return (t >= start).astype(float)
        return np.clip((t - start) / ramp, 0.0, 1.0)

    @property
    def element_factors(self) -> dict[str, float]:
        """The factors of `Element.scaled`: ``time_constant`` folded into gain and pole."""
        return {
            "gain": self.gain / self.time_constant,
            "pole": self.pole / self.time_constant,
            "delay": self.delay,
            "delay_shift": self.delay_shift,
        }

    def to_dict(self) -> dict:
        """The one serialisation of a channel (data-file metadata, campaign rows, TOML);
        ``time_constant`` only when it is not 1 (older records read the same)."""
        d = asdict(self)
        for key, neutral in (("time_constant", 1.0), ("start", 0.0), ("ramp", 0.0)):
            if d[key] == neutral:
                del d[key]
        return d

    @classmethod
    def from_dict(cls, d: dict) -> ChannelMismatch:
        """Inverse of `to_dict`; raises `ScenarioError` on unknown or missing keys."""
        unknown = set(d) - set(_CHANNEL_KEYS)
        if unknown or "output" not in d or "input" not in d:
            raise ScenarioError(
                f"channel {d!r}: needs output and input, allows {', '.join(_CHANNEL_KEYS)}"
            )
        return cls(**d)


@dataclass(frozen=True)
class Scenario:
    """A named set of channel mismatches; channels not listed are exact.

    Examples
    --------
    >>> from mpmkit.models import wood_berry
    >>> model = wood_berry()
    >>> scenario = Scenario("drift", (ChannelMismatch("XD", "R", gain=1.3),))
    >>> model.G[0, 0].static_gain, scenario.plant(model).G[0, 0].static_gain
    (12.8, 16.64)
    >>> float(abs(scenario.true_ratio(model, np.array([0.0]))[0, 0, 0]))
    1.3
    """

    name: str
    channels: tuple[ChannelMismatch, ...] = ()
    description: str = ""

    def check(self, model: ProcessModel) -> None:
        """Raise `ScenarioError` if a channel names a variable the model does not have."""
        seen = set()
        # a built-in scenario written for another model says so (``paper`` is the mill's)
        other = (
            f"; scenario {self.name} is written for another model: give a scenario file "
            "for this one (see the README's scenario files) or 'none'"
            if self.name in BUILTIN_SCENARIOS
            else ""
        )
        for c in self.channels:
            if c.output not in model.output_names:
                raise ScenarioError(
                    f"scenario {self.name}: output {c.output!r} is not in model {model.name} "
                    f"(outputs: {', '.join(model.output_names)}){other}"
                )
            if c.input not in model.input_names:
                raise ScenarioError(
                    f"scenario {self.name}: input {c.input!r} is not in model {model.name} "
                    f"(inputs: {', '.join(model.input_names)}){other}"
                )
            i, j = model.output_index(c.output), model.input_index(c.input)
            if model.G[i, j] is None:
                raise ScenarioError(
                    f"scenario {self.name}: model has no element {c.output}/{c.input}"
                )
            if (i, j) in seen:
                raise ScenarioError(
                    f"scenario {self.name}: channel {c.output}/{c.input} listed twice"
                )
            seen.add((i, j))
            if c.time_constant != 1.0 and model.G[i, j].alpha == 0.0:
                raise ScenarioError(
                    f"scenario {self.name}: channel {c.output}/{c.input} is a pure integrator "
                    "and has no time constant to change"
                )
            if model.G[i, j].theta * c.delay + c.delay_shift < 0:
                raise ScenarioError(
                    f"scenario {self.name}: channel {c.output}/{c.input} "
                    "would get a negative delay"
                )
            theta = model.G[i, j].theta * c.delay + c.delay_shift
            if theta / model.sample_time > MAX_DELAY_SAMPLES:
                raise ScenarioError(
                    f"scenario {self.name}: channel {c.output}/{c.input} would get a delay of "
                    f"{theta:g} {model.time_unit} "
                    f"({count_text(theta / model.sample_time)} samples); "
                    f"at most {MAX_DELAY_SAMPLES:,} samples are supported"
                )

    @property
    def varying(self) -> bool:
        """True when a channel's change starts during the run or ramps in."""
        return any(c.varying for c in self.channels)

    def initial(self) -> Scenario:
        """The plant at the start of a run: only the changes in force from its start."""
        return replace(self, channels=tuple(c for c in self.channels if not c.varying))

    def multipliers(self, model: ProcessModel) -> dict[tuple[int, int], ChannelMismatch]:
        self.check(model)
        return {
            (model.output_index(c.output), model.input_index(c.input)): c for c in self.channels
        }

    def plant(self, model: ProcessModel) -> ProcessModel:
        """The plant: the model with this scenario's changes applied (for a time-varying
        scenario, once every change has run its course; `initial` is the plant before)."""
        changes = self.multipliers(model)

        def change(i: int, j: int, e: Element) -> Element:
            c = changes.get((i, j))
            if c is None:
                return e
            return e.scaled(**c.element_factors)

        return model.with_G(model.G.map(change), name=f"{model.name}+{self.name}")

    def true_ratio(self, model: ProcessModel, omega: np.ndarray) -> np.ndarray:
        """Analytic plant-model ratio Π_ij(jω) = G_ij/Ĝ_ij (paper eq. 11), (n_out, n_in, n_ω)."""
        plant = self.plant(model).G.freqresp(omega)
        mod = model.G.freqresp(omega)
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(mod != 0, plant / np.where(mod != 0, mod, 1), np.nan)

    def visible_truth(
        self, model: ProcessModel, integrating_below: float = 1e-3
    ) -> dict[tuple[str, str], dict]:
        """What data can show per channel, plant relative to model, as a truth table.

        The words come from the diagnosis's own Table 2 rules (`mpmkit.verdicts`'s
        `gain_verdict`, `time_constant_verdict`, `delay_verdict`, `mismatch_of`) applied to
        the exact change with no tolerance: any change is a direction. ``gain``: of the
        static-gain ratio (the integrator gain for channels whose model pole is below
        ``integrating_below`` per time unit); ``dynamics``: of the time-constant ratio, None
        where an integrating channel's pole moves (no finite record can see it); ``delay``:
        of θ_p − θ_m.
        """
        from mpmkit.verdicts import Tolerances

        exact = Tolerances(gain=1e-12, time_constant=1e-12, delay_samples=1e-12)
        return channel_truth(model, self.plant(model), exact, integrating_below, ratios=False)

    def to_dict(self) -> dict:
        """The one serialisation of a scenario: what data files and campaigns record."""
        d: dict = {"name": self.name}
        if self.description:
            d["description"] = self.description
        d["channels"] = [c.to_dict() for c in self.channels]
        return d

    @classmethod
    def from_dict(cls, d: dict) -> Scenario:
        """Inverse of `to_dict`; raises `ScenarioError` on a malformed channel."""
        channels = tuple(ChannelMismatch.from_dict(c) for c in d.get("channels", ()))
        return cls(str(d.get("name", "recorded")), channels, str(d.get("description", "")))

    def to_toml(self) -> str:
        """`to_dict` as a scenario file (`load_scenario` reads it back).

        Returns
        -------
        str
            The file's text: ``name``, ``description``, then one ``[[channel]]`` each.

        Examples
        --------
        >>> print(Scenario("x", (ChannelMismatch("Y", "U", gain=2.0),), 'a "q"').to_toml())
        name = "x"
        description = "a \\"q\\""
        <BLANKLINE>
        [[channel]]
        output = "Y"
        input = "U"
        gain = 2.0
        pole = 1.0
        delay = 1.0
        delay_shift = 0.0
        <BLANKLINE>
        """
        d = self.to_dict()
        doc = {k: d[k] for k in ("name", "description") if k in d}
        if d["channels"]:
            doc["channel"] = d["channels"]
        return dump_toml(doc)


def _paper() -> Scenario:
    channels = tuple(
        ChannelMismatch(out, inp, **mult) for (out, inp), mult in PAPER_MISMATCH.items()
    )
    return Scenario("paper", channels, PAPER_DESCRIPTION)


def _wood_berry_drift() -> Scenario:
    channels = tuple(
        ChannelMismatch(out, inp, **mult) for (out, inp), mult in WOOD_BERRY_DRIFT.items()
    )
    return Scenario("wood-berry-drift", channels, WOOD_BERRY_DESCRIPTION)


#: Built-in scenarios by name: ``paper`` and ``none`` (mill; ``none`` fits any model) and
#: ``wood-berry-drift`` (the Wood–Berry column).
BUILTIN_SCENARIOS = {
    "paper": _paper(),
    "none": Scenario("none", (), "plant equals model"),
    "wood-berry-drift": _wood_berry_drift(),
}


def scenario_from_meta(meta: dict) -> Scenario | None:
    """The scenario a simulated record was made with (its ``scenario`` metadata), if any.

    Returns
    -------
    Scenario or None
        The scenario of ``meta["scenario"]`` (`Scenario.from_dict`); None when the record
        has none or it is malformed.

    Examples
    --------
    >>> sc = Scenario("drift", (ChannelMismatch("XD", "R", gain=1.3),))
    >>> scenario_from_meta({"scenario": sc.to_dict()}) == sc
    True
    >>> scenario_from_meta({}) is None
    True
    """
    sc = meta.get("scenario")
    if not isinstance(sc, dict) or "channels" not in sc:
        return None
    try:
        return Scenario.from_dict(sc)
    except (TypeError, ScenarioError):
        return None


def channel_truth(
    model: ProcessModel,
    plant: ProcessModel,
    tolerances,
    integrating_below: float = 1e-3,
    ratios: bool = True,
) -> dict[tuple[str, str], dict]:
    """Per channel the Table 2 words of ``plant`` against ``model`` (both in the element
    form) under ``tolerances`` (`mpmkit.verdicts.Tolerances`), with the diagnosis's own
    rules applied to the exact ratios: ``gain`` of the static-gain ratio (the integrator
    gain's where the model pole is below ``integrating_below``), ``dynamics`` of the
    time-constant ratio (None where an integrating channel's pole moves: no finite record
    can see it), ``delay`` of θ_p − θ_m; and, with ``ratios``, the ratios themselves.

    Returns
    -------
    dict
        Keyed by (output, input) name: ``mismatch``, ``gain``, ``dynamics``, ``delay``
        (Table 2 words) and, with ``ratios``, ``ratios`` (``gain``, ``time_constant``,
        ``delay_difference``).

    Examples
    --------
    >>> from mpmkit.models import wood_berry
    >>> from mpmkit.verdicts import Tolerances
    >>> model = wood_berry()
    >>> plant = Scenario("x", (ChannelMismatch("XD", "R", gain=1.3),)).plant(model)
    >>> channel_truth(model, plant, Tolerances())[("XD", "R")]
    {'mismatch': 'yes', 'gain': 'higher', 'dynamics': 'none', 'delay': 'none',
     'ratios': {'gain': 1.3, 'time_constant': 1.0, 'delay_difference': 0.0}}
    """
    from mpmkit.verdicts import (
        NONE,
        delay_verdict,
        gain_verdict,
        mismatch_of,
        time_constant_verdict,
    )

    ts = model.sample_time
    out: dict[tuple[str, str], dict] = {}
    for i, j, e in model.G:
        p = plant.G[i, j]
        if e is None or p is None:
            continue
        integrating = e.alpha < integrating_below
        tol = tolerances.for_channel(model.outputs[i].name, model.inputs[j].name)
        g = p.k / e.k if integrating else p.static_gain / e.static_gain
        gain = gain_verdict(g, g, g, tol)
        t = math.nan
        if integrating:
            dyn = None if p.alpha != e.alpha else NONE
        else:
            t = e.alpha / p.alpha if p.alpha > 0 else math.inf
            dyn = time_constant_verdict(t, t, t, tol)
        d = p.theta - e.theta
        delay = delay_verdict(d, d, d, ts, tol)
        words = {
            "mismatch": mismatch_of(gain, dyn or NONE, delay),
            "gain": gain,
            "dynamics": dyn,
            "delay": delay,
        }
        if ratios:
            words["ratios"] = {"gain": g, "time_constant": t, "delay_difference": d}
        out[(model.outputs[i].name, model.inputs[j].name)] = words
    return out


def _line_of(src: TomlSource, block: int | None, key: str) -> int | None:
    """1-based line of ``key`` in the ``block``-th [[channel]] table (or top level)."""
    return src.line(None if block is None else "channel", block or 0, key)


def load_scenario(spec: str | Path) -> Scenario:
    """A built-in scenario by name (``paper``, ``none``, ``wood-berry-drift``) or a TOML file.

    The file has optional top-level ``name`` and ``description`` and one ``[[channel]]`` table
    per changed channel with keys ``output``, ``input`` (model names) and optional ``gain``,
    ``pole``, ``delay``, ``time_constant`` (multipliers, default 1; ``time_constant``
    keeps the static gain), ``delay_shift`` (model time unit, default 0), and ``start``,
    ``ramp`` (when the change happens: a number in the model's time unit or a duration
    such as ``"7d"``; default 0, from the start). Unknown keys and wrong types are errors
    naming the file and line.

    Returns
    -------
    Scenario
        The built-in scenario, or the file's (named by its ``name``, else the file's stem).

    Examples
    --------
    >>> [c.output + "/" + c.input for c in load_scenario("wood-berry-drift").channels]
    ['XD/R', 'XB/R', 'XB/S']
    >>> load_scenario("none").channels
    ()
    """
    src = load_builtin_or_file(spec, BUILTIN_SCENARIOS, "scenario", ScenarioError)
    if not isinstance(src, TomlSource):
        return src
    path, doc = src.path, src.doc
    src.check_top(_TOP_KEYS, ScenarioError, "top-level key")
    tables = src.tables("channel", ScenarioError)
    channels = []
    for n, table in enumerate(tables):
        for key in table:
            if key not in _CHANNEL_KEYS:
                raise ScenarioError(
                    f"{path}:{_line_of(src, n, key)}: unknown key {key!r} in channel {n + 1} "
                    f"(allowed: {', '.join(_CHANNEL_KEYS)})"
                )
        for key in ("output", "input"):
            if not isinstance(table.get(key), str):
                raise ScenarioError(
                    f'{path}:{_line_of(src, n, key)}: channel {n + 1} needs {key} = "NAME"'
                )
        values = {}
        for key in _TIME_KEYS:
            if key in table:
                v = table[key]
                if isinstance(v, bool) or not isinstance(v, int | float | str):
                    raise ScenarioError(
                        f"{path}:{_line_of(src, n, key)}: {key} = {v!r} is not a duration "
                        '(a number in the model\'s time unit, or e.g. "72h")'
                    )
                values[key] = v
        for key in _NUMBER_KEYS:
            if key in table:
                v = table[key]
                if isinstance(v, bool) or not isinstance(v, int | float):
                    raise ScenarioError(
                        f"{path}:{_line_of(src, n, key)}: {key} = {v!r} is not a number"
                    )
                values[key] = float(v)
        try:
            channels.append(ChannelMismatch(table["output"], table["input"], **values))
        except ScenarioError as exc:
            raise ScenarioError(f"{path}:{_line_of(src, n, 'output')}: {exc}") from None
    name = doc.get("name", path.stem)
    return Scenario(str(name), tuple(channels), str(doc.get("description", "")))


def check_scenario_file(spec: str | Path, model: ProcessModel) -> Scenario:
    """`load_scenario` then `Scenario.check`, with the file's lines in name errors.

    Returns
    -------
    Scenario
        The scenario, checked against ``model``; `ScenarioError` names the file and line of
        a variable ``model`` does not have.

    Examples
    --------
    >>> from mpmkit.models import mill, wood_berry
    >>> check_scenario_file("wood-berry-drift", wood_berry()).name
    'wood-berry-drift'
    >>> check_scenario_file("wood-berry-drift", mill())  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    mpmkit.errors.ScenarioError: scenario wood-berry-drift: output 'XD' is not in model mill ...
    """
    scenario = load_scenario(spec)
    try:
        scenario.check(model)
    except ScenarioError as exc:
        if isinstance(spec, str) and spec in BUILTIN_SCENARIOS:
            raise
        path = Path(spec)
        src = TomlSource(path, path.read_text(encoding="utf-8"), {})
        for n, c in enumerate(scenario.channels):
            if c.output not in model.output_names:
                raise ScenarioError(f"{path}:{_line_of(src, n, 'output')}: {exc}") from None
            if c.input not in model.input_names:
                raise ScenarioError(f"{path}:{_line_of(src, n, 'input')}: {exc}") from None
        raise ScenarioError(f"{path}: {exc}") from None
    return scenario
