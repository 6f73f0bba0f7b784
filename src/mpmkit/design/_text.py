"""Text tables of a prediction: per channel the paper dither beside another excitation."""

from __future__ import annotations

import math

from mpmkit.design._predict import Prediction
from mpmkit.models import ProcessModel

__all__ = ["comparison_text"]

_PARTS = (("gain", "gain ratio"), ("dynamics", "τ ratio / pole"), ("delay", "Δθ"))


def _hours(h: float) -> str:
    if h == 0:
        return "—"
    if not math.isfinite(h):
        return "never"
    if h < 1:
        return f"{60 * h:.0f} min"
    return f"{h:,.0f} h" if h >= 10 else f"{h:.1f} h"


def _half(value: float, part: str, ts: float, unit: str, pole: bool = False) -> str:
    if not math.isfinite(value):
        return "not estimable"
    if part == "delay":
        return f"±{value / ts:.2f} smp"
    if pole:  # an integrating channel's plant pole, near 0: significant figures, its unit
        return f"±{value:.2g}/{unit}"
    return f"±{value:.3f}"


def comparison_text(
    model: ProcessModel, paper: Prediction, other: Prediction, unreachable: dict | None = None
) -> str:
    """Predicted 95 % half-widths and hours to decide per channel parameter, the paper
    dither beside ``other``; the excitations' costs; the hours for 90 % of the verdicts.

    Returns
    -------
    str
        The table ``mpmkit design`` prints.

    Examples
    --------
    >>> from mpmkit.design import ClosedLoopInformation, paper_dither
    >>> from mpmkit.models import wood_berry
    >>> model = wood_berry()
    >>> cli = ClosedLoopInformation(model, noise={"XD": 0.03, "XB": 0.015}, duration=240.0)
    >>> p = cli.predict(paper_dither(model), hours=24.0)
    >>> print(comparison_text(model, p, p).splitlines()[0])
    Predicted after 24 h (Cramér–Rao bound of the time-domain fit; delays in samples of 1 min):
    """
    ts, unit = model.sample_time, model.time_unit
    hp, ho = paper.half_widths(), other.half_widths()
    head = (
        f"{'channel':<11}{'parameter':<16}{'truth':<9}{'paper ±95%':>14}{'hours':>10}"
        f"{'design ±95%':>15}{'hours':>10}"
    )
    lines = [
        f"Predicted after {other.hours:g} h (Cramér–Rao bound of the time-domain fit; delays "
        f"in samples of {ts * 3600 if unit == 'h' else ts:g} {'s' if unit == 'h' else unit}):",
        head,
        "-" * len(head),
    ]
    for b in other.bounds:
        t = other.truth[(b.output, b.input)]
        for part, label in _PARTS:
            key = (b.output, b.input, part)
            word = "invisible" if t[part] is None else t[part]
            pole = b.integrating and part == "dynamics"
            if pole:
                label = "pole α_p"
            lines.append(
                f"{b.output + '/' + b.input:<11}{label:<16}{word:<9}"
                f"{_half(hp[key], part, ts, unit, pole):>14}{_hours(paper.needed[key]):>10}"
                f"{_half(ho[key], part, ts, unit, pole):>15}{_hours(other.needed[key]):>10}"
            )
    lines += [
        "",
        f"Decidable after {other.hours:g} h: paper dither {paper.decidable} of {paper.total}, "
        f"design {other.decidable} of {other.total}.",
        f"Hours until 90 % of the verdicts are decidable: paper dither "
        f"{_hours(paper.hours_to_share(0.9))}, design {_hours(other.hours_to_share(0.9))}.",
        "",
        "Cost of the excitation (its own effect, noise-free closed loop):",
    ]
    lines += _cost_lines(model, paper, other)
    if unreachable:
        lines += [
            "",
            f"Not decidable in {other.hours:g} h by any searched signal within the budgets:",
        ]
        for (o, i, part), (half, gap, need, why) in sorted(unreachable.items()):
            lines.append(
                f"  {o}/{i} {part}: best {_half(half, part, ts, unit)} against a gap of "
                f"{_half(gap, part, ts, unit).lstrip('±')} ({why}); needs {_hours(need)}"
            )
    for n in other.notes:
        lines.append(f"note: {n}")
    return "\n".join(lines)


def _cost_lines(model: ProcessModel, paper: Prediction, other: Prediction) -> list[str]:
    """The cost table: per variable, each figure for the paper dither and ``other``."""
    cost_head = f"{'variable':<10}{'figure':<24}{'paper':>12}{'design':>12}{'ratio':>8}"
    lines = [cost_head, "-" * len(cost_head)]
    units = {v.name: v.unit for v in (*model.outputs, *model.inputs)}
    rows = (
        ("cv_std", "CV std", model.outputs, ""),
        ("move_std", "move std [per sample]", model.inputs, ""),
        ("travel", "travel [per h]", model.inputs, ""),
        ("reversals", "reversals [per h]", model.inputs, "count"),
    )
    for key, label, variables, fixed in rows:
        a, b = getattr(paper.cost, key), getattr(other.cost, key)
        for v in variables:
            u = fixed or units[v.name]
            r = b[v.name] / a[v.name] if a[v.name] > 0 else math.inf
            lines.append(
                f"{v.name:<10}{label + ' [' + u + ']' if not fixed else label:<24}"
                f"{a[v.name]:>12.4g}{b[v.name]:>12.4g}{r:>8.2f}"
            )
    return lines
