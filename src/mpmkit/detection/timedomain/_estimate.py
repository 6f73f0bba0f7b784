"""Stage 2 in the time domain: fit each row, judge each channel, gate it, and report Π(ω)
from the fit.
"""

from __future__ import annotations

import math

import numpy as np

from mpmkit.detection._gates import Evidence, apply_gates
from mpmkit.detection._prepare import Prepared, row_columns, still_fits
from mpmkit.detection._ratio import ratio_response
from mpmkit.detection._result import PMRResult, PMRSettings, finite_or_none
from mpmkit.detection._verdicts import ChannelFit, judge
from mpmkit.detection.timedomain._fit import EdgeCost, RowFit, fit_row_with_edges
from mpmkit.detection.timedomain._model import RowData, delay_grid_size, response
from mpmkit.errors import DataError
from mpmkit.limits import moves
from mpmkit.models import ProcessModel

__all__ = [
    "BREAK_WITHHOLD",
    "BREAK_WITHHOLD_INTEGRATING",
    "MIN_SAMPLES_TIME",
    "WHITENESS_WITHHOLD",
    "estimate_time",
]


# -- the time-domain estimate ------------------------------------------------------------
#: Shortest gap-free segment (samples) the time-domain fit accepts.
MIN_SAMPLES_TIME = 100


def estimate_time(prep: Prepared, settings: PMRSettings) -> PMRResult:
    """Stage 2 (time domain): fit each row, judge each channel, report Π(ω) from the fit.

    Returns
    -------
    PMRResult
        Per channel the judged and gated fit, Π̂(ω) = G(p̂)/Ĝ with its standard error, and
        per row the noise model and the residual tests.

    Examples
    --------
    >>> import mpmkit
    >>> from mpmkit.detection._prepare import PMRSettings, prepare_record
    >>> record = mpmkit.simulate(mpmkit.models.wood_berry(), hours=8, seed=0)
    >>> settings = PMRSettings()
    >>> result = estimate_time(prepare_record(record, settings), settings)
    >>> result.estimator, len(result.rows)
    ('time', 2)
    """
    model = prep.model
    ts = model.sample_time
    n_out, n_in = model.G.shape
    notes = list(prep.notes)
    _check_length(prep)
    excited = _setpoints_move(prep)
    du = prep.record.du  # the CVs' deviations one row at a time (a year of 10-s data: 25 MB each)
    fits: list[list[ChannelFit | None]] = []
    rows: list[dict] = []
    for i in range(n_out):
        cols = row_columns(prep, i)
        row_fits: list[ChannelFit | None] = [None] * n_in
        still_fits(prep, i, row_fits)
        if cols:
            judged, row = _judge_row(prep, settings, (i, cols, du), excited, notes)
            for c, j in enumerate(cols):
                row_fits[j] = judged[c]
            rows.append(row)
        fits.append(row_fits)
    omega = _omega_grid(prep.longest, ts)
    Pi, se = _fitted_curves(model, fits, omega, ts)
    nf = omega.size
    return PMRResult(
        model=model,
        omega=omega,
        Pi=Pi,
        stderr=se,
        coherent=np.ones((n_out, nf), dtype=bool),
        multiple_coherence=np.full((n_out, nf), np.nan),
        partial_coherence=np.full((n_out, n_in, nf), np.nan),
        fits=tuple(tuple(r) for r in fits),
        settings=settings,
        estimator="time",
        n_averages=0,
        nperseg=0,
        n_samples=prep.n_cost,
        warnings=tuple(notes),
        rows=tuple(rows),
    )


def without_still(prep: Prepared, i: int, du: np.ndarray, dy: np.ndarray) -> np.ndarray:
    """Row ``i``'s CV less the model's response to the MVs that never move: they teach
    nothing about their channels, whose part is taken at the model (an integrating
    channel's MV held off its operating point is a ramp, which no constant absorbs).

    Returns
    -------
    (n,) array
        ``dy`` less those responses.

    Examples
    --------
    >>> import mpmkit
    >>> from mpmkit.detection._prepare import PMRSettings, prepare_record
    >>> record = mpmkit.simulate(mpmkit.models.wood_berry(), hours=8, seed=0)
    >>> prep = prepare_record(record, PMRSettings())
    >>> dy = record.dy[:, 0]
    >>> bool((without_still(prep, 0, record.du, dy) == dy).all())
    True
    """
    model = prep.model
    out = dy
    for j in prep.still:
        e = model.G[i, j]
        if e is not None:
            out = out - response(e, 1.0, None, 0.0, model.sample_time, du[:, j])
    return out


def _check_length(prep: Prepared) -> None:
    if prep.longest < MIN_SAMPLES_TIME:
        raise DataError(
            f"too little data for PMR: the longest segment has {prep.longest} samples after "
            f"a warm-up of {prep.skip}; the time-domain fit needs at least {MIN_SAMPLES_TIME}"
        )


def _row_data(prep: Prepared, i: int, du: np.ndarray) -> RowData:
    """Row ``i``'s signals per segment, the response to the MVs that never move removed."""
    model, rec = prep.model, prep.record
    n_in = model.G.shape[1]
    return RowData(
        u=[du[s] for s in prep.segments],
        y=[without_still(prep, i, du[s], rec.y[s, i] - model.y_op[i]) for s in prep.segments],
        skip=prep.skip,
        away=tuple(not (rec.starts_at_rest and s.start == 0) for s in prep.segments),
        empty=tuple(j for j in range(n_in) if model.G[i, j] is None and j not in prep.still),
    )


def _judge_row(prep: Prepared, settings: PMRSettings, row: tuple, excited: bool, notes):
    """Row ``i`` of ``row`` = (i, its MV columns, the MVs' deviations) fitted, its channels
    judged and passed through the gates; also the row's noise model and tests."""
    i, cols, du = row
    model = prep.model
    ts, tol = model.sample_time, settings.tolerances
    w_low = 2 * math.pi / (prep.longest * ts)
    els = [model.G[i, j] for j in cols]
    integ = [e.alpha < tol.pole * w_low for e in els]
    rf, edge = fit_row_with_edges(
        els, cols, _row_data(prep, i, du), ts, integ, noise_model=settings.noise_model, tol=tol
    )
    estimates = rf.estimates(integ, prep.n_cost * ts)
    names = (model.outputs[i].name, [model.inputs[j].name for j in cols])
    tols = [tol.for_channel(names[0], n) for n in names[1]]
    judged = [judge(e, est, t, ts) for e, est, t in zip(els, estimates, tols, strict=True)]
    info = _row_dict(model, i, rf)
    misfit = _misfit(model, i, rf, notes)
    noise = _noise_dependence(rf, excited)
    if noise:
        notes.append(f"row {model.outputs[i].name}: {noise}; verdicts withheld")
    out = []
    for c in range(len(cols)):
        grid = delay_grid_size(els[c], ts)
        ev = Evidence(
            els[c],
            tols[c],
            ts,
            edge=_channel_edge(edge, c),
            delay_grid=grid,
            misfit=misfit,
            noise=noise,
        )
        out.append(apply_gates(judged[c], ev))
    return out, info  # the edge check, which holds the row's model, goes with this frame


#: Below this p-value of the residual tests (whiteness, correlation with past MVs) a row's
#: fit does not explain its data and its verdicts are withheld.
WHITENESS_WITHHOLD = 0.01


#: The break test's level (`break_test`): stricter than the others, because the
#: changes it must catch are the large ones, and a withheld row costs a day's verdicts.
BREAK_WITHHOLD = 1e-3


#: The same for the integrating channels' gains: stricter again, because the regressor (the
#: integral of an MV the loop moves) is not stationary and the χ² reference holds only
#: roughly: a matched integrating row falls below 1e-3 now and then, while an integrating
#: gain that changes by 20 % within the record gives p far below this level.
BREAK_WITHHOLD_INTEGRATING = 1e-5


def _misfit(model, i: int, rf: RowFit, notes: list[str]) -> str:
    """Why a row's model does not explain its data, and its intervals cannot be trusted:
    residuals not white (Ljung–Box), correlated with past MVs, a mode the element form
    cannot hold (`form_test`), an MV the model omits, a break within the record; empty
    when none is (the note for the report goes to ``notes``)."""
    exact = rf.sigma <= 1e-6 * model.outputs[i].range  # noise-free data: below any sensor
    if exact:
        return ""
    why = []
    p, q = rf.ljung_box_p, rf.input_correlation_p
    if math.isfinite(p) and p < WHITENESS_WITHHOLD:
        why.append(f"residuals not white (Ljung–Box p = {p:.2g}, AR({rf.ar.size - 1}) noise)")
    if math.isfinite(q) and q < WHITENESS_WITHHOLD:
        why.append(f"residuals correlate with past MVs (p = {q:.2g})")
    f = rf.form_p
    if math.isfinite(f) and f < WHITENESS_WITHHOLD:
        why.append(f"a channel's response has a faster mode than its element holds (p = {f:.2g})")
    missing = [model.inputs[j].name for j, p in rf.omitted_p.items() if p < WHITENESS_WITHHOLD]
    if missing:
        p = min(rf.omitted_p.values())
        names = ", ".join(f"{model.outputs[i].name}/{m}" for m in missing)
        why.append(
            f"the CV responds to {', '.join(missing)}, from which the model gives it no channel "
            f"(a score test, p = {p:.2g}): the row's channels would absorb it; add {names} "
            "(`mpmkit identify`) and diagnose again"
        )
    levels = ((rf.break_p, BREAK_WITHHOLD), (rf.break_integrating_p, BREAK_WITHHOLD_INTEGRATING))
    fired = [b for b, level in levels if math.isfinite(b) and b < level]
    if fired:
        why.append(
            f"the plant, or an unmeasured disturbance, changed within the record (a break "
            f"test, p = {min(fired):.2g}: its ratios "
            "would average the plant before and after; `mpmkit monitor` finds when)"
        )
    if not why:
        return ""
    reason = " and ".join(why) + ": the fit does not explain the data"
    notes.append(f"row {model.outputs[i].name}: {reason}; its verdicts are withheld")
    return reason


def _noise_dependence(rf: RowFit, excited: bool) -> str:
    """Why a row's fit rests on its noise model: the plausible noise models disagree, or no
    set-point moves and the noise is coloured (the closed-loop direct method is then
    consistent only with the exact noise model); empty when it does not."""
    why = rf.noise_sensitive
    if not why and not excited and rf.ar.size > 1:
        why = (
            f"no set-point moves and the noise is coloured (AR({rf.ar.size - 1})): in closed "
            "loop the fit then rests on the noise model alone"
        )
    return why


def _setpoints_move(prep: Prepared) -> bool:
    """Whether any recorded set-point moves (external excitation of the closed loop)."""
    dr = prep.record.dr
    if dr is None:
        return False
    r = np.concatenate([dr[s][prep.skip :] for s in prep.segments])
    ranges = np.array([v.range for v in prep.model.outputs])
    return bool(np.any(moves(r, ranges, axis=0)))


def _channel_edge(edge: EdgeCost | None, c: int):
    """Channel ``c``'s edge cost (kind, ratio) → σ², or None without one."""
    if edge is None:
        return None
    return lambda kind, value: edge(c, kind, value)


def _row_dict(model: ProcessModel, i: int, rf: RowFit) -> dict:
    return {
        "output": model.outputs[i].name,
        "noise_sigma": rf.sigma,
        "noise_model": f"AR({rf.ar.size - 1})",
        "ar": [float(a) for a in rf.ar],
        "ljung_box_p": finite_or_none(rf.ljung_box_p),
        "input_correlation_p": finite_or_none(rf.input_correlation_p),
        "form_p": finite_or_none(rf.form_p),
        "break_p": finite_or_none(rf.break_p),
        "break_integrating_p": finite_or_none(rf.break_integrating_p),
        "omitted_p": {model.inputs[j].name: p for j, p in rf.omitted_p.items()} or None,
        "noise_model_sensitive": rf.noise_sensitive or None,
        "n_samples": rf.n_cost,
        "columns": [model.inputs[j].name for j in rf.cols],
        "covariance": None
        if rf.joint_cov is None
        else [[finite_or_none(x) for x in row] for row in rf.joint_cov],
    }


def _omega_grid(n: int, ts: float, points: int = 400) -> np.ndarray:
    """Log-spaced frequencies from the record's resolution to 0.9 × Nyquist (rad/unit)."""
    return np.geomspace(2 * math.pi / (n * ts), 0.9 * math.pi / ts, points)


def _fitted_curves(model, fits, omega: np.ndarray, ts: float) -> tuple[np.ndarray, np.ndarray]:
    """Π(ω; p̂) = G(p̂)/Ĝ per channel and its pointwise standard error (delta method)."""
    n_out, n_in = model.G.shape
    Pi = np.full((n_out, n_in, omega.size), np.nan + 0j)
    se = np.full((n_out, n_in, omega.size), np.nan)
    for i, j, e in model.G:
        f = fits[i][j]
        if e is None or f is None or not math.isfinite(f.rho) or f.rho == 0:
            continue  # no fit, or a fitted gain of exactly 0: no plant to draw
        p = np.array([f.rho, f.alpha_p, f.dtheta])
        Pi[i, j] = ratio_response(e, omega, ts, *p)
        steps = np.maximum(1e-6 * np.abs(p), [1e-9, 1e-9, 1e-4 * ts])
        grads = []
        for k in range(3):
            q = p.copy()
            q[k] += steps[k]
            grads.append((ratio_response(e, omega, ts, *q) - Pi[i, j]) / steps[k])
        g = np.array(grads)  # (3, n_f) complex
        cov = np.nan_to_num(f.cov)
        var = np.einsum("kf,kl,lf->f", g.real, cov, g.real)
        var += np.einsum("kf,kl,lf->f", g.imag, cov, g.imag)
        se[i, j] = np.sqrt(np.maximum(var, 0.0))
    return Pi, se
