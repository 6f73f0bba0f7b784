"""Set-point excitation signals per CV: white, PRBS / generalised binary noise, band-limited
noise and multisines with excluded bands; as a recipe (TOML) and as a realised schedule (CSV).

The paper dithers every set-point with white noise held one sample (paper §6) and names as
future work shaping the dither to exclude frequencies and to spare the actuators. An
`ExcitationRecipe` says per CV which signal, how large (its standard deviation, in the CV's
engineering unit) and in which band; `ExcitationSchedule` is a realised recipe, the set-point
offsets a plant engineer loads into a DCS, one row per sample.

Frequencies are in rad per time unit: a plain number is in rad per the model's time unit, a
string names its unit (``"0.5rad/h"``, ``"2rad/min"``, ``"0.01rad/s"``).
"""

from __future__ import annotations

import math
import re
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal, get_args

import numpy as np

from mpmkit.data import DataWarning
from mpmkit.errors import ScenarioError
from mpmkit.models import TIME_UNITS, ProcessModel, convert_time, dump_toml, parse_duration
from mpmkit.models import load_builtin_or_file as _load_toml
from mpmkit.simulation._schedule import ExcitationSchedule, _read_schedule

__all__ = [
    "ExcitationRecipe",
    "ExcitationSchedule",
    "SetpointSignal",
    "SignalFamily",
    "load_excitation",
    "parse_frequency",
]

SignalFamily = Literal["white", "prbs", "filtered", "multisine"]

_FREQ = re.compile(r"^\s*([0-9]*\.?[0-9]+(?:[eE][-+]?[0-9]+)?)\s*(?:rad/([a-z]+))?\s*$")


def parse_frequency(value: float | str, unit: str, name: str = "frequency") -> float:
    """A frequency in rad per ``unit``: a plain number already is; ``"0.5rad/h"`` is
    converted (units of `TIME_UNITS`).

    Returns
    -------
    float
        The frequency in rad per ``unit``; `ScenarioError` naming ``name`` when ``value`` is
        no frequency or negative.

    Examples
    --------
    >>> parse_frequency(2, "min")
    2.0
    >>> parse_frequency("2rad/min", "h")
    120.0
    >>> parse_frequency("0.5rad/h", "min")
    0.008333333333333333
    """
    if isinstance(value, bool):
        raise ScenarioError(f"{name}={value!r} is not a frequency")
    if isinstance(value, int | float):
        w, given = float(value), unit
    else:
        m = _FREQ.match(str(value))
        if m is None or (m.group(2) and m.group(2) not in TIME_UNITS):
            raise ScenarioError(
                f"{name}={value!r} is not a frequency: a number in rad per the model's time "
                f"unit, or with a unit, e.g. 0.5rad/h (units: {', '.join(TIME_UNITS)})"
            )
        w, given = float(m.group(1)), m.group(2) or unit
    if not (math.isfinite(w) and w >= 0):
        raise ScenarioError(f"{name}={value!r} must be a finite frequency >= 0")
    # rad per `given` → rad per `unit`: a time unit r times longer holds r times the radians
    return w * convert_time(1.0, unit, given)


@dataclass(frozen=True)
class SetpointSignal:
    """One CV's set-point excitation.

    Parameters
    ----------
    family : {"white", "prbs", "filtered", "multisine"}
        ``white``: Gaussian white noise held one sample (the paper's dither). ``prbs``: ±
        ``amplitude``; the sign is drawn afresh every ``hold`` (switching with probability
        1/2 per hold), or flips with probability ``switch_probability`` every sample
        (generalised binary noise). ``filtered``: Gaussian noise with a flat spectrum inside
        ``band`` and nothing outside it or in ``exclude``. ``multisine``: every DFT frequency
        of the run inside ``band`` and outside ``exclude`` with equal amplitude and a random
        phase (a periodic signal of the run's length).
    amplitude : float
        Standard deviation of the set-point offset, CV engineering units (for ``prbs`` the
        ± level). The realised ``filtered`` and ``multisine`` signals are scaled to it exactly.
    hold : int or str, optional
        ``prbs``: the hold, whole samples (int) or a duration (``"5min"``); default 1 sample.
    switch_probability : float, optional
        ``prbs``: per-sample probability of a sign change, in (0, 1]; instead of ``hold``.
    band : (low, high), optional
        ``filtered`` / ``multisine``: the band, frequencies (`parse_frequency`); default
        from the lowest frequency of the run to the Nyquist frequency π/Ts.
    exclude : tuple of (low, high)
        Bands left out (``filtered`` / ``multisine`` only): a known process oscillation,
        frequencies the operators forbid.

    Examples
    --------
    >>> from mpmkit.models import wood_berry
    >>> model = wood_berry()
    >>> s = SetpointSignal("prbs", 0.2, hold="3min")
    >>> s.hold_samples(model)
    3
    >>> s.realise(model, 6, np.random.default_rng(0))
    array([0.2, 0.2, 0.2, 0.2, 0.2, 0.2])
    >>> m = SetpointSignal("multisine", 0.1, band=(0.1, 1.0), exclude=((0.3, 0.4),))
    >>> round(float(np.std(m.realise(model, 64, np.random.default_rng(0)))), 6)
    0.1
    """

    family: SignalFamily
    amplitude: float
    hold: int | str | None = None
    switch_probability: float | None = None
    band: tuple[float | str, float | str] | None = None
    exclude: tuple[tuple[float | str, float | str], ...] = ()

    def __post_init__(self) -> None:
        if self.family not in get_args(SignalFamily):
            raise ScenarioError(
                f"signal family {self.family!r} is not one of {', '.join(get_args(SignalFamily))}"
            )
        a = self.amplitude
        if (
            isinstance(a, bool)
            or not isinstance(a, int | float)
            or not (math.isfinite(a) and a >= 0)
        ):
            raise ScenarioError(f"amplitude={a!r} must be a finite number >= 0")
        object.__setattr__(self, "amplitude", float(a))
        object.__setattr__(self, "exclude", tuple(tuple(b) for b in self.exclude))
        if self.family != "prbs" and (
            self.hold is not None or self.switch_probability is not None
        ):
            raise ScenarioError(
                f"hold and switch_probability belong to family 'prbs', not {self.family!r}"
            )
        if self.family in ("white", "prbs") and (self.band is not None or self.exclude):
            raise ScenarioError(
                f"band and exclude belong to families 'filtered' and 'multisine': a {self.family} "
                "signal cannot leave out frequencies"
            )
        if self.hold is not None and self.switch_probability is not None:
            raise ScenarioError("give hold or switch_probability, not both")
        p = self.switch_probability
        if p is not None and (
            isinstance(p, bool) or not isinstance(p, int | float) or not 0 < p <= 1
        ):
            raise ScenarioError(f"switch_probability={p!r} must be in (0, 1]")
        h = self.hold
        if isinstance(h, bool) or (isinstance(h, int) and h < 1):
            raise ScenarioError(f"hold={h!r} must be a whole number of samples >= 1 or a duration")
        if isinstance(h, str):
            parse_duration(h, "s", "hold")
        for b in ((self.band,) if self.band is not None else ()) + self.exclude:
            if len(b) != 2:
                raise ScenarioError(f"band {b!r} must be a pair (low, high)")

    # --- resolved in a model's units -------------------------------------------------------

    def hold_samples(self, model: ProcessModel) -> int:
        """The PRBS hold in samples of ``model``."""
        if self.hold is None:
            return 1
        if isinstance(self.hold, int):
            return self.hold
        d = parse_duration(self.hold, model.time_unit, "hold")
        n = d / model.sample_time
        if abs(n - round(n)) > 1e-6 * max(1.0, n) or round(n) < 1:
            raise ScenarioError(
                f"hold={self.hold!r} is {n:g} samples of {model.sample_time:g} "
                f"{model.time_unit}; it must be a whole number of samples, at least 1"
            )
        return round(n)

    def bands(self, model: ProcessModel) -> tuple[tuple[float, float], list[tuple[float, float]]]:
        """(band, excluded bands) in rad per the model's time unit."""
        nyq = math.pi / model.sample_time
        u = model.time_unit
        if self.band is None:
            band = (0.0, nyq)
        else:
            band = tuple(parse_frequency(f, u, "band") for f in self.band)
        excl = [tuple(parse_frequency(f, u, "exclude") for f in b) for b in self.exclude]
        for lo, hi in [band, *excl]:
            if not lo < hi:
                raise ScenarioError(f"band ({lo:g}, {hi:g}) rad/{u}: low must be below high")
        if band[0] >= nyq:
            raise ScenarioError(
                f"band ({band[0]:g}, {band[1]:g}) rad/{u} lies above the Nyquist frequency "
                f"{nyq:.4g} rad/{u} of the {model.sample_time:g}-{u} sample time: no sampled "
                "signal holds it"
            )
        said = (self.band, model.sample_time, u)
        if band[1] > nyq * (1 + 1e-9) and said not in _ABOVE_NYQUIST:
            _ABOVE_NYQUIST.add(said)  # once per band and sample time, not per use
            warnings.warn(
                f"band ({band[0]:g}, {band[1]:g}) rad/{u} reaches above the Nyquist frequency "
                f"{nyq:.4g} rad/{u}: the signal stops there",
                DataWarning,
                stacklevel=3,
            )
        return band, excl  # type: ignore[return-value]

    def mask(self, model: ProcessModel, n: int) -> np.ndarray:
        """Which DFT frequencies k·2π/(n·Ts), k = 0 … n//2, the signal may use."""
        w = 2 * np.pi * np.arange(n // 2 + 1) / (n * model.sample_time)
        (lo, hi), excl = self.bands(model)
        keep = (w >= lo) & (w <= hi) & (w > 0)
        for a, b in excl:
            keep &= ~((w >= a) & (w <= b))
        if not keep.any():
            raise ScenarioError(
                f"the {self.family} signal's band leaves no frequency of a {n}-sample run"
            )
        return keep

    def realise(self, model: ProcessModel, n: int, rng: np.random.Generator) -> np.ndarray:
        """The offset (n,) around the operating point, CV units."""
        a = self.amplitude
        if self.family == "white":
            return a * rng.standard_normal(n)
        if self.family == "prbs":
            if self.switch_probability is not None:
                flips = rng.random(n) < self.switch_probability
                flips[0] = False
                first = rng.choice([-1.0, 1.0])
                return a * first * np.where(np.cumsum(flips) % 2 == 0, 1.0, -1.0)
            hold = self.hold_samples(model)
            signs = rng.choice([-1.0, 1.0], size=-(-n // hold))
            return a * signs[np.arange(n) // hold]  # n values, however long the hold
        keep = self.mask(model, n)
        if self.family == "filtered":
            spec = np.fft.rfft(rng.standard_normal(n)) * keep
        else:
            spec = keep * np.exp(2j * np.pi * rng.random(keep.size))
        x = np.fft.irfft(spec, n)
        sd = float(np.std(x))
        return a * x / sd if sd > 0 else x

    def to_dict(self) -> dict:
        d: dict = {"family": self.family, "amplitude": self.amplitude}
        for key in ("hold", "switch_probability", "band"):
            if getattr(self, key) is not None:
                v = getattr(self, key)
                d[key] = list(v) if key == "band" else v
        if self.exclude:
            d["exclude"] = [list(b) for b in self.exclude]
        return d


_SIGNAL_KEYS = ("cv", "family", "amplitude", "hold", "switch_probability", "band", "exclude")
_TOP_KEYS = ("name", "description", "signal", "design")


@dataclass(frozen=True)
class ExcitationRecipe:
    """A set-point excitation: per excited CV one `SetpointSignal` or several independent
    components that add (a white part and a slow band, say); other CVs are held.

    ``design`` carries how a designed recipe came about (budgets, hours, prediction),
    JSON-ready; it does not change the signal. The components draw from the run's
    set-point stream in the model's CV order, so a seed reproduces the realisation.

    Examples
    --------
    >>> from mpmkit.models import wood_berry
    >>> model = wood_berry()
    >>> recipe = ExcitationRecipe(
    ...     {"XD": SetpointSignal("prbs", 0.2, hold=2), "XB": SetpointSignal("white", 0.05)}
    ... )
    >>> [(cv, s.family) for cv, _, s in recipe.components()]
    [('XD', 'prbs'), ('XB', 'white')]
    >>> recipe.setpoints(model, 4, np.random.default_rng(0)).shape
    (4, 2)
    """

    signals: dict[str, tuple[SetpointSignal, ...]]
    name: str = "recipe"
    description: str = ""
    design: dict = field(default_factory=dict)

    kind = "recipe"

    def __post_init__(self) -> None:
        parts = {}
        for cv, s in self.signals.items():
            comps = (s,) if isinstance(s, SetpointSignal) else tuple(s)
            if not comps or not all(isinstance(c, SetpointSignal) for c in comps):
                raise ScenarioError(f"excitation {self.name!r}: {cv} needs SetpointSignal(s)")
            parts[cv] = comps
        object.__setattr__(self, "signals", parts)

    def components(self) -> list[tuple[str, int, SetpointSignal]]:
        """(CV, component index, signal) of every component."""
        return [(cv, k, s) for cv, comps in self.signals.items() for k, s in enumerate(comps)]

    def check(self, model: ProcessModel) -> None:
        """Every CV named exists and every signal resolves in the model's units."""
        for cv, _, s in self.components():
            if cv not in model.output_names:
                raise ScenarioError(
                    f"excitation {self.name!r}: {cv!r} is not a CV of model {model.name} "
                    f"({', '.join(model.output_names)})"
                )
            s.hold_samples(model)
            if s.family in ("filtered", "multisine"):
                s.bands(model)

    def offsets(self, model: ProcessModel, n: int, rng: np.random.Generator) -> np.ndarray:
        """Set-point offsets (n, ny) around the operating point, CV units."""
        self.check(model)
        r = np.zeros((n, len(model.outputs)))
        for i, name in enumerate(model.output_names):
            for s in self.signals.get(name, ()):
                r[:, i] += s.realise(model, n, rng)
        return r

    def setpoints(self, model: ProcessModel, n: int, rng: np.random.Generator) -> np.ndarray:
        """Set-points (n, ny) in engineering units."""
        return model.y_op + self.offsets(model, n, rng)

    def to_dict(self, model: ProcessModel | None = None) -> dict:
        d: dict = {
            "kind": "recipe",
            "name": self.name,
            "signals": [{"cv": cv, **s.to_dict()} for cv, _, s in self.components()],
        }
        if self.design:
            d["design"] = self.design
        return d

    def to_toml(self) -> str:
        """The recipe as a TOML file `load_excitation` reads back (numbers to 10 digits).

        Returns
        -------
        str
            The file's text: a header saying what the keys are, then the recipe.

        Examples
        --------
        >>> r = ExcitationRecipe({"JT": SetpointSignal("prbs", 0.001, hold="5min")})
        >>> print(r.to_toml().split("\\n\\n")[-1], end="")
        [[signal]]
        cv = "JT"
        family = "prbs"
        amplitude = 0.001
        hold = "5min"
        """
        comments = [
            "mpmkit excitation recipe: one signal table per excited CV set-point",
            "amplitude: standard deviation of the set-point offset (PRBS: the +/- level),",
            "in the CV's engineering unit; frequencies in rad per time unit (0.5rad/h).",
        ]
        doc: dict = {"name": self.name}
        if self.description:
            doc["description"] = self.description
        doc["signal"] = [{"cv": cv, **s.to_dict()} for cv, _, s in self.components()]
        if self.design:
            comments.append("design: how the design came about (read by people; not used to run)")
            doc["design"] = self.design
        return dump_toml(_ten_digits(doc), comments)

    def schedule(self, model: ProcessModel, n: int, seed: int) -> ExcitationSchedule:
        """The realisation a run with ``seed`` uses (the simulator's set-point stream)."""
        rng = np.random.default_rng(np.random.SeedSequence(seed).spawn(2)[0])
        return ExcitationSchedule(
            self.offsets(model, n, rng),
            model.output_names,
            model.sample_time,
            model.time_unit,
            name=f"{self.name} seed {seed}",
        )


def _ten_digits(v: object) -> object:
    """``v`` as a recipe file holds it: every float to 10 significant digits, any value
    neither number, string, list nor table as its text."""
    if isinstance(v, bool | int | str):
        return v
    if isinstance(v, float):
        return float(f"{v:.10g}")
    if isinstance(v, list | tuple):
        return [_ten_digits(x) for x in v]
    if isinstance(v, dict):
        return {k: _ten_digits(x) for k, x in v.items()}
    return str(v)


#: Bands already said to reach above the Nyquist frequency (`SetpointSignal.bands`).
_ABOVE_NYQUIST: set = set()


def _bands(x) -> tuple:
    """``exclude`` as written: one band [low, high] or a list of them [[low, high], …]; a
    bound is a number (rad per the model's time unit) or a frequency with its unit."""
    if not isinstance(x, list | tuple):
        raise ScenarioError(f"exclude = {x!r}: give [low, high] or [[low, high], …]")
    if len(x) == 2 and all(isinstance(v, int | float | str) for v in x):
        return (tuple(x),)  # one band
    out = []
    for b in x:
        if not (isinstance(b, list | tuple) and len(b) == 2):
            raise ScenarioError(
                f"exclude = {x!r}: each band is a pair [low, high], e.g. "
                '["0.5rad/h", "1rad/h"]; several: [[low, high], [low, high]]'
            )
        out.append(tuple(b))
    return tuple(out)


def load_excitation(spec: str | Path) -> ExcitationRecipe | ExcitationSchedule:
    """An excitation file: a TOML recipe (``*.toml``) or a CSV offset schedule (``*.csv``).

    A recipe has optional ``name`` / ``description``, one ``[[signal]]`` per component
    (several on one CV add; keys: ``cv``, ``family``, ``amplitude``, and per family ``hold`` /
    ``switch_probability`` / ``band`` / ``exclude``; see `SetpointSignal`) and an optional
    ``[design]`` table of provenance. A schedule is a CSV whose first column is
    ``time [UNIT]`` from 0 in steps of the sample time and whose other columns are CV
    set-point offsets (`ExcitationSchedule.write_csv`). Errors name file and line.

    Returns
    -------
    ExcitationRecipe or ExcitationSchedule
        The recipe of a TOML file (named by its ``name``, else the file's stem), or the
        schedule of a CSV file (named by the file's name).

    Examples
    --------
    >>> import tempfile
    >>> from mpmkit.models import wood_berry
    >>> folder = Path(tempfile.mkdtemp())
    >>> recipe = ExcitationRecipe({"XD": SetpointSignal("prbs", 0.2, hold="3min")})
    >>> _ = (folder / "jt.toml").write_text(recipe.to_toml(), encoding="utf-8")
    >>> load_excitation(folder / "jt.toml") == recipe
    True
    >>> _ = recipe.schedule(wood_berry(), 5, seed=1).write_csv(folder / "jt.csv")
    >>> sched = load_excitation(folder / "jt.csv")
    >>> sched.cvs, len(sched), sched.sample_time, sched.time_unit
    (('XD', 'XB'), 5, 1.0, 'min')
    """
    path = Path(spec)
    if path.suffix.lower() == ".csv":
        return _read_schedule(path)
    src = _load_toml(path, {}, "excitation", ScenarioError)
    doc = src.doc
    src.check_top(_TOP_KEYS, ScenarioError, "top-level key")
    tables = doc.get("signal", [])
    if not isinstance(tables, list) or not tables:
        raise ScenarioError(f"{path}: needs at least one [[signal]] table")
    signals: dict[str, list[SetpointSignal]] = {}
    for n, t in enumerate(tables):

        def where(key: str) -> str:
            return f"{path}:{src.line('signal', n, key) or '?'}"  # noqa: B023

        for key in t:
            if key not in _SIGNAL_KEYS:
                raise ScenarioError(
                    f"{where(key)}: unknown key {key!r} in signal {n + 1} "
                    f"(allowed: {', '.join(_SIGNAL_KEYS)})"
                )
        for key in ("cv", "family", "amplitude"):
            if key not in t:
                raise ScenarioError(f"{path}: signal {n + 1} needs {key}")
        cv = t["cv"]
        if not isinstance(cv, str):
            raise ScenarioError(f"{where('cv')}: cv = {cv!r} must be a CV name")
        try:
            sig = SetpointSignal(
                family=t["family"],
                amplitude=t["amplitude"],
                hold=t.get("hold"),
                switch_probability=t.get("switch_probability"),
                band=tuple(t["band"]) if "band" in t else None,
                exclude=_bands(t.get("exclude", ())),
            )
        except (ScenarioError, TypeError) as exc:
            raise ScenarioError(f"{where('family')}: signal {n + 1} ({cv}): {exc}") from None
        signals.setdefault(cv, []).append(sig)
    design = doc.get("design", {})
    return ExcitationRecipe(
        signals,
        str(doc.get("name", path.stem)),
        str(doc.get("description", "")),
        design if isinstance(design, dict) else {},
    )
