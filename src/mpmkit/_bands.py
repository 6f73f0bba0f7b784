"""Tolerance bands a user sets per channel: a model file's ``[[tolerance]]`` tables and
``mpmkit diagnose --band``, merged into the verdicts' `Tolerances`.

A band names a channel and any of ``gain`` (static-gain ratio, [low, high]),
``time_constant`` (time-constant ratio, [low, high]), ``delay`` (θ_p − θ_m in samples,
[low, high]) and ``plant_pole`` (an integrating channel's largest plant pole that is
``none``, 1/time unit). What it names replaces the channel's band, control-relevant or
strict; what it leaves out keeps it.
"""

from __future__ import annotations

import math
from dataclasses import replace

from mpmkit._tolerances import ChannelBands, Tolerances
from mpmkit.errors import SettingsError

__all__ = ["BAND_KEYS", "apply_bands", "bands_of", "check_band", "parse_band"]

BAND_KEYS = ("gain", "time_constant", "delay", "plant_pole")


def check_band(where: str, key: str, value) -> tuple[float, float] | float:
    """One band's value checked: a [low, high] pair (``plant_pole``: one number > 0)."""
    if key not in BAND_KEYS:
        raise SettingsError(f"{where}: unknown band {key!r} (allowed: {', '.join(BAND_KEYS)})")
    if key == "plant_pole":
        ok = isinstance(value, int | float) and not isinstance(value, bool)
        if not (ok and math.isfinite(value) and value > 0):
            raise SettingsError(f"{where}: plant_pole = {value!r} must be a number > 0")
        return float(value)
    pair = list(value) if isinstance(value, list | tuple) else None
    if (
        pair is None
        or len(pair) != 2
        or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in pair)
        or not pair[0] < pair[1]
    ):
        raise SettingsError(f"{where}: {key} = {value!r} must be [low, high] with low < high")
    centre = 0.0 if key == "delay" else 1.0
    if not pair[0] <= centre <= pair[1]:
        raise SettingsError(
            f"{where}: {key} = {value!r} must contain {centre:g} (no mismatch lies within it)"
        )
    return (float(pair[0]), float(pair[1]))


def parse_band(text: str) -> tuple[tuple[str, str], dict]:
    """``OUT/IN:gain=0.8..1.3,delay=-1..2`` as ((OUT, IN), {key: band}).

    Examples
    --------
    >>> parse_band("PSE/CFF:gain=0.8..1.3,plant_pole=0.01")
    (('PSE', 'CFF'), {'gain': (0.8, 1.3), 'plant_pole': 0.01})
    """
    where = f"--band {text!r}"
    chan, sep, rest = text.partition(":")
    out, slash, inp = chan.partition("/")
    if not (sep and slash and out and inp and rest):
        raise SettingsError(f"{where}: expected OUT/IN:KEY=LOW..HIGH[,KEY=…]")
    bands = {}
    for part in rest.split(","):
        key, eq, value = part.partition("=")
        key = key.strip()
        try:
            if not eq:
                raise ValueError
            if key == "plant_pole":
                v = float(value)
            else:
                lo, dots, hi = value.partition("..")
                if not dots:
                    raise ValueError
                v = (float(lo), float(hi))
        except ValueError:
            raise SettingsError(f"{where}: {part!r} is not KEY=LOW..HIGH") from None
        bands[key] = check_band(where, key, v)
    return (out.strip(), inp.strip()), bands


def bands_of(spec=None, texts=()) -> dict:
    """The user's bands: a model file's ``[[tolerance]]`` tables (`ModelSpec.tolerances`,
    checked here, errors naming the file and line), then the ``--band`` texts, which
    replace what they name."""
    out: dict = {}
    for chan, given in (getattr(spec, "tolerances", None) or {}).items():
        where = spec.tolerance_where.get(chan, f"[[tolerance]] {chan[0]}/{chan[1]}")
        out[chan] = {k: check_band(where, k, v) for k, v in given.items()}
    for text in texts:
        chan, given = parse_band(text)
        out[chan] = {**out.get(chan, {}), **given}
    return out


def apply_bands(tol: Tolerances, bands: dict, model) -> Tolerances:
    """``tol`` with the user's ``bands`` ((OUT, IN) → {key: band}) replacing what they name
    of each channel's band; a channel the model does not have is refused by name."""
    if not bands:
        return tol
    known = {(o.name, i.name) for o in model.outputs for i in model.inputs}
    have = {(o, i): b for o, i, b in tol.bands}
    for (out, inp), given in bands.items():
        if (out, inp) not in known:
            raise SettingsError(
                f"tolerance band for {out}/{inp}: model {model.name} has no such channel",
                parameter="band",
            )
        c = tol.for_channel(out, inp)
        base = have.get(
            (out, inp),
            ChannelBands(c.gain_edges, c.time_constant_edges, _samples(c), c.pole_band),
        )
        have[out, inp] = ChannelBands(
            given.get("gain", base.gain),
            given.get("time_constant", base.time_constant),
            given.get("delay", base.delay_samples),
            given.get("plant_pole", base.pole),
        )
    return replace(tol, bands=tuple((o, i, b) for (o, i), b in have.items()))


def _samples(tol: Tolerances) -> tuple[float, float]:
    return tol.delay_band or (-tol.delay_samples, tol.delay_samples)
