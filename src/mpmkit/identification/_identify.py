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

A known measurement delay of a CV (an analyser's dead time, from its specification) is
taken out before the fit and added to every element of the row after it: the first-order
form cannot tell a short dead time from a little more lag, and fitted alone it trades the
one for the other (the mill's 1-min analyser delay came out as θ = 0 and a longer τ).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mpmkit.data import Record
from mpmkit.detection import RowData, fit_row
from mpmkit.errors import DataError
from mpmkit.models import Element, ProcessModel, TransferMatrix, convert_time

__all__ = ["ChannelIdentification", "Identification", "identify"]

#: Below this α·T (T the record's longest segment) a fitted pole is an integrator.
INTEGRATOR_LIMIT = 1e-3
#: A fitted delay below this share of a sample is none.
DELAY_SNAP = 1e-6
#: Shortest segment the fit accepts, samples.
MIN_SEGMENT = 50


@dataclass(frozen=True)
class ChannelIdentification:
    """One identified channel: the element, its 95 % intervals and the step it was seen in."""

    output: str
    input: str
    element: Element
    k_interval: tuple[float, float]
    alpha_interval: tuple[float, float]
    theta_interval: tuple[float, float]

    def to_dict(self, time_unit: str) -> dict:
        e = self.element
        return {
            "output": self.output,
            "input": self.input,
            "form": "integrator" if e.alpha == 0 else "first order",
            "k": e.k,
            "k_interval": list(self.k_interval),
            "alpha": e.alpha,
            "alpha_interval": list(self.alpha_interval),
            "static_gain": None if e.alpha == 0 else e.static_gain,
            "time_constant": None if e.alpha == 0 else e.time_constant,
            "theta": e.theta,
            "theta_interval": list(self.theta_interval),
            "units": {"alpha": f"1/{time_unit}", "theta": time_unit, "time_constant": time_unit},
        }


@dataclass(frozen=True)
class Identification:
    """The identified model and how well each row fits: residual σ, the share of the
    row's variance explained (R²), the residuals' Ljung–Box p-value."""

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
    z: float = 1.96,
    measurement_delays: dict[str, float] | None = None,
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
        Normal quantile of the intervals (1.96: 95 %).
    measurement_delays : dict, optional
        Known dead time per CV name, model time unit (a whole number of samples): the
        row is fitted on the CV shifted back by it, and it is added to the row's delays.
    """
    model = template or record.model
    if record.model.input_names != model.input_names or (
        record.model.output_names != model.output_names
    ):
        raise DataError(
            f"the data's variables ({', '.join(record.model.input_names)} → "
            f"{', '.join(record.model.output_names)}) are not the template's "
            f"({', '.join(model.input_names)} → {', '.join(model.output_names)})"
        )
    segs = [s for s in record.segment_slices() if s.stop - s.start >= MIN_SEGMENT]
    if not segs:
        raise DataError(f"no segment of at least {MIN_SEGMENT} samples to identify from")
    ts = model.sample_time
    longest = max(s.stop - s.start for s in segs) * ts
    du = [record.u[s] - record.u[s][0] for s in segs]
    moved = np.array([np.any(np.abs(d) > 0, axis=0) for d in du]).any(axis=0)
    for j, v in enumerate(model.inputs):
        if not moved[j]:
            raise DataError(f"MV {v.name} never moves in the data: its channels cannot be fitted")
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
        row: list[Element | None] = [None] * len(model.inputs)
        for c, j in enumerate(cols):
            e0 = els[c]
            rho, alpha, dth = float(rf.rho[c]), float(rf.alpha[c]), float(rf.dtheta[c])
            if alpha * longest < INTEGRATOR_LIMIT:
                alpha = 0.0
            theta = e0.theta + dth + d * ts
            e = Element(rho * e0.k, alpha, theta if theta > DELAY_SNAP * ts else 0.0)
            sd = np.sqrt(np.clip(np.diag(rf.cov[c]), 0.0, None))
            k_sd = abs(e0.k) * sd[0]
            lo, hi = rf.delay_ci[c]
            channels.append(
                ChannelIdentification(
                    cv.name,
                    model.inputs[j].name,
                    e,
                    (e.k - z * k_sd, e.k + z * k_sd),
                    (max(alpha - z * sd[1], 0.0), alpha + z * sd[1]),
                    (max(e0.theta + lo, 0.0) + d * ts, e0.theta + hi + d * ts),
                )
            )
            row[j] = e
        rows_G.append(row)
        spread = float(np.sqrt(np.mean(np.concatenate(y) ** 2)))
        rows.append(
            {
                "output": cv.name,
                "residual_sigma": rf.sigma,
                "unit": cv.unit,
                "r_squared": 1.0 - (rf.sigma / spread) ** 2 if spread > 0 else math.nan,
                "ljung_box_p": rf.ljung_box_p,
            }
        )
    fitted = model.with_G(TransferMatrix(rows_G))
    return Identification(model=fitted, channels=tuple(channels), rows=tuple(rows), record=record)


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
