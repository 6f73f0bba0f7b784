"""The inputs of a run built from what a user types, checked before the run starts.

`ExcitationOptions` holds the options of a set-point profile as text and numbers (the
command line's); `build_excitation` turns them into an `Excitation`, an
`ExcitationRecipe` or an `ExcitationSchedule` checked against the model, so a bad CV or
hold fails before the simulation. `parse_sigmas` reads ``NAME=VALUE[,NAME=VALUE…]``;
`run_lines` says what a run did.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from mpmkit.data import Record
from mpmkit.errors import ScenarioError, SettingsError
from mpmkit.models import TIME_UNITS, ProcessModel
from mpmkit.simulation._excitation import Excitation
from mpmkit.simulation._signals import ExcitationRecipe, ExcitationSchedule, load_excitation

__all__ = [
    "BUILT_IN_EXCITATIONS",
    "ExcitationOptions",
    "build_excitation",
    "excitation_from_text",
    "parse_bands",
    "parse_sigmas",
    "run_lines",
    "short_run_notes",
]

#: The set-point profiles built in; anything else is an excitation file.
BUILT_IN_EXCITATIONS = ("dither", "step", "prbs")
_FILE_SUFFIXES = (".toml", ".csv")


def parse_sigmas(text: str, name: str) -> dict[str, float]:
    """``NAME=VALUE[,NAME=VALUE…]`` as a dict; errors name ``name`` (e.g. ``--noise``).

    Returns
    -------
    dict of str to float
        Each name's value, in the order given.

    Examples
    --------
    >>> parse_sigmas("PSE=0.001,JT=0.002", "--noise")
    {'PSE': 0.001, 'JT': 0.002}
    """
    out: dict[str, float] = {}
    for part in filter(None, text.split(",")):
        key, sep, value = part.partition("=")
        try:
            if not sep:
                raise ValueError
            number = float(value)
        except ValueError:
            raise ScenarioError(f"{name} {text!r}: expected NAME=VALUE[,NAME=VALUE…]") from None
        if key.strip() in out:
            raise ScenarioError(
                f"{name} {text!r}: {key.strip()} is given twice "
                f"({out[key.strip()]:g} and {number:g}); give it once"
            )
        out[key.strip()] = number
    return out


@dataclass(frozen=True)
class ExcitationOptions:
    """A set-point profile as typed: its kind or file and the options of each kind.

    Parameters
    ----------
    kind : str
        ``dither``, ``step``, ``prbs``, or an excitation file (``.toml`` recipe or ``.csv``
        of set-point offsets).
    dither : str
        Dither or PRBS σ per CV, ``NAME=VALUE[,…]`` (empty: the model's default).
    prbs_hold : str, optional
        The PRBS hold, a duration (``prbs`` only).
    step_cv, step_to :
        The stepped CV and its new set-point (``step`` only).

    Examples
    --------
    >>> ExcitationOptions("prbs", prbs_hold="30min").kind
    'prbs'
    """

    kind: str = "dither"
    dither: str = ""
    prbs_hold: str | None = None
    step_cv: str | None = None
    step_to: float | None = None


def build_excitation(
    options: ExcitationOptions, model: ProcessModel, noise: dict[str, float] | None = None
) -> Excitation | ExcitationRecipe | ExcitationSchedule:
    """The set-point profile ``options`` describe, checked against ``model``; a dither or
    PRBS resolved above the measurement ``noise`` (`Excitation.resolved`).

    Returns
    -------
    Excitation, ExcitationRecipe or ExcitationSchedule
        The profile, ready for `simulate`.

    Examples
    --------
    >>> from mpmkit.models import Element, ProcessModel, TransferMatrix, Variable
    >>> m = ProcessModel("m", (Variable("U", "", 0.0, -10.0, 10.0),),
    ...                  (Variable("Y", "", 0.0, -1.0, 1.0),),
    ...                  TransferMatrix([[Element(1.0, 1.0)]]), "h", 0.1)
    >>> build_excitation(ExcitationOptions("step"), m).kind
    'step'
    """
    if options.prbs_hold is not None and options.kind != "prbs":
        raise SettingsError("--prbs-hold applies to --excitation prbs only")
    if options.kind not in BUILT_IN_EXCITATIONS:
        if options.dither:
            raise SettingsError("--dither applies to --excitation dither or prbs only")
        if not options.kind.lower().endswith(_FILE_SUFFIXES):
            raise ScenarioError(
                f"--excitation {options.kind!r}: use dither, step, prbs, or an excitation "
                "file (.toml recipe or .csv of set-point offsets)"
            )
        excitation = load_excitation(options.kind)
        excitation.check(model)
        return excitation
    if options.kind == "step":
        step = Excitation.step(cv=options.step_cv, to=options.step_to)
        step.step_target(model)  # a bad CV fails before the run
        return step.resolved(model, noise)
    sigma = parse_sigmas(options.dither, "--dither") if options.dither else None
    hold = {} if options.prbs_hold is None else {"prbs_hold": options.prbs_hold}
    built = Excitation(kind=options.kind, sigma=sigma, **hold)  # type: ignore[arg-type]
    built.hold_samples(model)  # a bad hold fails before the run
    return built.resolved(model, noise)


def excitation_from_text(
    text: str, model: ProcessModel
) -> Excitation | ExcitationRecipe | ExcitationSchedule:
    """A set-point profile by name (its defaults) or excitation file, as `simulate`
    reads a string: files are checked against ``model``.

    Returns
    -------
    Excitation, ExcitationRecipe or ExcitationSchedule
        The profile (a built-in one not yet resolved against the noise).

    Examples
    --------
    >>> from mpmkit.models import Element, ProcessModel, TransferMatrix, Variable
    >>> m = ProcessModel("m", (Variable("U", "", 0.0, -10.0, 10.0),),
    ...                  (Variable("Y", "", 0.0, -1.0, 1.0),),
    ...                  TransferMatrix([[Element(1.0, 1.0)]]), "h", 0.1)
    >>> excitation_from_text("prbs", m).kind
    'prbs'
    """
    if text.lower().endswith(_FILE_SUFFIXES):
        excitation = load_excitation(text)
        excitation.check(model)
        return excitation
    return Excitation(kind=text) if text != "step" else Excitation.step()  # type: ignore[arg-type]


def run_lines(record: Record, scenario: str, excitation) -> list[str]:
    """What a simulated run did, for a terminal: its length, scenario, excitation, seed and
    speed; the set-point profile and the noise in words and units; the record's summary;
    a soft-limit note.

    Returns
    -------
    list of str
        The lines, in the order a user reads them.

    Examples
    --------
    >>> from mpmkit.simulation import simulate
    >>> from mpmkit.models import Element, ProcessModel, TransferMatrix, Variable
    >>> m = ProcessModel("m", (Variable("U", "", 0.0, -10.0, 10.0),),
    ...                  (Variable("Y", "", 0.0, -10.0, 10.0),),
    ...                  TransferMatrix([[Element(1.0, 1.0)]]), "h", 0.1)
    >>> rec = simulate(m, duration=2.0)
    >>> run_lines(rec, "none", Excitation(sigma={"Y": 0.01}))[1]
    'dither σ per CV set-point: Y=0.01'
    """
    meta, model = record.meta, record.model
    wall, plant = meta["wall_seconds"], meta.get("plant")
    rate = f"{record.n_samples / wall:,.0f} steps/s" if wall > 0 else "too short to time"
    secs = model.sample_time * TIME_UNITS.get(model.time_unit, float("nan"))
    lines = [
        f"simulated {meta['duration']:g} {model.time_unit} ({record.n_samples} samples of "
        f"{secs:g} s){' on the ' + plant if plant else ''}, scenario {scenario}, "
        f"excitation {excitation.kind}, seed {meta['seed']}: {wall:.2f} s, {rate}",
        _excitation_line(excitation, model),
        _noise_line(meta["noise"], model),
        record.summary().as_text(),
    ]
    if meta["soft_limit_steps"]:
        lines.append(f"note: a CV limit was violated (softly) at {meta['soft_limit_steps']} steps")
    return lines


def _noise_line(noise: dict | None, model: ProcessModel) -> str:
    """The measurement noise the run added, and the CVs it left clean (a partial --noise)."""
    if not noise:
        return "measurement noise: none (--noise CV=σ,… adds white noise to the CVs)"
    given = [
        f"{v.name}={noise[v.name]:g} {v.unit}".rstrip() for v in model.outputs if v.name in noise
    ]
    clean = [v.name for v in model.outputs if v.name not in noise]
    tail = f"; none on {', '.join(clean)} (not in --noise)" if clean else ""
    return f"measurement noise σ: {', '.join(given)}{tail}"


def _excitation_line(excitation, model: ProcessModel) -> str:
    """What the set-points did, in words and units."""
    if not isinstance(excitation, Excitation):
        return f"excitation file {excitation.name}: set-point offsets on " + ", ".join(
            getattr(excitation, "cvs", None) or list(excitation.signals)
        )
    if excitation.kind == "step":
        cv, to = excitation.step_target(model)
        var = model.outputs[model.output_index(cv)]
        return (
            f"step: set-point of {cv} from {var.op:g} to {to:g} {var.unit} at "
            f"{excitation.step_at:g} {model.time_unit} (choose with --step-cv/--step-to)"
        )
    units = {v.name: v.unit for v in model.outputs}
    parts = ", ".join(
        f"{k}={v:g} {units[k]}".rstrip() for k, v in excitation.sigmas(model).items()
    )
    return f"{excitation.kind} σ per CV set-point: {parts}"


def parse_bands(items: list[str]) -> tuple[tuple[str, str], ...]:
    """``--exclude LOW-HIGH[unit]`` bands as (low, high) strings with their unit.

    Returns
    -------
    tuple of (str, str)
        The bands, as `mpmkit.simulation.parse_frequency` reads them.

    Examples
    --------
    >>> parse_bands(["0.5-1.0rad/h"])
    (('0.5rad/h', '1.0rad/h'),)
    """
    out = []
    for item in items:
        m = re.match(
            r"^\s*([0-9.]+(?:[eE][-+]?[0-9]+)?)\s*-\s*([0-9.]+(?:[eE][-+]?[0-9]+)?)\s*"
            r"(rad/[a-z]+)?\s*$",
            item,
        )
        if m is None:
            raise SettingsError(f"--exclude {item!r}: expected LOW-HIGH with a unit, 0.5-1.0rad/h")
        unit = m.group(3) or ""
        out.append((m.group(1) + unit, m.group(2) + unit))
    return tuple(out)


def short_run_notes(duration: str | None, n: int, model: ProcessModel) -> list[str]:
    """A warning for a run of a few samples from a unitless ``duration`` (24 on a model in
    seconds is 24 s): a diagnosis would then refuse it as too little data.

    Returns
    -------
    list of str
        One line, or none.

    Examples
    --------
    >>> from types import SimpleNamespace as NS
    >>> short_run_notes("24", 2400, NS(time_unit="s"))
    []
    """
    try:
        plain = duration is not None and float(duration) > 0
    except ValueError:
        plain = False
    if not (plain and n < 100):
        return []
    return [
        f"--duration {duration} is in the model's time unit ({model.time_unit}): "
        f"{n} samples; give a unit (e.g. --duration {duration}h) for a longer run"
    ]
