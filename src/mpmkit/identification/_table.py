"""The identified model as a table (each element with its 95 % intervals, each row's fit),
and the analysers' dead times as typed (``CV=TIME``)."""

from __future__ import annotations

import re

from mpmkit.detection import Summary
from mpmkit.errors import SettingsError
from mpmkit.models import parse_duration

__all__ = ["identification_summary", "parse_measurement_delays"]


def identification_summary(idn) -> Summary:
    """The elements of an `Identification` with their 95 % intervals, and each row's fit
    (residual σ, R², Ljung–Box p) as notes.

    Returns
    -------
    Summary
        The table; ``as_text()`` prints it.

    Examples
    --------
    >>> from types import SimpleNamespace as NS
    >>> from mpmkit.models import Element
    >>> c = NS(element=Element(2.0, 0.5, 0.1), output="Y", input="U", form="gain",
    ...        theta_interval=(0.05, 0.15), gain_interval=(1.9, 2.1))
    >>> row = {"output": "Y", "residual_sigma": 0.01, "unit": "m", "r_squared": 0.99,
    ...        "ljung_box_p": 0.4}
    >>> s = identification_summary(NS(model=NS(time_unit="h"), channels=[c], rows=[row]))
    >>> s.rows[0][:3]
    ('Y/U', 'gain', '4')
    """
    u = idn.model.time_unit
    header = (
        "channel", "form", "K or k", "95 % interval", f"τ [{u}]", f"θ [{u}]",
        f"95 % interval of θ [{u}]",
    )  # fmt: skip
    rows = []
    for c in idn.channels:
        e = c.element
        K = e.k if e.alpha == 0 else e.static_gain
        lo, hi = c.theta_interval
        k_lo, k_hi = c.gain_interval
        rows.append(
            (
                f"{c.output}/{c.input}",
                c.form,
                f"{K:.4g}",
                f"[{k_lo:.4g}, {k_hi:.4g}]",
                "-" if e.alpha == 0 else f"{e.time_constant:.4g}",
                f"{e.theta:.4f}",
                f"[{lo:.4f}, {hi:.4f}]",
            )
        )
    notes = tuple(
        f"row {r['output']}: residual σ {r['residual_sigma']:.3g} {r['unit']}, "
        f"R² {r['r_squared']:.4f}, Ljung–Box p {r['ljung_box_p']:.2g}"
        for r in idn.rows
    )
    return Summary("Identified model (95 % intervals)", header, tuple(rows), notes)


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
