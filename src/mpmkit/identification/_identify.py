"""Identify a model in the project's element form from step-test data (`mpmkit identify`).

Each CV row is fitted by the time-domain estimator of the diagnosis (`fit_row`): every
channel in the form k e^{−θs}/(s + α) of paper eq. 2b, discretised exactly (ZOH with a
fractional delay), on all segments of the record at once, with one constant per segment.
The estimator fits ratios against a starting model (the template): the identified element
is k = ρ̂ k₀, α = α̂_p, θ = θ₀ + Δθ̂. A template channel with a pole below the record's
lowest frequency is fitted with α ≥ 0 (it may come out an integrator, or not).

The template gives the variables, limits, sample time and the starting values; only the
elements change. The intervals are the estimator's (Gauss–Newton curvature with the
residual variance; delays from the profile likelihood). On noise-free simulated steps the
residual is the structure's misfit, not noise: the intervals then say how well the form fits.

With ``parts=2`` a channel may come out a sum of two first-order parts (`SumElement`):
an inverse response, a lead, or an integrator with a lag beside it, which one element
cannot hold. Each part is fitted as its own column of the row (the same MV read twice);
a channel keeps its second part when that takes at least `SPLIT_GAIN` of the row's
residual away (on noise-free steps the residual is the form's misfit) and the parts'
poles differ.

A known measurement delay of a CV (an analyser's dead time, from its specification) is
taken out before the fit and added to every element of the row after it: the first-order
form cannot tell a short dead time from a little more lag, and fitted alone it trades the
one for the other (the mill's 1-min analyser delay came out as θ = 0 and a longer τ).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np

from mpmkit.data import DataWarning, Record
from mpmkit.detection import RowData, Summary, fit_row
from mpmkit.errors import DataError
from mpmkit.limits import moves
from mpmkit.models import Element, ProcessModel, SumElement, TransferMatrix, convert_time

__all__ = ["ChannelIdentification", "Identification", "identify"]

#: Below this α·T (T the record's longest segment) a fitted pole is an integrator.
INTEGRATOR_LIMIT = 1e-3
#: A fitted delay below this share of a sample is none.
DELAY_SNAP = 1e-6
#: Shortest segment the fit accepts, samples.
MIN_SEGMENT = 50
#: A second part must take at least this share of the row's residual σ away.
SPLIT_GAIN = 0.1
#: The second part starts this many times faster than the first, the best start kept
#: (or, beside an integrator, with a time constant of this share of the longest segment).
SPLIT_POLES = (5.0, 100.0)
#: A row whose residual is below this share of its response's RMS is not split (what is
#: left is rounding, not form).
SPLIT_FLOOR = 1e-6
SPLIT_LAG = 0.05
#: Normal quantile of the identification's intervals: 95 %, as 1.96 (the time-domain
#: fit's default too; the exact quantile, 1.95996…, would move printed intervals).
Z_95 = 1.96


@dataclass(frozen=True)
class ChannelIdentification:
    """One identified channel (or one part of a sum): the element and its 95 % intervals.

    ``part`` is 0 for a channel of one element, else the part's number (1, 2) in its sum.

    Examples
    --------
    >>> from mpmkit.models import Element
    >>> ch = ChannelIdentification(
    ...     "TOUT", "STEAM", Element(0.3, 0.2, 1.5), (0.29, 0.31), (0.19, 0.21), (1.4, 1.6)
    ... )
    >>> round(ch.element.static_gain, 3), ch.part
    (1.5, 0)
    """

    output: str
    input: str
    element: Element
    k_interval: tuple[float, float]
    alpha_interval: tuple[float, float]
    theta_interval: tuple[float, float]
    #: 95 % interval of the static gain K = k/α (of k for an integrator), delta method
    gain_interval: tuple[float, float] = (math.nan, math.nan)
    part: int = 0

    @property
    def form(self) -> str:
        if self.part == 0 and len(self.element.parts) > 1:
            return f"sum of {len(self.element.parts)}"
        kind = "integrator" if self.element.alpha == 0 else "first order"
        return kind if self.part == 0 else f"{kind}, part {self.part}"

    def to_dict(self, time_unit: str) -> dict:
        e = self.element
        return {
            "output": self.output,
            "input": self.input,
            "form": self.form,
            "part": self.part,
            "k": e.k,
            "k_interval": list(self.k_interval),
            "alpha": e.alpha,
            "alpha_interval": list(self.alpha_interval),
            "static_gain": None if e.alpha == 0 else e.static_gain,
            "static_gain_interval": list(self.gain_interval),
            "time_constant": None if e.alpha == 0 else e.time_constant,
            "theta": e.theta,
            "theta_interval": list(self.theta_interval),
            "units": {"alpha": f"1/{time_unit}", "theta": time_unit, "time_constant": time_unit},
        }


@dataclass(frozen=True)
class Identification:
    """The identified model and how well each row fits: residual σ, the share of the
    row's variance explained (R²), the residuals' Ljung–Box p-value.

    Examples
    --------
    A step of the steam valve from 50 to 55 % on a heater whose outlet answers
    0.3 e^{-1.5 s}/(s + 0.2) (static gain 1.5 degC/%), noise-free:

    >>> import numpy as np
    >>> from mpmkit.data import Record
    >>> from mpmkit.models import Element, ProcessModel, TransferMatrix, Variable
    >>> template = ProcessModel(
    ...     "heater", (Variable("STEAM", "%", 50.0, 0.0, 100.0),),
    ...     (Variable("TOUT", "degC", 80.0, 60.0, 95.0),),
    ...     TransferMatrix([[Element(0.2, 0.25, 1.0)]]), "min", 0.5,
    ... )
    >>> t = np.arange(120) * 0.5
    >>> u = np.where(t > 0, 55.0, 50.0)[:, None]
    >>> y = 80.0 + 5.0 * Element(0.3, 0.2, 1.5).step(np.maximum(t - 0.5, 0.0))[:, None]
    >>> idn = identify(Record(t, u, y, None, template))
    >>> round(idn.rows[0]["r_squared"], 3), idn.model.output_names
    (1.0, ['TOUT'])
    >>> e = idn.channels[0].element
    >>> round(e.static_gain, 3), round(e.time_constant, 3), round(e.theta, 3)
    (1.5, 5.0, 1.5)
    """

    model: ProcessModel
    channels: tuple[ChannelIdentification, ...]
    rows: tuple[dict, ...]
    record: Record

    def to_dict(self) -> dict:
        unit = self.model.time_unit
        return {
            "model": self.model.name,
            "time_unit": unit,
            "n_samples": self.record.n_samples,
            "segments": len(self.record.segments),
            "channels": [c.to_dict(unit) for c in self.channels],
            "rows": list(self.rows),
        }

    def summary(self) -> Summary:
        """The identified elements with their 95 % intervals; each row's fit as a note.

        Returns
        -------
        Summary
            One row per channel (or part of a sum): its form, static gain K (integrator
            gain k) with its interval, time constant τ, delay θ with its interval (time
            in the model's unit); the notes give each CV row's residual σ, R², Ljung–Box p.

        Examples
        --------
        >>> import numpy as np
        >>> from mpmkit.data import Record
        >>> from mpmkit.models import Element, ProcessModel, TransferMatrix, Variable
        >>> G = TransferMatrix([[Element.fotd(2.0, 5.0, 1.0)]])  # K 2, τ 5 min, θ 1 min
        >>> m = ProcessModel("p", (Variable("U", "", 0, -1, 1),), (Variable("Y", "", 0, -9, 9),),
        ...                  G, "min", 0.5)
        >>> u = np.r_[np.zeros(10), np.ones(190)][:, None]  # a unit step at 5 min
        >>> y = G.realize(0.5).simulate(u)
        >>> table = identify(Record(np.arange(200) * 0.5, u, y, None, m)).summary()
        >>> table.header[:3], table.rows[0][:3], table.rows[0][4:6]
        (('channel', 'form', 'K or k'), ('Y/U', 'first order', '2'), ('5', '1.0000'))
        """
        u = self.model.time_unit
        rows = []
        for c in self.channels:
            e = c.element
            K = e.k if e.alpha == 0 else e.static_gain
            (k_lo, k_hi), (lo, hi) = c.gain_interval, c.theta_interval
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
            for r in self.rows
        )
        header = ("channel", "form", "K or k", "95 % interval", f"τ [{u}]", f"θ [{u}]")
        header += (f"95 % interval of θ [{u}]",)
        return Summary(f"Identified model {self.model.name}", header, tuple(rows), notes)

    def simulated(self) -> np.ndarray:
        """The identified model's outputs (n, n_out, engineering units) for the record's
        MVs, each segment from rest at its first sample (as the fit saw it)."""
        return _simulate(self.model, self.record)


def _simulate(model: ProcessModel, record: Record) -> np.ndarray:
    ss = model.G.realize(model.sample_time)
    out = np.empty_like(record.y)
    for s in record.segment_slices():
        du = record.u[s] - record.u[s][0]
        out[s] = ss.simulate(du) + record.y[s][0]
    return out


def identify(
    record: Record,
    template: ProcessModel | None = None,
    z: float = Z_95,
    measurement_delays: dict[str, float] | None = None,
    parts: int = 1,
) -> Identification:
    """Fit every element of ``template`` (default: the record's model) to ``record``.

    Parameters
    ----------
    record : Record
        Step-test data: the MVs stepped (one at a time or together), every segment
        starting at rest at its first sample.
    template : ProcessModel, optional
        Variables, sample time and starting elements (their form and rough values).
    z : float
        Normal quantile of the intervals (`Z_95`, 1.96: 95 %).
    measurement_delays : dict, optional
        Known dead time per CV name, model time unit (a whole number of samples): the
        row is fitted on the CV shifted back by it, and it is added to the row's delays.

    Returns
    -------
    Identification
        The identified model (the template's variables, the fitted elements), each
        channel's 95 % intervals, and each row's residual σ, R² and Ljung–Box p-value.

    Examples
    --------
    A step test to run is in `Identification`; its channel comes out exact:

    >>> idn = identify(record, template)  # doctest: +SKIP
    >>> idn.channels[0].element  # doctest: +SKIP
    Element(k=0.3..., alpha=0.2..., theta=1.5...)
    """
    model = template or record.model
    _check_variables(record, model)
    _closed_loop_warning(record)
    segs, du = _step_segments(record, model)
    ts = model.sample_time
    longest = max(s.stop - s.start for s in segs) * ts
    shifts = _shifts(measurement_delays or {}, model, min(s.stop - s.start for s in segs))
    rows_G: list[list[Element | None]] = []
    channels, rows = [], []
    for i, cv in enumerate(model.outputs):
        cols = [j for j in range(len(model.inputs)) if model.G[i, j] is not None]
        els = [model.G[i, j] for j in cols]
        integ = [e.alpha * longest < 1.0 for e in els]
        d = shifts[i]
        y = [record.y[s, i][d:] - record.y[s][0, i] for s in segs]
        data = RowData(u=[x[: len(x) - d] for x in du], y=y, skip=0)
        rf = fit_row(els, cols, data, ts, integ, z=z, noise_model=False)
        fitted = _fitted(els, cols, integ, rf, longest, ts, d, z)
        spread = float(np.sqrt(np.mean(np.concatenate(y) ** 2)))
        if parts == 2 and rf.sigma > SPLIT_FLOOR * spread:
            fitted, rf = _split(fitted, cols, data, ts, longest, d, z, rf)
        row, found = _row_elements(model, cv.name, cols, fitted)
        rows_G.append(row)
        channels += found
        rows.append(_row_summary(cv, rf, spread))
    _whiteness_warnings(rows, model)
    fitted = model.with_G(TransferMatrix(rows_G))
    return Identification(model=fitted, channels=tuple(channels), rows=tuple(rows), record=record)


def _check_variables(record: Record, model: ProcessModel) -> None:
    """`DataError` unless the record's MVs and CVs are the template's, in its order."""
    if record.model.input_names != model.input_names or (
        record.model.output_names != model.output_names
    ):
        raise DataError(
            f"the data's variables ({', '.join(record.model.input_names)} → "
            f"{', '.join(record.model.output_names)}) are not the template's "
            f"({', '.join(model.input_names)} → {', '.join(model.output_names)})"
        )


def _step_segments(record: Record, model: ProcessModel) -> tuple[list[slice], list]:
    """The segments long enough to fit, and the MV moves from each one's first sample;
    `DataError` when there is none or an MV never moves."""
    segs = [s for s in record.segment_slices() if s.stop - s.start >= MIN_SEGMENT]
    if not segs:
        raise DataError(f"no segment of at least {MIN_SEGMENT} samples to identify from")
    du = [record.u[s] - record.u[s][0] for s in segs]
    moved = np.array([np.any(np.abs(d) > 0, axis=0) for d in du]).any(axis=0)
    for j, v in enumerate(model.inputs):
        if not moved[j]:
            raise DataError(f"MV {v.name} never moves in the data: its channels cannot be fitted")
    return segs, du


def _row_summary(cv, rf, spread: float) -> dict:
    """A row's fit in numbers: residual σ (CV unit), R² against the row's spread, Ljung–Box."""
    return {
        "output": cv.name,
        "residual_sigma": rf.sigma,
        "unit": cv.unit,
        "r_squared": 1.0 - (rf.sigma / spread) ** 2 if spread > 0 else math.nan,
        "ljung_box_p": rf.ljung_box_p,
    }


def _whiteness_warnings(rows: list[dict], model: ProcessModel) -> None:
    """Warn of a row whose residuals are not white: its intervals are then too narrow."""
    for r, cv in zip(rows, model.outputs, strict=True):
        p = r["ljung_box_p"]
        exact = r["residual_sigma"] <= 1e-6 * cv.range  # noise-free data: no noise to test
        if math.isfinite(p) and p < 0.01 and not exact:
            warnings.warn(
                f"row {r['output']}: residuals not white (Ljung–Box p = {p:.2g}): its "
                "intervals assume white residuals and are too narrow; a disturbance during "
                "the steps, or a form the element cannot hold (try --parts 2)",
                DataWarning,
                stacklevel=3,
            )


def _closed_loop_warning(record: Record) -> None:
    """Warn when ``record`` was taken in closed loop (it carries set-points or an MPC's
    tuning): `identify` fits the MVs as if chosen freely, while in closed loop they answer
    the CVs, noise included, and move together. From a closed-loop set-point step of a
    2 × 2 dryer it gave TOUT/TIN 0.359 [0.335, 0.382] for a true 0.45, with white
    residuals: nothing in the fit shows it."""
    model = record.model
    moving = record.r is not None and any(
        moves(record.r[:, k], v.range) for k, v in enumerate(model.outputs)
    )
    if not moving and record.tuning is None:
        return  # set-points logged but constant (loops in manual) are not closed loop
    warnings.warn(
        f"{record.meta.get('source', 'the record')}: taken in closed loop (it has set-points"
        " or an MPC tuning): identify fits the MVs as if stepped freely, but here they answer"
        " the CVs (noise included) and move together, which can bias the fit with intervals"
        " that do not show it. Identify from open-loop step tests (one MV at a time), or"
        " diagnose the closed-loop data against a first model (mpmkit diagnose, the"
        " closed-loop fit)",
        DataWarning,
        stacklevel=3,
    )


def _row_elements(model: ProcessModel, cv: str, cols: list[int], fitted: list) -> tuple:
    """The row's elements (a sum where a channel has two fitted parts) and the
    `ChannelIdentification` of each channel or part."""
    row: list[Element | None] = [None] * len(model.inputs)
    found = []
    for j in cols:
        mine = [f for f in fitted if f[0] == j]
        row[j] = mine[0][1] if len(mine) == 1 else SumElement([e for _, e, _ in mine])
        for r, (_, e, iv) in enumerate(mine):
            part = 0 if len(mine) == 1 else r + 1
            found.append(ChannelIdentification(cv, model.inputs[j].name, e, *iv, part=part))
    return row, found


def _fitted(els, cols, integ, rf, longest: float, ts: float, d: int, z: float) -> list:
    """Per fitted column: (MV index, identified element, (k, α, θ) intervals at ``z``)."""
    out = []
    for c, j in enumerate(cols):
        e0 = els[c]
        rho, alpha, dth = float(rf.rho[c]), float(rf.alpha[c]), float(rf.dtheta[c])
        sd = np.sqrt(np.clip(np.diag(rf.cov[c]), 0.0, None))
        # an integrator: a pole too slow for the record to see, or a template integrator
        # whose fitted pole the data cannot tell from 0 (noise leaves a small one)
        template = e0.alpha * longest < INTEGRATOR_LIMIT
        if alpha * longest < INTEGRATOR_LIMIT or (template and integ[c] and alpha <= z * sd[1]):
            alpha = 0.0
        # a sum keeps its shape: its parts scaled by the fitted ratios
        e = e0.mismatched(rho, alpha, dth + d * ts, integrating=integ[c])
        if len(e.parts) == 1:
            e = Element(e.k, e.alpha, e.theta if e.theta > DELAY_SNAP * ts else 0.0)
        k_sd = abs(e0.k) * sd[0]
        lo, hi = rf.delay_ci[c]
        if alpha > 0 and rho != 0:  # K ∝ ρ/α_p: relative variance by the delta method
            cv = rf.cov[c]
            rel = cv[0, 0] / rho**2 + cv[1, 1] / alpha**2 - 2 * cv[0, 1] / (rho * alpha)
            # a sum's static gain scales as one: every part by ρ α_ref/α_p
            K = e.static_gain if len(e.parts) > 1 else e.k / alpha
            K_sd = abs(K) * math.sqrt(max(rel, 0.0))
        else:
            K, K_sd = e.k, k_sd
        intervals = (
            (e.k - z * k_sd, e.k + z * k_sd),
            (max(alpha - z * sd[1], 0.0), alpha + z * sd[1]),
            (max(e0.theta + lo, 0.0) + d * ts, e0.theta + hi + d * ts),
            (K - z * K_sd, K + z * K_sd),
        )
        out.append((j, e, intervals))
    return out


def _split(fitted: list, cols: list[int], data: RowData, ts, longest, d, z, rf) -> tuple:
    """Give channels of the row a second part, one at a time, while one takes
    `SPLIT_GAIN` of the residual σ away (greedy: the best channel first)."""
    best, sigma = fitted, rf.sigma
    while True:
        trials = []
        for j in cols:
            if sum(f[0] == j for f in best) > 1:
                continue
            e = next(f[1] for f in best if f[0] == j)
            if len(e.parts) > 1:  # the template's sum: fitted as its shape
                continue
            starts = (
                [f * e.alpha for f in SPLIT_POLES] if e.alpha > 0 else [1 / (SPLIT_LAG * longest)]
            )
            for pole in starts:
                second = Element(e.k, pole, max(e.theta - d * ts, 0.0))
                trial = [*best, (j, second, None)]
                els = [f[1] if f[2] is None else _unshift(f[1], d * ts) for f in trial]
                tcols = [f[0] for f in trial]
                integ = [f[1].alpha * longest < 1.0 and f[2] is not None for f in trial]
                try:
                    fit = fit_row(els, tcols, data, ts, integ, z=z, noise_model=False)
                except (np.linalg.LinAlgError, ValueError):
                    continue
                new = _fitted(els, tcols, integ, fit, longest, ts, d, z)
                trials.append((fit.sigma, j, new, fit))
        trials = [t for t in trials if _distinct(t[2], t[1])]
        if not trials:
            return best, rf
        s, j, new, fit = min(trials, key=lambda t: t[0])
        if not s < (1.0 - SPLIT_GAIN) * sigma:
            return best, rf
        # once more from what the split found: its start was the one-element fit's
        els = [_unshift(e, d * ts) for _, e, _ in new]
        tcols = [f[0] for f in new]
        integ = [e.alpha == 0.0 for e in els]
        again = fit_row(els, tcols, data, ts, integ, z=z, noise_model=False)
        if again.sigma < s:
            new, s, fit = _fitted(els, tcols, integ, again, longest, ts, d, z), again.sigma, again
        best, sigma, rf = new, s, fit


def _unshift(e: Element, shift: float) -> Element:
    """``e`` with ``shift`` less delay (the row's known measurement delay), its shape kept."""
    if len(e.parts) > 1:
        return e.mismatched(dtheta=-shift)
    return Element(e.k, e.alpha, max(e.theta - shift, 0.0))


def _distinct(fitted: list, j: int) -> bool:
    """The two parts of MV ``j``'s channel have poles at least 1.5× apart."""
    a = sorted(f[1].alpha for f in fitted if f[0] == j)
    return len(a) == 2 and (a[0] == 0.0 or a[1] > 1.5 * a[0])


def _shifts(delays: dict[str, float], model: ProcessModel, shortest: int) -> list[int]:
    """Each CV's known measurement delay in whole samples (checked: a whole number of
    samples within 0.001, and at most half the shortest step test)."""
    names = model.output_names
    ts = model.sample_time
    out = [0] * len(names)
    ts_s = convert_time(ts, model.time_unit, "s")
    for cv, d in delays.items():
        if cv not in names:
            raise DataError(f"measurement delay of {cv!r}: not a CV of {', '.join(names)}")
        n = d / ts
        said = f"{cv} = {convert_time(d, model.time_unit, 's'):g} s"
        if not (math.isfinite(n) and n >= 0 and abs(n - round(n)) < 1e-3):
            raise DataError(
                f"measurement delay {said}: must be a whole number of samples of {ts_s:g} s, >= 0"
            )
        if round(n) > shortest // 2:
            raise DataError(
                f"measurement delay {said} is {round(n)} samples: more than half the shortest "
                f"step test ({shortest} samples) leaves too little response to fit"
            )
        out[names.index(cv)] = round(n)
    return out
