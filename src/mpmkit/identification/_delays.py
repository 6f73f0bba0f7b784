"""The analysers' dead times as typed on the command line (``CV=TIME``)."""

from __future__ import annotations

import re

from mpmkit.errors import SettingsError
from mpmkit.models import parse_duration

__all__ = ["parse_measurement_delays"]


def parse_measurement_delays(items: list[str], model) -> dict[str, float]:
    """``CV=TIME[,CV=TIME…]`` arguments as delays in the model's time unit (0 allowed).

    Returns
    -------
    dict of str to float
        CV → analyser dead time.

    Examples
    --------
    >>> from types import SimpleNamespace as NS
    >>> parse_measurement_delays(["PSE=1min,JT=0"], NS(time_unit="h"))
    {'PSE': 0.016666666666666666, 'JT': 0.0}
    """
    out: dict[str, float] = {}
    for item in (x for arg in items for x in arg.split(",")):
        cv, sep, text = item.strip().partition("=")
        if not sep or not cv:
            raise SettingsError(f"--measurement-delay {item!r}: give CV=TIME, e.g. PSE=1min")
        if cv in out:
            raise SettingsError(f"--measurement-delay: {cv} given twice")
        if re.fullmatch(r"\s*0*\.?0*\s*[a-z]*\s*", text) and re.search(r"0", text):
            out[cv] = 0.0  # none (a duration must otherwise be positive)
        else:
            out[cv] = parse_duration(text, model.time_unit, f"measurement delay {cv}")
    return out
