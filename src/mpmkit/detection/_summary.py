"""Summary tables of diagnosis results: one object, rendered as text, HTML or CSV."""

from __future__ import annotations

import math

from mpmkit._summary import Summary
from mpmkit.detection._verdicts import pole_limit
from mpmkit.models import duration_text

__all__ = [
    "Summary",
    "comparison_summary",
    "duration_text",
    "parameter_cells",
    "pcc_summary",
    "pmr_summary",
]


def _num(v: float | None, fmt: str = ".3f", floor: float = 0.0) -> str:
    if v is None or not math.isfinite(v):
        return "—"
    if abs(v) < floor:
        v = 0.0
    text = format(v, fmt)
    # no "-0.00": a value that rounds to zero prints without a sign
    return text[1:] if text.startswith("-") and not text.strip("-0.") else text


def _cell(d: dict, key: str, scale: float = 1.0, fmt: str = ".3f", floor: float = 0.0) -> str:
    v = d.get(key)
    lo, hi = d["ci"]

    def s(x: float | None) -> str:
        return _num(None if x is None else x * scale, fmt, floor)

    return f"{d['verdict']} {s(v)} [{s(lo)}, {s(hi)}]"


def _param_cell(
    d: dict, key: str, widest: float, fmt: str = ".3f", scale: float = 1.0, floor: float = 0.0
) -> str:
    """Verdict, estimate and interval; ``not estimable`` when the interval is wider than
    ``widest`` (in the printed unit): a number that would only fill the table."""
    lo, hi = d["ci"]
    if lo is None or hi is None or (hi - lo) * abs(scale) > widest:
        return f"{d['verdict']} (not estimable)"
    return _cell(d, key, scale=scale, fmt=fmt, floor=floor)


def _needs(result, c: dict) -> list[str]:
    """Per undecided parameter: how much more of the same excitation would decide it."""
    unit, have = result.model.time_unit, result.n_samples * result.model.sample_time
    out = []
    for part in ("gain", "dynamics", "delay"):
        need = c[part].get("record_needed")
        if need is None:
            continue
        more = need - have
        if more <= 0:  # held by a row gate (whiteness, noise model), not by the length
            continue
        head = f"{c['output']}/{c['input']} {part}: inconclusive, "
        if _beyond(result, c, part):
            t = result.settings.tolerances
            head = (
                f"{c['output']}/{c['input']} {part}: inconclusive (its {t.confidence:.0%} "
                f"interval lies beyond the tolerance, its {t.direction_confidence:.1%} one "
                "not yet), "
            )
        edge = _at_edge(result, c, part) if need > _PRACTICAL * have else None
        if edge is not None:  # 1/√T extrapolated to an edge the estimate sits on
            out.append(f"{head}{edge}")
            continue
        more_text = duration_text(more, unit)
        if more_text.startswith("more than"):  # not "about more than …, (… in all)"
            out.append(f"{head}{more_text} of this excitation would decide it")
            continue
        out.append(
            f"{head}about {more_text} more of this excitation would decide it "
            f"({duration_text(need, unit)} in all)"
        )
    return out


#: Records longer than this many times the one at hand are not advice but extrapolation.
_PRACTICAL = 100
#: The estimate of each part a tolerance edge is set on (an integrating pole has none).
_ESTIMATE_KEY = {"gain": "ratio", "dynamics": "time_constant_ratio", "delay": "difference"}


def _edges(result, c: dict, part: str) -> tuple[float, float] | None:
    """The channel's tolerance edges of ``part`` in the JSON's units (delays in the model's
    time unit); None where they do not apply (no interval, or an
    integrating channel's pole)."""
    lo, hi = c[part]["ci"]
    if lo is None or hi is None or (part == "dynamics" and c["integrating"]):
        return None
    t = result.settings.tolerances.for_channel(c["output"], c["input"])
    if part == "delay":
        return t.delay_edges(result.model.sample_time)
    return t.gain_edges if part == "gain" else t.time_constant_edges


def _at_edge(result, c: dict, part: str) -> str | None:
    """Why no record of practical length decides a parameter whose estimate sits next to
    a tolerance edge inside its own interval (the rule's 1/√T extrapolation gave "4,982
    years more" for a gain 1.051 ± 0.30 against the edge 1.05); None otherwise."""
    edges, est = _edges(result, c, part), c[part].get(_ESTIMATE_KEY[part])
    if edges is None or est is None:
        return None
    lo, hi = c[part]["ci"]
    # an interval the table calls "not estimable" (as `parameter_cells`) sits on no edge
    if hi - lo > (1e3 * result.model.sample_time if part == "delay" else 100.0):
        return None
    edge = min(edges, key=lambda e: abs(e - est))
    if not lo <= edge <= hi:
        return None
    unit = f" {result.model.time_unit}" if part == "delay" else ""
    return (
        f"its estimate {est:.4g}{unit} sits {abs(est - edge):.2g}{unit} from the tolerance "
        f"edge {edge:.4g}{unit}, inside its interval [{lo:.4g}, {hi:.4g}]: no record of "
        "practical length decides which side it is on (a band of your own, --band, asks "
        "another question)"
    )


def _beyond(result, c: dict, part: str) -> bool:
    """Whether the printed interval of an undecided parameter lies wholly beyond its
    tolerance: a direction the 95 % interval shows and the direction level does not yet
    (a reader of the numbers alone would take it for decided)."""
    edges = _edges(result, c, part)
    if edges is None:
        return False
    lo, hi = c[part]["ci"]
    e_lo, e_hi = edges
    return lo > e_hi or hi < e_lo


def _estimator_note(result) -> str:
    if result.estimator == "time":
        models = ", ".join(f"{r['output']} {r['noise_model']}" for r in result.rows)
        return (
            f"Estimator time: prediction-error fit of each CV row on the recorded MVs, "
            f"{result.n_samples} samples; noise models {models}."
        )
    kinds = {"setpoint": "set-point instrumented", "direct": "direct, eq. 17"}
    kind = ", ".join(kinds.get(k, k) for k in result.estimator.split("+"))
    return (
        f"Estimator spectral ({kind}): {result.n_samples} samples, Welch segments of "
        f"{result.nperseg} samples, {result.n_averages} averages."
    )


def parameter_cells(result, c: dict) -> tuple[str, str, str]:
    """Gain, dynamics and delay of one channel as the tables print them: verdict, estimate
    and interval at the precision a reader uses (ratios to 0.001, delays in samples to
    0.01, an integrator's pole to 3 digits and zero below a thousandth of its limit).

    Parameters
    ----------
    result : PMRResult
        The diagnosis.
    c : dict
        One of ``result.channels()``.

    Returns
    -------
    tuple of str
        The gain, dynamics and delay cells (a delay in samples of the model's sample time).

    Examples
    --------
    >>> import warnings
    >>> import mpmkit
    >>> from mpmkit.detection import estimate_pmr
    >>> record = mpmkit.simulate(mpmkit.models.wood_berry(), hours=8, seed=0)  # noise-free
    >>> with warnings.catch_warnings():
    ...     warnings.simplefilter("ignore")
    ...     result = estimate_pmr(record)
    >>> parameter_cells(result, result.channels()[2])  # XB/R: delay 2 samples longer
    ('none 1.000 [1.000, 1.000]', 'none 1.000 [1.000, 1.000]', 'longer 2.00 [2.00, 2.00]')
    """
    ts = result.model.sample_time
    dyn = c["dynamics"]
    if c["integrating"]:
        limit = pole_limit(ts, result.settings.tolerances)
        dyn_cell = _param_cell(dyn, "plant_pole", 1e3 * limit, fmt=".3g", floor=1e-3 * limit)
        dyn_cell += f" α_p [1/{result.model.time_unit}]"
    else:
        dyn_cell = _param_cell(dyn, "time_constant_ratio", 100.0)
    return (
        _param_cell(c["gain"], "ratio", 100.0),
        dyn_cell,
        _param_cell(c["delay"], "difference", 1e3, scale=1.0 / ts, fmt=".2f", floor=5e-3),
    )


def pmr_summary(result) -> Summary:
    """The channel table of a `PMRResult`: verdict, estimate and CI per parameter.

    Delays are printed in samples (the sample time named in the header); the JSON carries
    them in the model's time unit and in samples.
    """
    unit = result.model.time_unit
    ts = result.model.sample_time
    delay_head = f"delay Δθ [samples of {duration_text(ts, unit)}]"
    conf = f"{result.settings.tolerances.confidence:.0%}"
    limit = pole_limit(ts, result.settings.tolerances)
    rows = [
        (f"{c['output']}/{c['input']}", c["mismatch"], *parameter_cells(result, c))
        for c in result.channels()
    ]
    t = result.settings.tolerances
    pole_note = (
        f" (plant pole α_p for integrating channels: 'none' while its effect over "
        f"{t.horizon_samples} samples stays within the gain tolerance, α_p ≤ "
        f"{limit:.3g} 1/{unit})"
        if any(c["integrating"] for c in result.channels())
        else ""
    )
    notes = [
        f"Ratios are plant/model; intervals are {conf}. Gain: static-gain ratio K_p/K_m "
        f"(integrator-gain ratio for integrating channels). Dynamics: τ_p/τ_m{pole_note}.",
        f"A direction needs the whole {t.direction_confidence:.1%} interval beyond the "
        f"tolerance (gain ±{t.gain:.0%}, τ ±{t.time_constant:.0%}, delay "
        f"±{t.delay_samples:g} sample); 'none' needs the printed {conf} interval within; "
        "otherwise 'inconclusive'.",
        _estimator_note(result),
        f"Delays Δθ are in samples of {duration_text(ts, unit)} (Δθ in {unit} = samples × "
        f"{ts:g}); the JSON gives both.",
    ]
    for c in result.channels():
        if "reason" in c:
            notes.append(f"{c['output']}/{c['input']}: {c['reason']}")
    for c in result.channels():
        notes += _needs(result, c)
    notes += [f"warning: {w}" for w in result.warnings]
    return Summary(
        title="Plant-model ratio diagnosis (paper §5, Table 2)",
        header=("channel", "mismatch", "gain K_p/K_m", "dynamics τ_p/τ_m", delay_head),
        rows=tuple(rows),
        notes=tuple(notes),
    )


def pcc_summary(result) -> Summary:
    """The partial correlation table of a `PCCResult`: per channel the verdict, the mean and
    its band, the largest lag and the paper's rule; notes say what the words mean.

    Returns
    -------
    Summary

    Examples
    --------
    >>> import mpmkit
    >>> from mpmkit.detection import partial_correlation
    >>> rec = mpmkit.simulate(mpmkit.models.wood_berry(), "none", "step", hours=5)
    >>> pcc_summary(partial_correlation(rec)).rows[0][:2]
    ('XD/R', 'no')
    """
    rows = []
    disagree = []
    for c in result.channels():
        peak = (
            f"{c['peak_partial_correlation']:+.3f} @ {c['peak_lag_samples']} "
            f"(±{c['peak_significance_band']:.3f})"
            if "peak_lag_samples" in c
            else "—"
        )
        rows.append(
            (
                f"{c['output']}/{c['input']}",
                c["mismatch"],
                f"{c['average_partial_correlation']:+.3f}",
                f"±{c['significance_band']:.3f}",
                peak,
                c["mismatch_paper_rule"],
            )
        )
        if not c["rules_agree"]:
            disagree.append(f"{c['output']}/{c['input']}")
    conf = f"{result.settings.confidence:.0%}"
    notes = [
        f"Mean of the partial cross-correlation of ε_u and ε_e over lags 0…"
        f"{result.settings.max_lag} samples (paper Table 3), and the largest one at lags "
        f"{result.settings.peak_min_lag}…{result.settings.max_lag} with its lag (samples). "
        "'mismatch' is the significance test: |mean| beyond the "
        f"{conf} Bartlett band, or the largest lag beyond its band (Bonferroni over "
        "those lags, so opposite signs cannot cancel), each against the closed-loop "
        "null's correlation where one was run (a warning below says so) and against 0 "
        "otherwise; 'no' only when the mean's band "
        f"lies within ±{result.settings.threshold:g}; the paper's "
        f"rule is |mean| > {result.settings.threshold:g}. 'inconclusive': no significant "
        f"correlation, but the band reaches past ±{result.settings.threshold:g} (more data "
        "would decide), or the MV moved with the others and partialling left too "
        "little of it (a warning below says so).",
        f"MV signal: {result.mv_signal}, prefilter {result.settings.prefilter}; "
        f"regressions on the other MVs over lags "
        f"±{result.settings.fir_lags} samples; {result.n_samples} samples.",
    ]
    if disagree:
        notes.append("The two rules disagree on: " + ", ".join(disagree))
    notes += [f"warning: {w}" for w in result.warnings]
    return Summary(
        title="Partial correlation analysis (paper §4, Table 3)",
        header=(
            "channel",
            "mismatch",
            "mean ρ [-]",
            "band [-]",
            "largest ρ [-] @ lag",
            "paper rule (0.01)",
        ),
        rows=tuple(rows),
        notes=tuple(notes),
    )


def comparison_summary(pmr, pcc) -> Summary:
    """Both methods side by side, one row per channel (the same verdicts as each alone).

    Parameters
    ----------
    pmr : PMRResult
        The plant-model ratio diagnosis (paper §5).
    pcc : PCCResult
        The partial correlation analysis of the same model (paper §4); a channel it lacks
        is printed ``—``.

    Returns
    -------
    Summary
        Per channel the PMR mismatch and parameter verdicts, the PCC mismatch, its mean
        partial correlation and the paper's 0.01 rule.

    Examples
    --------
    >>> import warnings
    >>> import mpmkit
    >>> from mpmkit.detection import estimate_pmr, partial_correlation
    >>> record = mpmkit.simulate(mpmkit.models.wood_berry(), hours=8, seed=0)
    >>> with warnings.catch_warnings():
    ...     warnings.simplefilter("ignore")
    ...     pmr = estimate_pmr(record)
    >>> s = comparison_summary(pmr, partial_correlation(record))
    >>> s.header[:6]
    ('channel', 'PMR mismatch', 'gain', 'dynamics', 'delay', 'PCC mismatch')
    >>> [row[:6] for row in s.rows[2:]]
    [('XB/R', 'yes', 'none', 'none', 'longer', 'yes'),
     ('XB/S', 'yes', 'none', 'slower', 'none', 'yes')]
    """
    by_channel = {(c["output"], c["input"]): c for c in pcc.channels()}
    rows = []
    for c in pmr.channels():
        p = by_channel.get((c["output"], c["input"]))
        rows.append(
            (
                f"{c['output']}/{c['input']}",
                c["mismatch"],
                c["gain"]["verdict"],
                c["dynamics"]["verdict"],
                c["delay"]["verdict"],
                "—" if p is None else p["mismatch"],
                "—" if p is None else f"{p['average_partial_correlation']:+.3f}",
                "—" if p is None else p["mismatch_paper_rule"],
            )
        )
    return Summary(
        title="Model-plant mismatch: plant-model ratio beside partial correlation",
        header=(
            "channel",
            "PMR mismatch",
            "gain",
            "dynamics",
            "delay",
            "PCC mismatch",
            "PCC mean ρ [-]",
            "PCC 0.01 rule",
        ),
        rows=tuple(rows),
        notes=(
            "PMR: directions are plant relative to model (paper Table 2). PCC: significance "
            "test on the mean partial correlation over lags 0…50; the paper's |mean| > 0.01 "
            "rule beside it.",
        ),
    )
