"""A column in another unit: the evidence of the record-level gate `unit_gain`."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from mpmkit.data import Record
from mpmkit.detection._gates import RECORD_GATES, Evidence, apply_gates
from mpmkit.detection._result import PMRResult
from mpmkit.limits import FAR_FROM_OP
from mpmkit.models import ProcessModel

__all__ = ["UNIT_FACTOR", "UNIT_MATCH"]


# -- a column in another unit --------------------------------------------------------------
#: A variable whose data sit this many times (or this share) of its model operating point,
#: and `FAR_FROM_OP` of its range from it, may be in another unit (kg/s for t/h: 3.6;
#: mmH₂O for Pa: 9.8; lb/h for kg/h: 2.2) or far from where the model holds.
UNIT_FACTOR = 1.8


#: A gain ratio within this factor of the levels' (or its interval holding it) matches it.
UNIT_MATCH = 1.15


def _level_factors(record: Record) -> dict[str, tuple[float, bool]]:
    """Per variable whose operating point is away from 0 (≥ 5 % of its range) and whose
    data sit `UNIT_FACTOR` or more from it (same sign) and `FAR_FROM_OP` of its range away:
    (median over operating point, whether the median lies outside the limits)."""
    model = record.model
    out = {}
    for v, x in (*zip(model.inputs, record.u.T, strict=True),
                 *zip(model.outputs, record.y.T, strict=True)):  # fmt: skip
        if not abs(v.op) >= 0.05 * v.range or x.size == 0:
            continue
        med = float(np.median(x))
        r = med / v.op
        far = abs(med - v.op) >= FAR_FROM_OP * v.range
        if r > 0 and abs(math.log(r)) >= math.log(UNIT_FACTOR) and far:
            out[v.name] = (r, not v.low <= med <= v.high)
    return out


def _unit_notes(model: ProcessModel, factors: dict, matched: dict, unit: set) -> list[str]:
    """Per variable at a factor of its operating point: where its data sit, and whether
    its gain directions were withheld (``unit``) or kept."""
    variables = {v.name: v for v in (*model.inputs, *model.outputs)}
    notes = []
    for name, (r, outside) in factors.items():
        v, chans = variables[name], matched[name]
        where = (
            f"{name}'s data sit at {r:.3g}× its operating point {v.op:g} {v.unit} (median "
            f"{r * v.op:.4g}{', outside its limits' if outside else ''})"
        )
        if name not in unit:
            notes.append(
                f"{where}: no channel's gain ratio matches that factor, so the verdicts are "
                "kept; is the model linearised where the plant runs?"
            )
            continue
        why = (
            f", and the gain ratio{'s' if len(chans) > 1 else ''} of {', '.join(chans)} "
            f"match{'' if len(chans) > 1 else 'es'} that factor"
            if chans
            else ""
        )
        notes.append(
            f"{where}{why}: {name} is most likely recorded in another unit than {v.unit} "
            "(kg/s against t/h is 1/3.6, mmH₂O against Pa 1/9.8); convert the column, or "
            f"correct the model's operating point, and diagnose again. The gain directions "
            f"of {name}'s channels are withheld"
        )
    return notes


def _matched(model: ProcessModel, fits: list, factors: dict, expected) -> dict[str, list[str]]:
    """Per variable at a factor of its operating point, the channels whose gain ratio,
    clear of 1, holds the factor the levels imply (``expected(i, j)``) or lies near it."""
    matched: dict[str, list[str]] = {n: [] for n in factors}
    for i, j, _ in model.G:
        f = fits[i][j]
        names = [n for n in (model.outputs[i].name, model.inputs[j].name) if n in factors]
        if f is None or not names or not math.isfinite(f.gain.estimate):
            continue
        want, (lo, hi), g = expected(i, j), f.gain.ci, f.gain.estimate
        clear = not lo <= 1.0 <= hi
        if (clear and lo <= want <= hi) or (
            g > 0 and abs(math.log(g / want)) < math.log(UNIT_MATCH)
        ):
            for n in names:
                matched[n].append(f"{model.outputs[i].name}/{model.inputs[j].name}")
    return matched


def hold_unit_gains(result: PMRResult, record: Record) -> PMRResult:
    """Withhold the gain directions of a variable that looks recorded in another unit.

    A flow logged in kg/s against a model in t/h sits at 1/3.6 of its operating point, and
    its channels fit gain ratios 3.6 times the plant's. A variable whose data sit at a
    factor of its operating point (`_level_factors`) looks recorded in another unit when
    its median lies outside its limits, or when a channel's gain ratio, clear of 1,
    matches the factor its CV's and MV's levels imply: the gain directions of its channels
    are then withheld (a unit scales only the gain), with a note naming it.

    Returns
    -------
    PMRResult
        ``result``, the gains of such channels withheld by the gate `unit_gain` and a
        note per such variable added to its warnings.

    Examples
    --------
    >>> import mpmkit
    >>> record = mpmkit.simulate(mpmkit.models.wood_berry(), hours=8, seed=0)
    >>> result = mpmkit.detection.estimate_pmr(record)
    >>> hold_unit_gains(result, record) is result  # every column near its operating point
    True
    """
    factors = _level_factors(record)
    if not factors:
        return result
    model = result.model
    fits = [list(r) for r in result.fits]

    ratio = {n: r for n, (r, _) in factors.items()}

    def expected(i: int, j: int) -> float:
        return ratio.get(model.outputs[i].name, 1.0) / ratio.get(model.inputs[j].name, 1.0)

    matched = _matched(model, fits, factors, expected)
    unit = {n for n, (_, outside) in factors.items() if outside or matched[n]}
    for i, j, _ in model.G:
        f = fits[i][j]
        names = [n for n in (model.outputs[i].name, model.inputs[j].name) if n in unit]
        if f is None or not names:
            continue
        why = (
            f"{' and '.join(names)} look{'s' if len(names) == 1 else ''} recorded in another "
            f"unit (ratio {f.gain.estimate:.3g}; the levels' factor {expected(i, j):.3g})"
        )
        tol = result.settings.tolerances.for_channel(model.outputs[i].name, model.inputs[j].name)
        ev = Evidence(model.G[i, j], tol, model.sample_time, unit=why)
        fits[i][j] = apply_gates(f, ev, RECORD_GATES)
    notes = list(result.warnings) + _unit_notes(model, factors, matched, unit)
    return replace(result, fits=tuple(tuple(r) for r in fits), warnings=tuple(notes))
