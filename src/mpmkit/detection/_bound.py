"""The Cramér–Rao bound of the channel parameters: what the data could decide at best.

For simulated data the plant is known. The inverse Fisher information of the time-domain
output-error fit at the true plant, on the recorded MVs and with the true (white) noise
level, bounds the variance of every unbiased estimate of (ρ, α_p, Δθ). A verdict is
*decidable* when the bound's interval centred on the truth clears its tolerance: its
half-width z·σ_CR is smaller than the distance from the true value to the nearest
tolerance edge, z of the direction level for a true direction and of the ``none`` level
for a value within tolerance (the rules of `Tolerances`). The share of decidable verdicts
is the limit an estimator is measured against (a perfect estimator decides about that many;
no estimator decides more).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.special import ndtr

import mpmkit.detection.timedomain as td
from mpmkit.data import Record
from mpmkit.errors import SettingsError
from mpmkit.models import ProcessModel
from mpmkit.verdicts import (
    INCONCLUSIVE,
    NONE,
    UNDECIDED,
    Tolerances,
    pole_limit,
    static_gain_ratio,
)

__all__ = [
    "ChannelBound",
    "bound_from_information",
    "cramer_rao_bound",
    "decidable_verdicts",
    "expected_verdicts",
    "parameter_gradients",
    "row_information",
    "score_verdicts",
]

#: The parameters of a channel, in the order of `ChannelBound.decidable`.
PARTS = ("gain", "dynamics", "delay")


@dataclass(frozen=True)
class ChannelBound:
    """The bound of one channel: true values, their Cramér–Rao standard deviations, and
    whether each parameter's verdict is decidable.

    ``gain``: K_p/K_m (integrator-gain ratio when integrating); ``dynamics``: τ_p/τ_m (the
    plant pole α_p when integrating); ``delay``: θ_p − θ_m (model time unit).

    Examples
    --------
    >>> import mpmkit
    >>> from mpmkit.cases import load_scenario
    >>> noise = {"XD": 0.05, "XB": 0.05}
    >>> record = mpmkit.simulate(mpmkit.models.wood_berry(), hours=8, seed=0, noise=noise)
    >>> plant = load_scenario("wood-berry-drift").plant(record.model)
    >>> b = cramer_rao_bound(record, plant, noise)[0]
    >>> b.output, b.input, b.gain, round(b.gain_sd, 3), b.decidable
    ('XD', 'R', 1.3, 0.254, {'gain': False, 'dynamics': False, 'delay': True})
    >>> round(b.needed(480.0)["gain"] / 60)  # hours of this excitation to decide the gain
    79
    """

    output: str
    input: str
    integrating: bool
    gain: float
    gain_sd: float
    dynamics: float
    dynamics_sd: float
    delay: float
    delay_sd: float
    decidable: dict[str, bool]
    margin: dict[str, tuple[float, float]]
    chance: dict[str, float] = field(default_factory=dict)

    def needed(self, length: float) -> dict[str, float]:
        """Per parameter, the record length (unit of ``length``) at which the bound's
        interval just clears its tolerance, for a bound computed on ``length``: variances
        fall as 1/length, so z·sd·√(length/L) = gap at L = length·(z·sd/gap)². Infinite
        for a value exactly on a tolerance edge or an unidentifiable parameter."""
        out = {}
        for p, (half, gap) in self.margin.items():
            if gap <= 0 or not math.isfinite(half):
                out[p] = math.inf
            else:
                out[p] = length * (half / gap) ** 2
        return out

    def to_dict(self) -> dict:
        return {
            k: (None if isinstance(v, float) and not math.isfinite(v) else v)
            for k, v in self.__dict__.items()
            if k != "margin"
        }


def cramer_rao_bound(
    record: Record,
    plant: ProcessModel,
    noise: dict[str, float],
    tolerances: Tolerances | None = None,
) -> list[ChannelBound]:
    """Cramér–Rao bound of every channel of ``record.model`` at the true ``plant``.

    Parameters
    ----------
    record : Record
        The recorded MVs (the excitation the bound is for) and the controller's model.
    plant : ProcessModel
        The true plant, with the model's variables and element form.
    noise : dict
        White measurement-noise standard deviation per CV (model units); a CV without
        noise gets an infinite Fisher information and is left out.
    tolerances : Tolerances, optional
        Verdict tolerances and confidence level.

    Returns
    -------
    list of ChannelBound
        One per channel of the model, row by row.

    Examples
    --------
    >>> import mpmkit
    >>> from mpmkit.cases import load_scenario
    >>> noise = {"XD": 0.05, "XB": 0.05}
    >>> record = mpmkit.simulate(mpmkit.models.wood_berry(), hours=8, seed=0, noise=noise)
    >>> plant = load_scenario("wood-berry-drift").plant(record.model)
    >>> [(b.output, b.input, b.decidable["delay"]) for b in cramer_rao_bound(record, plant, noise)]
    [('XD', 'R', True), ('XD', 'S', True), ('XB', 'R', True), ('XB', 'S', True)]
    """
    tol = tolerances or Tolerances()
    model = record.model
    ts = model.sample_time
    _check_plant(plant, model)
    segs = record.segment_slices()
    longest = max(s.stop - (s.start or 0) for s in segs)
    out = []
    for i, yv in enumerate(model.outputs):
        sigma = float(noise.get(yv.name, 0.0))
        cols, els, true, integ = _row(model, plant, i, longest * ts, tol)
        if sigma <= 0 or not cols:
            continue
        data = td.RowData([record.du[s] for s in segs], [record.dy[s, i] for s in segs], 0)
        cov = td.row_fisher(true, els, cols, data, ts, integ, sigma)
        out += _row_bounds(model, i, (cols, els, true, integ), cov, tol)
    return out


def bound_from_information(
    model: ProcessModel,
    plant: ProcessModel,
    information: dict[int, np.ndarray],
    noise: dict[str, float],
    duration: float,
    tolerances: Tolerances | None = None,
) -> list[ChannelBound]:
    """The Cramér–Rao bound from each row's Fisher information, without a record.

    Parameters
    ----------
    model, plant : ProcessModel
        The controller's model and the (hypothesised) true plant.
    information : dict
        Row index → M = Σ JᵀJ of the row's sensitivities (`row_information`) for the run
        the bound is for; the bound is σ² M⁻¹ per row.
    noise : dict
        White measurement-noise standard deviation per CV (model units); rows without
        noise are left out.
    duration : float
        The run's length in the model's time unit (the lowest frequency it resolves sets
        which channels count as integrating, as in `cramer_rao_bound`).
    tolerances : Tolerances, optional
        Verdict tolerances and confidence levels.

    Returns
    -------
    list of ChannelBound
        One per channel of the rows with noise and information, row by row.

    Examples
    --------
    >>> import numpy as np
    >>> from mpmkit.cases import load_scenario
    >>> from mpmkit.models import wood_berry
    >>> model = wood_berry()
    >>> plant = load_scenario("wood-berry-drift").plant(model)
    >>> u = np.random.default_rng(0).standard_normal((480, 2))  # 8 h of white MV deviations
    >>> info = row_information(model, plant, u, 480.0)
    >>> bounds = bound_from_information(model, plant, info, {"XD": 0.5, "XB": 0.5}, 480.0)
    >>> [(b.output, b.input, round(b.gain_sd, 4)) for b in bounds[:2]]
    [('XD', 'R', 0.0222), ('XD', 'S', 0.0158)]
    """
    tol = tolerances or Tolerances()
    _check_plant(plant, model)
    out = []
    for i, yv in enumerate(model.outputs):
        sigma = float(noise.get(yv.name, 0.0))
        cols, els, true, integ = _row(model, plant, i, duration, tol)
        if sigma <= 0 or not cols or i not in information:
            continue
        cov = td.information_covariance(information[i], sigma, true, integ)
        out += _row_bounds(model, i, (cols, els, true, integ), cov, tol)
    return out


def row_information(
    model: ProcessModel,
    plant: ProcessModel,
    u: np.ndarray,
    duration: float,
    tolerances: Tolerances | None = None,
) -> dict[int, np.ndarray]:
    """Per row, the information JᵀJ of the output-error fit on MV deviations ``u`` (n, n_in)
    from rest (`row_sensitivity`), at the plant's values: without noise scaling, so the
    information of a mix of independent excitations is the weighted sum of these.

    Returns
    -------
    dict of int to ndarray
        Row index → its (3 n_c, 3 n_c) information, n_c the row's channels, with
        (ρ, log α_p, Δθ) per channel (α_p itself when integrating); rows without a
        channel are left out.

    Examples
    --------
    >>> import numpy as np
    >>> from mpmkit.cases import load_scenario
    >>> from mpmkit.models import wood_berry
    >>> model = wood_berry()
    >>> plant = load_scenario("wood-berry-drift").plant(model)
    >>> u = np.random.default_rng(0).standard_normal((480, 2))
    >>> info = row_information(model, plant, u, 480.0)
    >>> sorted(info), info[0].shape
    ([0, 1], (6, 6))
    """
    tol = tolerances or Tolerances()
    out = {}
    for i in range(len(model.outputs)):
        cols, els, true, integ = _row(model, plant, i, duration, tol)
        if cols:
            J = td.row_sensitivity(true, els, cols, u, model.sample_time, integ)
            out[i] = J.T @ J
    return out


def parameter_gradients(
    model: ProcessModel,
    plant: ProcessModel,
    duration: float,
    tolerances: Tolerances | None = None,
) -> dict[int, list[tuple[str, str, str, np.ndarray]]]:
    """Per row, the gradient of each verdict parameter with respect to the row's fit
    parameters (ρ, log α_p, Δθ per channel; α_p itself when integrating), at the plant.

    The bound's variance of a parameter is σ² cᵀ M⁻¹ c with c its gradient and M the row's
    information (`row_information`): the gain K_p/K_m = ρ α_m/α_p has c = K_p/K_m ·
    (1/ρ, −1, 0) (the integrator-gain ratio ρ: (1, 0, 0)), the time-constant ratio
    τ_p/τ_m = α_m/α_p has (0, −τ_p/τ_m, 0) (the integrating plant pole: (0, 1, 0)), the
    delay difference (0, 0, 1).

    Returns
    -------
    dict of int to list of (str, str, str, ndarray)
        Row index → [(output, input, part, c)], per channel its parts in the order of
        `PARTS`; c has the length of the row's fit parameters (3 per channel).

    Examples
    --------
    >>> import math
    >>> import numpy as np
    >>> from mpmkit.cases import load_scenario
    >>> from mpmkit.models import wood_berry
    >>> model = wood_berry()
    >>> plant = load_scenario("wood-berry-drift").plant(model)  # XD/R gain × 1.3
    >>> output, input, part, c = parameter_gradients(model, plant, 480.0)[0][0]
    >>> output, input, part, c.tolist()
    ('XD', 'R', 'gain', [1.0, -1.3, 0.0, 0.0, 0.0, 0.0])

    The bound's standard deviation of that gain ratio at σ = 0.5 is σ √(cᵀ M⁻¹ c):

    >>> u = np.random.default_rng(0).standard_normal((480, 2))
    >>> M = row_information(model, plant, u, 480.0)[0]
    >>> round(0.5 * math.sqrt(c @ np.linalg.solve(M, c)), 4)
    0.0222
    """
    tol = tolerances or Tolerances()
    _check_plant(plant, model)
    out: dict[int, list[tuple[str, str, str, np.ndarray]]] = {}
    for i, yv in enumerate(model.outputs):
        cols, els, true, integ = _row(model, plant, i, duration, tol)
        rows = []
        for c, (j, e, p, ig) in enumerate(zip(cols, els, true, integ, strict=True)):
            name = model.inputs[j].name
            g = np.zeros((3, 3 * len(cols)))
            o = 3 * c
            rho = p.k / e.k
            if ig:
                g[0, o] = 1.0
                g[1, o + 1] = 1.0
            else:
                ratio = rho * e.alpha / p.alpha
                g[0, o : o + 2] = (ratio / rho, -ratio)
                g[1, o + 1] = -e.alpha / p.alpha
            g[2, o + 2] = 1.0
            rows += [(yv.name, name, part, g[k]) for k, part in enumerate(PARTS)]
        if rows:
            out[i] = rows
    return out


def decidable_verdicts(bounds: list[ChannelBound], truth: dict) -> int:
    """How many verdicts of the channels in ``bounds`` the bound can decide: per channel
    the gain, dynamics and delay words and the mismatch word (4 per channel).

    ``truth``: `Scenario.visible_truth`. A change no finite record can see (truth None)
    counts as decidable (``none`` or ``inconclusive`` are both right); a channel's mismatch
    word is decidable when any of its true directions is, or, for a channel without one,
    when all its parameters are.

    Returns
    -------
    int
        The number of decidable verdicts, at most 4 × ``len(bounds)``.

    Examples
    --------
    >>> import mpmkit
    >>> from mpmkit.cases import load_scenario
    >>> noise = {"XD": 0.05, "XB": 0.05}
    >>> record = mpmkit.simulate(mpmkit.models.wood_berry(), hours=8, seed=0, noise=noise)
    >>> scenario = load_scenario("wood-berry-drift")
    >>> bounds = cramer_rao_bound(record, scenario.plant(record.model), noise)
    >>> decidable_verdicts(bounds, scenario.visible_truth(record.model)), 4 * len(bounds)
    (5, 16)
    """
    n = 0
    for b in bounds:
        t = truth[(b.output, b.input)]
        ok = {p: (t[p] is None) or b.decidable[p] for p in PARTS}
        n += sum(ok.values())
        directional = [p for p in PARTS if t[p] not in (None, NONE)]
        n += any(ok[p] for p in directional) if directional else all(ok.values())
    return n


def expected_verdicts(bounds: list[ChannelBound], truth: dict) -> float:
    """How many verdicts an efficient estimator is expected to get right on data like
    these (the same 4 per channel as `decidable_verdicts`), from each parameter's chance
    of being decided (`ChannelBound.chance`): the bound's "decidable" counts a parameter
    whose interval, centred on the truth, just clears its edge, which an estimate
    scattering about the truth does only about half the time. A channel's mismatch word
    is taken as right when any true direction is decided (a channel without one: when all
    its parameters are), treating the parameters as independent.

    Returns
    -------
    float
        The expected number of right verdicts, at most 4 × ``len(bounds)``.

    Examples
    --------
    >>> import mpmkit
    >>> from mpmkit.cases import load_scenario
    >>> noise = {"XD": 0.05, "XB": 0.05}
    >>> record = mpmkit.simulate(mpmkit.models.wood_berry(), hours=8, seed=0, noise=noise)
    >>> scenario = load_scenario("wood-berry-drift")
    >>> bounds = cramer_rao_bound(record, scenario.plant(record.model), noise)
    >>> round(expected_verdicts(bounds, scenario.visible_truth(record.model)), 2)
    3.46
    """
    n = 0.0
    for b in bounds:
        t = truth[(b.output, b.input)]
        p = {k: 1.0 if t[k] is None else b.chance[k] for k in PARTS}
        n += sum(p.values())
        directional = [k for k in PARTS if t[k] not in (None, NONE)]
        if directional:
            n += 1.0 - math.prod(1.0 - p[k] for k in directional)
        else:
            n += math.prod(p.values())
    return n


def score_verdicts(channels: list[dict], truth: dict) -> tuple[int, int, int]:
    """(right, wrong, inconclusive) of a diagnosis's channels (`PMRResult.channels`) over
    the mismatch word and the three parameter words per channel, against ``truth``
    (`Scenario.visible_truth`; the rule of ../shared/checks/pmr-paper): a change no finite
    record can see is right as ``none`` or ``inconclusive``; another direction is wrong.

    Returns
    -------
    tuple of int
        (right, wrong, inconclusive) counts; they sum to 4 × ``len(channels)``.

    Examples
    --------
    >>> truth = {("XD", "R"): {"mismatch": "yes", "gain": "higher", "dynamics": "none",
    ...                        "delay": None}}
    >>> got = [{"output": "XD", "input": "R", "mismatch": "yes",
    ...         "gain": {"verdict": "inconclusive"}, "dynamics": {"verdict": "faster"},
    ...         "delay": {"verdict": "none"}}]
    >>> score_verdicts(got, truth)  # mismatch and delay right, dynamics wrong
    (2, 1, 1)
    """
    right = wrong = undecided = 0
    for c in channels:
        t = truth[(c["output"], c["input"])]
        pairs = [(c["mismatch"], t["mismatch"])]
        pairs += [(c[p]["verdict"], t[p]) for p in PARTS]
        for got, want in pairs:
            if want is None:
                ok = got in UNDECIDED
                right += ok
                wrong += not ok
            elif got == want:
                right += 1
            elif got == INCONCLUSIVE:
                undecided += 1
            else:
                wrong += 1
    return right, wrong, undecided


def _check_plant(plant: ProcessModel, model: ProcessModel) -> None:
    if plant.G.shape != model.G.shape:
        raise SettingsError(
            f"plant has shape {plant.G.shape}, the model {model.G.shape}", parameter="plant"
        )
    for i, j, e in model.G:
        p = plant.G[i, j]
        if p is not None and e.alpha > 0 and not p.alpha > 0:
            raise SettingsError(
                f"the plant makes channel {model.outputs[i].name}/{model.inputs[j].name} "
                f"integrating (pole {p.alpha:g}) where the model's is not (pole {e.alpha:g}): "
                "its time-constant ratio is infinite and the bound is not defined there; "
                "give the plant a small positive pole instead",
                parameter="plant",
            )


def _row_bounds(model, i, row, cov, tol) -> list[ChannelBound]:
    """The `ChannelBound` of each channel of row ``i`` from its (n_cols, 3, 3) covariances."""
    cols, els, true, integ = row
    name, ts = model.outputs[i].name, model.sample_time
    return [
        _channel(name, model.inputs[j].name, els[c], true[c], cov[c], integ[c], ts, tol)
        for c, j in enumerate(cols)
    ]


def _row(model, plant, i, duration, tol):
    """(columns, model elements, plant elements, integrating flags) of row ``i``."""
    w_low = 2 * math.pi / duration
    cols = [j for j in range(model.G.shape[1]) if model.G[i, j] is not None]
    els = [model.G[i, j] for j in cols]
    true = [plant.G[i, j] for j in cols]
    integ = [e.alpha < tol.pole * w_low for e in els]
    return cols, els, true, integ


def _channel(out_name, in_name, e, p, cov, integrating, ts, tol) -> ChannelBound:
    tol = tol.for_channel(out_name, in_name)
    sd = np.sqrt(np.maximum(np.diag(cov), 0.0))
    rho = p.k / e.k
    if integrating:
        g, g_sd = rho, sd[0]
        dyn, dyn_sd = p.alpha, sd[1]
        limit = pole_limit(ts, tol)
        z = tol.z_direction if p.alpha > limit else tol.z
        dyn_m = (z * dyn_sd, abs(limit - p.alpha))
    else:
        g, g_sd = static_gain_ratio(e.alpha, rho, p.alpha, cov)
        dyn = e.alpha / p.alpha
        dyn_sd = dyn * sd[1] / p.alpha
        dyn_m = _margin(dyn, dyn_sd, tol.time_constant_edges, tol)
    dth = p.theta - e.theta
    margin = {
        "gain": _margin(g, g_sd, tol.gain_edges, tol),
        "dynamics": dyn_m,
        "delay": _margin(dth, float(sd[2]), tol.delay_edges(ts), tol),
    }
    decidable = {k: bool(h < gap) for k, (h, gap) in margin.items()}
    chance = {
        "gain": _chance(g, g_sd, tol.gain_edges, tol, gain=True),
        "dynamics": (
            _pole_chance(dyn_m[1], dyn_sd, z)
            if integrating
            else _chance(dyn, dyn_sd, tol.time_constant_edges, tol, log=True)
        ),
        "delay": _chance(dth, float(sd[2]), tol.delay_edges(ts), tol),
    }
    return ChannelBound(
        out_name,
        in_name,
        integrating,
        g,
        g_sd,
        dyn,
        dyn_sd,
        dth,
        float(sd[2]),
        decidable,
        margin,
        chance,
    )


def _chance(
    value: float,
    sd: float,
    edges: tuple[float, float],
    tol: Tolerances,
    gain: bool = False,
    log: bool = False,
) -> float:
    """The probability that an efficient estimate (normal about ``value`` with the bound's
    ``sd``, and an interval of that half-width about it) decides the verdict as the rules
    do: a true direction when its interval at the direction level clears the nearest
    edge (a ``gain``: ``lower`` also stays above zero and ``inverted`` needs it wholly
    below zero, `gain_verdict`), a value within the tolerance when its 95 % interval lies
    inside both edges. ``log``: a ratio judged on a log-normal interval
    (`time_constant_verdict`), the same on log value, log edges and sd/value."""
    if math.isnan(sd) or math.isnan(value):
        return 0.0
    if not (sd > 0 and math.isfinite(sd)):
        return 1.0 if sd == 0 else 0.0
    lo, hi = edges
    if log:
        if not value > 0:
            return 0.0
        value, sd, lo, hi = math.log(value), sd / value, math.log(lo), math.log(hi)
    zd = tol.z_direction
    if lo <= value <= hi:
        p = ndtr((hi - value) / sd - tol.z) + ndtr((value - lo) / sd - tol.z)
        return float(max(p - 1.0, 0.0))
    if gain and value < 0:
        return float(ndtr(-value / sd - zd))
    if gain and value < lo:
        p = ndtr((lo - value) / sd - zd) - ndtr(zd - value / sd)
        return float(max(p, 0.0))
    gap = min(abs(value - lo), abs(value - hi))
    return float(ndtr(gap / sd - zd))


def _pole_chance(gap: float, sd: float, z: float) -> float:
    """`_chance` of an integrating channel's plant pole against its one-sided limit."""
    if math.isnan(sd) or math.isnan(gap):
        return 0.0
    return float(ndtr(gap / sd - z)) if sd > 0 else 1.0


def _margin(
    value: float, sd: float, edges: tuple[float, float], tol: Tolerances
) -> tuple[float, float]:
    """(half-width, gap): the bound's interval centred on the truth clears the tolerance
    when its half-width is below the gap to the nearest edge; the direction level for a
    true direction, the ``none`` level for a value within tolerance."""
    lo, hi = edges
    inside = lo <= value <= hi
    z = tol.z if inside else tol.z_direction
    gap = min(abs(value - lo), abs(value - hi))
    return float(z * sd), float(gap)
