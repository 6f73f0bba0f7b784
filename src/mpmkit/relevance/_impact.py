"""What each fitted mismatch costs the controller, with an interval, and what to fix first.

From a diagnosis's fitted ratio parameters (ρ, α_p, Δθ) and their covariance (paper
eq. 11; `mpmkit.detection.ChannelEstimate`), the plant estimate is the model with each
channel replaced by `Element.mismatched`. Its cost on the operating profile (the design
set-points and the disturbances the fit estimated, `mpmkit.relevance.OperatingProfile`)
against the model's own gives the impact. The interval is not a delta-method band (the
cost has cliffs where the loop loses stability): it is the 2.5–97.5 % range of the impact
over parameter draws from the fit's normal approximation, an unstable draw counting as an
unbounded rise. The channels of a row are drawn together from the row's joint covariance
where the time-domain fit gives it (a row's gains trade against each other when its MVs
move together); rows, and the channels of a spectral estimate, independently.

``matters`` needs the channel's mismatch word to be ``yes`` (some parameter's interval at
the direction level lies beyond its control-relevant band, with every check of the fit
passed), and what the data establish (the parameters with a direction, the others at the
model's values) must cost more than the threshold on its own: the cost alone does not
establish a direction. It must also hold with the draws
widened to the direction level (z_direction / z
as far from the estimate, the same random numbers: 99.8 % against 95 %), as a parameter's
direction must: a day of an ill-conditioned row can put both its gains 60 % high with a
95 % interval excluding the truth.

An integrating channel keeps the model's integrator in the plant estimate: its pole
estimate bounds how far from an integrator the plant may be, and that (often a loss of
stability, see the channel's ``dynamics`` band) is reported by the dynamics word, not
folded into the impact.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mpmkit.relevance._channels import PARTS, replace_element
from mpmkit.relevance._loop import LinearController
from mpmkit.verdicts import HARMLESS, INCONCLUSIVE, MATTERS, UNDECIDED, YES, Tolerances

__all__ = ["ChannelImpact", "Impact", "control_impact", "point_plant", "relevance_verdict"]

#: Parameter draws per interval (seeded: `IMPACT_SEED`).
DRAWS = 100
#: ``matters`` must hold at the direction level too: the draws widened by z_direction / z of
#: the default `Tolerances` (99.8 % against 95 %), as a direction's interval is
#: (`mpmkit.verdicts.strict_interval`). A needless re-identification costs a plant test.
WIDEN = Tolerances().z_direction / Tolerances().z
IMPACT_SEED = 20261222
_LEVEL = 0.95


def relevance_verdict(lo: float, hi: float, threshold: float) -> str:
    """``matters`` when the impact's interval lies beyond the threshold, ``harmless`` when
    within it, else ``inconclusive``.

    Returns
    -------
    str
        ``matters``, ``harmless`` or ``inconclusive`` (a NaN bound: no estimate).

    Examples
    --------
    >>> relevance_verdict(0.2, 0.5, 0.1), relevance_verdict(-0.01, 0.03, 0.1)
    ('matters', 'harmless')
    >>> relevance_verdict(0.05, math.inf, 0.1)
    'inconclusive'
    """
    if math.isnan(lo) or math.isnan(hi):
        return INCONCLUSIVE
    if lo > threshold:
        return MATTERS
    if hi < threshold:
        return HARMLESS
    return INCONCLUSIVE


@dataclass(frozen=True)
class ChannelImpact:
    """One channel's mismatch alone: the cost rise (a share: 0.1 is +10 %), its interval,
    the relevance verdict, and what correcting it would recover of the whole plant's rise.

    Examples
    --------
    >>> ChannelImpact("XB", "S", "matters", 0.45, (0.41, 0.49), recovery=0.44).to_dict()
    {'verdict': 'matters', 'cost_increase': 0.45, 'interval': [0.41, 0.49], 'recovery': 0.44}
    >>> ChannelImpact("XB", "S", "inconclusive", 0.2, (0.05, math.inf)).to_dict()["interval"]
    [0.05, None]
    """

    output: str
    input: str
    verdict: str
    cost_increase: float
    interval: tuple[float, float]
    recovery: float = math.nan
    reason: str = ""

    def to_dict(self) -> dict:
        d = {
            "verdict": self.verdict,
            "cost_increase": _finite(self.cost_increase),
            "interval": [_finite(self.interval[0]), _finite(self.interval[1])],
            "recovery": _finite(self.recovery),
        }
        if self.reason:
            d["reason"] = self.reason
        return d


@dataclass(frozen=True)
class Impact:
    """The whole plant's cost rise with every fitted mismatch, its interval, per-channel
    impacts and the ranking (which sub-model to re-identify first).

    Examples
    --------
    >>> a = ChannelImpact("XD", "R", "harmless", -0.07, (-0.08, -0.06), recovery=-0.07)
    >>> b = ChannelImpact("XB", "S", "matters", 0.45, (0.41, 0.49), recovery=0.44)
    >>> imp = Impact(0.1, 0.38, (0.34, 0.42), (a, b), 1.0, 100, 1, "matters")
    >>> [(c.output, c.input) for c in imp.ranking()], imp.to_dict()["ranking"][0]["recovery"]
    ([('XB', 'S')], 0.44)
    """

    threshold: float
    cost_increase: float
    interval: tuple[float, float]
    channels: tuple[ChannelImpact, ...]
    nominal_cost: float
    draws: int
    seed: int
    verdict: str = INCONCLUSIVE

    def ranking(self) -> list[ChannelImpact]:
        """Channels whose correction recovers cost, most first (only ``matters`` and
        ``inconclusive`` ones: a ``harmless`` channel is not worth a re-identification)."""
        cands = [
            c
            for c in self.channels
            if c.verdict != HARMLESS and not math.isnan(c.recovery) and c.recovery > 0
        ]
        return sorted(cands, key=lambda c: -c.recovery)  # one that restores stability first

    def channel(self, output: str, input: str) -> ChannelImpact:
        return next(c for c in self.channels if (c.output, c.input) == (output, input))

    def to_dict(self) -> dict:
        return {
            "performance_loss": self.threshold,
            "verdict": self.verdict,
            "cost_increase": _finite(self.cost_increase),
            "interval": [_finite(self.interval[0]), _finite(self.interval[1])],
            "ranking": [
                {
                    "output": c.output,
                    "input": c.input,
                    "recovery": _finite(c.recovery),
                    "restores_stability": math.isinf(c.recovery),
                }
                for c in self.ranking()
            ],
            "draws": self.draws,
            "seed": self.seed,
        }


def _finite(v: float) -> float | None:
    return float(v) if math.isfinite(v) else None


class _Plants:
    """Plant estimates built from fitted channels: the point and the draws (a row's
    channels jointly where the fit gives the row's covariance, else one by one)."""

    def __init__(
        self, lc: LinearController, fits, rng: np.random.Generator, draws: int, rows, shaping
    ):
        self.lc, self.model, self.fits, self.shaping = lc, lc.model, fits, shaping
        self.P0 = lc.plant_response(self.model.G)
        self.N = lc.nominal_gain(self.P0)
        #: the model's own cost on the profile: the rises' reference
        self.J0 = float(lc.cost(self.P0, *shaping))
        self.point: dict = {}
        self.samples: dict = {}
        self.params: dict = {}
        self._channel_costs: dict = {}
        m = self.model
        for i in range(m.G.shape[0]):
            usable = [j for j in range(m.G.shape[1]) if _usable_at(m, fits, i, j)]
            joint = _row_draws(m, fits, i, usable, rows, rng, draws)
            for j in usable:
                e, fit = m.G[i, j], fits[i][j]
                self.point[i, j] = _element(e, fit, fit.rho, fit.alpha_p, fit.dtheta)
                params = joint[j] if joint else _draws(e, fit, rng, draws)
                self.samples[i, j] = [_element(e, fit, *p) for p in params]
                self.params[i, j] = (np.array([fit.rho, fit.alpha_p, fit.dtheta]), params)

    def widened(self, ij, k: float) -> list:
        """Channel ``ij``'s draws moved k times as far from the estimate (the same random
        numbers): draws of the interval at the direction level."""
        mean, params = self.params[ij]
        e, fit = self.model.G[ij], self.fits[ij[0]][ij[1]]
        return [_element(e, fit, *(mean + k * (np.array(p) - mean))) for p in params]

    def response(self, elements: dict) -> np.ndarray:
        P = self.P0.copy()
        for (i, j), e in elements.items():
            P[:, i, j] = self.lc.channel_response(e)
        return P

    def rises(self, sets: list[dict]) -> np.ndarray:
        """The cost rise of each plant in ``sets`` (elements by channel), unstable: +∞."""
        P = np.stack([self.response(s) for s in sets])
        one = {ij for s in sets for ij in s}
        if len(one) == 1 and all(len(s) == 1 for s in sets):  # one channel: a rank-one update
            ((i, j),) = one
            if (i, j) not in self._channel_costs:
                self._channel_costs[i, j] = self.lc.channel_cost(self.P0, i, j, *self.shaping)
            rise = self._channel_costs[i, j](P[:, :, i, j]) / self.J0 - 1.0
        else:
            rise = self.lc.cost(P, *self.shaping) / self.J0 - 1.0
        for n, s in enumerate(sets):
            if not self.lc.stable_with(s, P[n], self.P0, self.N):
                rise[n] = math.inf
        return rise


def _usable_at(model, fits, i: int, j: int) -> bool:
    return model.G[i, j] is not None and fits[i][j] is not None and _usable(fits[i][j])


def _row_draws(model, fits, i, usable, rows, rng, n) -> dict | None:
    """Draws of row ``i``'s usable channels from the row's joint covariance (the
    time-domain fit's ``rows[i]["covariance"]``), per column j a list of (ρ, α_p, Δθ);
    None where the row gives none (a spectral estimate) or it is not finite."""
    row = next((r for r in rows if r.get("output") == model.outputs[i].name), None)
    if not usable or row is None or row.get("covariance") is None:
        return None
    names = row["columns"]
    idx = [names.index(model.inputs[j].name) for j in usable]
    pick = np.concatenate([[3 * k, 3 * k + 1, 3 * k + 2] for k in idx])
    cov = np.array(row["covariance"], dtype=float)[np.ix_(pick, pick)]
    if not np.all(np.isfinite(cov)):
        return None
    mean, keep = [], []
    for j in usable:
        f = fits[i][j]
        mean += [f.rho, f.alpha_p, f.dtheta]
        keep += [True, not f.integrating, True]
    keep = np.array(keep)
    cov = cov * np.outer(keep, keep)  # an integrating channel keeps its pole
    x = rng.multivariate_normal(np.array(mean), cov, size=n, method="eigh")
    return {j: [tuple(r) for r in x[:, 3 * c : 3 * c + 3]] for c, j in enumerate(usable)}


def point_plant(model, fits):
    """The plant estimate: the model with every usable fitted channel replaced."""
    G = model.G
    for i, j, e in model.G:
        fit = fits[i][j]
        if e is not None and fit is not None and _usable(fit):
            G = replace_element(G, i, j, _element(e, fit, fit.rho, fit.alpha_p, fit.dtheta))
    return G


def _usable(fit) -> bool:
    """An estimate whose verdicts were not all withheld by a failed check."""
    if not all(math.isfinite(v) for v in (fit.rho, fit.alpha_p, fit.dtheta)):
        return False
    held = all(v.verdict == INCONCLUSIVE for v in (fit.gain, fit.dynamics, fit.delay))
    return not (held and fit.reason)


def _element(e, fit, rho, alpha_p, dtheta):
    """The plant channel of fitted parameters; an integrating channel keeps its pole."""
    alpha = None if fit.integrating else max(alpha_p, 1e-9 * max(e.alpha, 1e-300))
    return e.mismatched(rho, alpha, max(dtheta, -e.theta), fit.integrating)


def _draws(e, fit, rng, n):
    cov = np.nan_to_num(np.asarray(fit.cov, dtype=float))
    mean = np.array([fit.rho, fit.alpha_p, fit.dtheta])
    if fit.integrating:
        cov = cov.copy()
        cov[1, :] = cov[:, 1] = 0.0
    x = rng.multivariate_normal(mean, cov, size=n, method="eigh")
    return [tuple(row) for row in x]


def _interval(values: np.ndarray) -> tuple[float, float]:
    a = (1.0 - _LEVEL) / 2.0
    v = np.sort(values)
    lo = v[math.floor(a * (v.size - 1))]
    hi = v[math.ceil((1.0 - a) * (v.size - 1))]
    return float(lo), float(hi)


def control_impact(
    lc: LinearController,
    fits,
    shaping,
    threshold: float,
    draws: int = DRAWS,
    seed: int = IMPACT_SEED,
    rows=(),
) -> Impact:
    """The impact of the fitted mismatches ``fits`` (n_out × n_in `ChannelFit` or None).

    Parameters
    ----------
    lc : LinearController
        The model's MPC as a linear controller.
    fits : nested sequence of ChannelFit or None
        A diagnosis's fits (`PMRResult.fits`).
    shaping : (Fr, Fv)
        The operating profile's shaping filters at ``lc.w`` (`OperatingProfile.shaping`).
    threshold : float
        The performance loss that matters (0.1 is +10 % of the MPC's cost).
    draws, seed : int
        Parameter draws per interval and their seed.
    rows : sequence of dict
        A diagnosis's rows (`PMRResult.rows`): where a row gives the joint covariance of
        its channels, they are drawn together.

    Returns
    -------
    Impact

    Examples
    --------
    >>> from mpmkit.detection import estimate_pmr
    >>> from mpmkit.models import wood_berry
    >>> from mpmkit.simulation import ChannelMismatch, Scenario, simulate
    >>> model = wood_berry()  # XB/S gain ×1.6: beyond its band (×0.84 … ×1.27)
    >>> sc = Scenario("s", (ChannelMismatch("XB", "S", gain=1.6),))
    >>> rec = simulate(model, sc, duration=2000, seed=2, noise={"XD": 0.01, "XB": 0.005})
    >>> pmr = estimate_pmr(rec)
    >>> from mpmkit.control import MPC
    >>> from mpmkit.relevance import OperatingProfile, frequency_grid
    >>> lc = LinearController.of(MPC(model, rec.tuning), frequency_grid(512))
    >>> shaping = OperatingProfile().resolve(model, 40).shaping(model, lc.w)
    >>> imp = control_impact(lc, pmr.fits, shaping, 0.1, rows=pmr.rows)
    >>> imp.channel("XB", "S").verdict, imp.channel("XD", "R").verdict
    ('matters', 'harmless')
    """
    rng = np.random.default_rng(seed)
    plants = _Plants(lc, fits, rng, draws, rows, shaping)
    point_all = plants.rises([plants.point])[0]
    joint = [{ij: s[n] for ij, s in plants.samples.items()} for n in range(draws)]
    all_draws = plants.rises(joint) if joint and plants.samples else np.zeros(1)
    whole = relevance_verdict(*_interval(all_draws), threshold)
    if whole == MATTERS and not any(_decided(fits, ij) for ij in plants.point):
        whole = INCONCLUSIVE
    if whole == MATTERS:
        wide = {ij: plants.widened(ij, WIDEN) for ij in plants.samples}
        sets = [{ij: s[n] for ij, s in wide.items()} for n in range(draws)]
        whole = _confirmed(plants.rises(sets), threshold)
    m = lc.model
    channels = []
    for i, j, e in m.G:
        if e is None:
            continue
        name = (m.outputs[i].name, m.inputs[j].name)
        if (i, j) not in plants.point:
            channels.append(ChannelImpact(*name, INCONCLUSIVE, math.nan, (math.nan, math.nan),
                                          reason="no usable estimate"))  # fmt: skip
            continue
        alone = plants.rises([{(i, j): plants.point[i, j]}])[0]
        samples = plants.rises([{(i, j): s} for s in plants.samples[i, j]])
        lo, hi = _interval(samples)
        rest = {ij: el for ij, el in plants.point.items() if ij != (i, j)}
        without = plants.rises([rest])[0]
        # unstable with and without the correction: nothing to say (∞ − ∞); unstable only
        # with the mismatch: correcting it restores stability, an unbounded recovery
        recovery = (
            math.nan if math.isinf(point_all) and math.isinf(without) else point_all - without
        )
        word = relevance_verdict(lo, hi, threshold)
        if word == MATTERS and not _decided(fits, (i, j)):
            word = INCONCLUSIVE
        if word == MATTERS:  # what the data establish must cost that much on its own
            sure = _established(e, fits[i][j])
            if not plants.rises([{(i, j): sure}])[0] > threshold:
                word = INCONCLUSIVE
        if word == MATTERS:
            wide = plants.rises([{(i, j): s} for s in plants.widened((i, j), WIDEN)])
            word = _confirmed(wide, threshold)
        channels.append(ChannelImpact(*name, word, alone, (lo, hi), recovery))
    return Impact(
        threshold, float(point_all), _interval(all_draws), tuple(channels), plants.J0, draws, seed,
        whole,
    )  # fmt: skip


def _established(e, fit):
    """The plant channel of what the fit establishes: each parameter whose word names a
    direction at its fitted value, the others at the model's (paper eq. 11's ρ, α_p, Δθ
    from the static-gain and time-constant ratios)."""
    words = {p: getattr(getattr(fit, p, None), "verdict", "higher") for p in PARTS}
    gain_known = words["gain"] not in UNDECIDED
    delay = fit.dtheta if words["delay"] not in UNDECIDED else 0.0
    if fit.integrating:
        return _element(e, fit, fit.rho if gain_known else 1.0, fit.alpha_p, delay)
    alpha = fit.alpha_p if words["dynamics"] not in UNDECIDED else e.alpha
    static = fit.rho * e.alpha / fit.alpha_p if gain_known else 1.0
    return _element(e, fit, static * alpha / e.alpha, alpha, delay)


def _decided(fits, ij) -> bool:
    """Whether the channel's fit names a direction beyond its band (mismatch ``yes``)."""
    return getattr(fits[ij[0]][ij[1]], "mismatch", YES) == YES


def _confirmed(wide: np.ndarray, threshold: float) -> str:
    """``matters`` when the widened draws' lower 2.5 % still lie beyond the threshold."""
    return MATTERS if _interval(wide)[0] > threshold else INCONCLUSIVE
