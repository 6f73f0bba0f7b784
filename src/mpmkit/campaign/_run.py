"""One campaign case: simulate, diagnose by both methods, and flatten into table rows."""

from __future__ import annotations

import json
import math
import time
import traceback
import warnings

from mpmkit.campaign._draw import CaseSpec, truth_of
from mpmkit.detection import PMRSettings, Tolerances, estimate_pmr, partial_correlation
from mpmkit.models import mill
from mpmkit.simulation import Excitation, closed_loop_null, plant_model, simulate

__all__ = ["METHODS", "case_key", "run_case"]

#: ``pmr-control``: the same PMR run judged against each channel's control-relevant band
#: (`mpmkit.relevance.control_tolerances`), its truth the change judged against the same
#: bands (`mpmkit.simulation.channel_truth`); not for a physical plant's cases.
METHODS = ("pmr", "pmr-control", "pcc")
#: The normal quantile of the intervals the cases are diagnosed with (the default
#: confidence of `Tolerances`, 95 %): a row's interval back to its standard error.
_Z95 = Tolerances().z


def case_key(spec: CaseSpec) -> str:
    key = f"{spec.seed}|{spec.case}|{spec.hours:g}|{spec.noise_label}"
    if spec.plant is not None:
        key += f"|{spec.plant}"
    return key if spec.excitation == "dither" else f"{key}|{spec.excitation}"


def _base(spec: CaseSpec, method: str, model: str) -> dict:
    return {
        "key": case_key(spec),
        "model": model,
        "case": spec.case,
        "seed": spec.seed,
        "hours": spec.hours,
        "noise": spec.noise_label,
        "null_case": spec.null,
        "plant": spec.plant or "model",
        "excitation": spec.excitation,
        "scenario": json.dumps(spec.changes()),
        "method": method,
        "error": None,
    }


def _wald(v: dict, key: str, null: float) -> float:
    est, (lo, hi) = v.get(key), v["ci"]
    if est is None or lo is None or hi is None or hi <= lo:
        return 0.0
    return abs(est - null) / ((hi - lo) / (2 * _Z95))


def _pmr_fields(ch: dict) -> dict:
    dyn_key = "plant_pole" if ch["integrating"] else "time_constant_ratio"
    score = max(
        _wald(ch["gain"], "ratio", 1.0),
        0.0 if ch["integrating"] else _wald(ch["dynamics"], dyn_key, 1.0),
        _wald(ch["delay"], "difference", 0.0),
    )
    return {
        "mismatch": ch["mismatch"],
        "gain": ch["gain"]["verdict"],
        "dynamics": ch["dynamics"]["verdict"],
        "delay": ch["delay"]["verdict"],
        "gain_ratio": ch["gain"]["ratio"],
        "dynamics_estimate": ch["dynamics"][dyn_key],
        "delay_difference": ch["delay"]["difference"],
        "score": score if math.isfinite(score) else 0.0,
    }


def _pcc_fields(ch: dict) -> dict:
    band = ch["significance_band"]
    mean = ch["average_partial_correlation"]
    return {
        "mismatch": ch["mismatch"],
        "mismatch_paper_rule": ch["mismatch_paper_rule"],
        "average_partial_correlation": mean,
        "score": abs(mean) * _Z95 / band if band > 0 else 0.0,
    }


def run_case(spec: CaseSpec) -> list[dict]:
    """Rows (one per method) for one case; an exception becomes the rows' ``error``.

    Campaigns are of the mill case study: its model, its eq. 18 uncertainty (`draw_case`)
    and run lengths in hours; of any other model (``spec.model``) with a drawn change of
    its channels; or of a nonlinear plant (``spec.plant``) under its model, with a physical
    change.

    Returns
    -------
    list of dict
        One row per method of `METHODS` (``pmr``, ``pmr-control`` but on a physical
        plant, ``pcc``): the case's settings, and per channel ``OUT/IN.truth_*``
        (`truth_of`, or under the control bands) beside the method's verdicts and score;
        ``error`` is None unless the method raised.

    Examples
    --------
    >>> from mpmkit.campaign import CampaignSettings, plan
    >>> from mpmkit.models import wood_berry
    >>> model = wood_berry()
    >>> spec = plan(CampaignSettings(2, seed=1, hours=(6.0,), model=model, null_share=0.0))[1]
    >>> rows = run_case(spec)
    >>> [(row["method"], row["error"]) for row in rows]
    [('pmr', None), ('pmr-control', None), ('pcc', None)]
    >>> rows[0]["XB/R.truth_dynamics"], rows[0]["XB/R.dynamics"]
    ('slower', 'slower')
    """
    if spec.model is not None:
        model = spec.model
    else:
        model = mill() if spec.plant is None else plant_model(spec.plant)
    scenario = spec.scenario if spec.physical is None else spec.physical
    rows = []
    try:
        truth = truth_of(spec, model)
    except Exception as exc:  # pragma: no cover - a broken scenario
        error = f"{type(exc).__name__}: {exc}"
        return [{**_base(spec, m, model.name), "error": error} for m in METHODS]
    noise = dict(spec.noise) or None
    runs: dict = {}  # the PMR run, judged twice
    for method in METHODS:
        if method == "pmr-control" and spec.physical is not None:
            continue
        row = _base(spec, method, model.name)
        t0 = time.perf_counter()
        try:
            channels, fields, said = _method_channels(method, spec, model, scenario, noise, runs)
            for ch in channels:
                name = f"{ch['output']}/{ch['input']}"
                for k, v in (said or truth)[(ch["output"], ch["input"])].items():
                    row[f"{name}.truth_{k}"] = v
                for k, v in fields(ch).items():
                    row[f"{name}.{k}"] = v
        except Exception as exc:
            row["error"] = f"{type(exc).__name__}: {exc}"
            row["traceback"] = traceback.format_exc(limit=3)
        row["wall_s"] = time.perf_counter() - t0
        rows.append(row)
    return rows


def _method_channels(method: str, spec: CaseSpec, model, scenario, noise, runs: dict):
    """The case's run for ``method`` diagnosed: its channel rows, their field maker and the
    truth they are judged against when it is not `truth_of`'s (warnings silenced: a
    campaign's rows carry what the warnings would say). ``runs`` keeps the PMR run for
    ``pmr-control``."""
    pmr = method.startswith("pmr")
    excitation = spec.excitation if pmr else Excitation.step()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        if pmr and "pmr" in runs:
            rec = runs["pmr"]
        else:
            rec = simulate(model, scenario, excitation, None, spec.seed, noise,
                           hours=spec.hours, plant=spec.plant)  # fmt: skip
        if method == "pmr":
            runs["pmr"] = rec
            return estimate_pmr(rec).channels(), _pmr_fields, None
        if method == "pmr-control":
            from mpmkit.relevance import control_tolerances
            from mpmkit.simulation import channel_truth

            tol = control_tolerances(model, rec.tuning).tolerances()
            truth = channel_truth(model, scenario.plant(model), tol, ratios=False)
            return estimate_pmr(rec, PMRSettings(tolerances=tol)).channels(), _pmr_fields, truth
        return partial_correlation(rec, null=closed_loop_null).channels(), _pcc_fields, None
