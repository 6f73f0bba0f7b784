"""Units of time: the one table, and durations written with a unit (``24h``, ``1440min``)."""

from __future__ import annotations

import math
import re

from mpmkit.errors import SettingsError

__all__ = ["TIME_UNITS", "convert_time", "duration_text", "parse_duration"]

#: Seconds per time unit.
TIME_UNITS = {"s": 1.0, "min": 60.0, "h": 3600.0, "d": 86400.0}

_DURATION = re.compile(r"^\s*([-+]?[0-9]*\.?[0-9]+(?:[eE][-+]?[0-9]+)?)\s*([a-z]*)\s*$")


def convert_time(value: float, unit: str, to: str) -> float:
    """``value`` in ``unit`` expressed in ``to`` (both keys of `TIME_UNITS`).

    Returns
    -------
    float
        ``value`` in the unit ``to``.

    Examples
    --------
    >>> convert_time(90, "min", "h")
    1.5
    """
    for u in (unit, to):
        if u not in TIME_UNITS:
            raise SettingsError(f"unknown time unit {u!r} (use {', '.join(TIME_UNITS)})")
    if unit == to:
        return float(value)
    return value * TIME_UNITS[unit] / TIME_UNITS[to]


def parse_duration(text: str | float, unit: str, name: str = "duration") -> float:
    """A duration in time unit ``unit``: a plain number is already in ``unit``; a number
    with a unit of `TIME_UNITS` (``24h``, ``1440min``, ``2d``, ``90s``) is converted.

    Returns
    -------
    float
        The duration in ``unit``.

    Examples
    --------
    >>> parse_duration("24h", "min"), parse_duration(2, "h")
    (1440.0, 2.0)
    """
    if isinstance(text, int | float):
        value, given = float(text), unit
    else:
        m = _DURATION.match(text)
        if m is None or (m.group(2) and m.group(2) not in TIME_UNITS):
            raise SettingsError(
                f"{name}={text!r} is not a number with an optional unit "
                f"({', '.join(TIME_UNITS)}), e.g. 24h",
                parameter=name,
            )
        value, given = float(m.group(1)), m.group(2) or unit
    if not (math.isfinite(value) and value > 0):
        raise SettingsError(f"{name}={text!r} must be a positive duration", parameter=name)
    return convert_time(value, given, unit)


def duration_text(value: float, unit: str) -> str:
    """A duration in a readable unit: 0.00278 h → ``10 s``, 140 h → ``5.83 d``, 9000 h →
    ``1.03 years``; beyond 10,000 years, ``more than 10,000 years``.

    Returns
    -------
    str
        The value to 3 significant digits in the largest unit (s, min, h, d, years) it
        reaches; a unit not in `TIME_UNITS` or a value not finite is left in ``unit``.

    Examples
    --------
    >>> duration_text(10 / 3600, "h"), duration_text(140.0, "h"), duration_text(9000.0, "h")
    ('10 s', '5.83 d', '1.03 years')
    >>> duration_text(1e9, "h"), duration_text(90.0, "min")
    ('more than 10,000 years', '1.5 h')
    """
    if unit not in TIME_UNITS or not math.isfinite(value):
        return f"{value:.3g} {unit}"
    sec = value * TIME_UNITS[unit]
    year = 365.25 * TIME_UNITS["d"]
    if abs(sec) >= 1e4 * year:
        return "more than 10,000 years"
    if abs(sec) >= 100 * year:
        return f"{sec / year:,.0f} years"
    if abs(sec) >= year:
        return f"{sec / year:.3g} years"
    for name in ("d", "h", "min", "s"):
        if abs(sec) >= TIME_UNITS[name] or name == "s":
            return f"{sec / TIME_UNITS[name]:.3g} {name}"
    return f"{value:.3g} {unit}"  # pragma: no cover
