"""Design a set-point excitation that decides the most verdicts in given hours, within budgets.

Candidates per CV set-point: white noise, PRBS with holds from 2 samples to a 50th of the
run, and flat multisine bands on a logarithmic grid (excluded bands left out of each). The
excitation's cost and information are quadratic in the amplitudes (`ClosedLoopInformation`),
so for a choice of signal per CV the budgets are linear constraints on the squared scales
κ_c² and the bound of any split is a few small inverses:

- CV standard deviation (the excitation's own effect) ≤ ``cv_budget`` × the paper dither's,
  per CV;
- per MV, the standard deviation of the moves ≤ ``move_budget`` × the paper dither's; the
  travel per hour is checked on the mixed run and the amplitudes scaled down if over.

For a choice of signals the split is searched over directions on the simplex of κ², each
scaled to the largest feasible size; the choice of signals by coordinate ascent over the CVs.
The objective is the number of verdicts decidable after ``hours`` (`decidable_verdicts`),
ties broken by the parameters still undecided: Σ min(0, log(gap / half-width)), which also
shortens the hours to decide the rest.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, replace

import numpy as np

from mpmkit.design._predict import (
    Basis,
    ClosedLoopInformation,
    ExcitationCost,
    Prediction,
    paper_dither,
)
from mpmkit.detection import decidable_verdicts
from mpmkit.errors import SettingsError
from mpmkit.simulation import ExcitationRecipe, SetpointSignal

__all__ = ["Design", "design_excitation"]

PARTS = ("gain", "dynamics", "delay")


@dataclass(frozen=True)
class Design:
    """A designed excitation, its prediction beside the paper dither's, and what no
    searched input within the budgets can decide in the hours.

    ``unreachable``: (output, input, part) → (best half-width any single searched signal
    reaches within the budgets, the gap it must clear, hours that signal needs, the
    budget that binds it).
    """

    recipe: ExcitationRecipe
    prediction: Prediction
    paper: Prediction
    cv_budget: float
    move_budget: float
    unreachable: dict[tuple[str, str, str], tuple[float, float, float, str]]
    candidates: int


def _candidates(cli: ClosedLoopInformation, exclude) -> list[tuple[str, dict]]:
    """(family, settings) of the searched signals for runs of cli.n samples."""
    m = cli.model
    ts, n = m.sample_time, cli.n
    out: list[tuple[str, dict]] = []
    if not exclude:
        out.append(("white", {}))
        for h in (2, 3, 6, 12, 30, 60, 180, 360, 720):
            if h <= n // 50:
                out.append(("prbs", {"hold": h}))
    w_lo = 2 * math.pi / (n * ts) * 20
    w_hi = math.pi / ts
    edges = np.geomspace(w_lo, w_hi, 8)
    for a, b in itertools.pairwise(edges):
        out.append(("multisine", {"band": (_freq(a, m), _freq(b, m))}))
    for b in edges[2:-1]:
        out.append(("multisine", {"band": (_freq(edges[0] / 20, m), _freq(b, m))}))
    if exclude:
        out.append(("multisine", {}))
    return out


def _signal(family: str, settings: dict, amplitude: float, exclude) -> SetpointSignal:
    if family in ("white", "prbs"):
        return SetpointSignal(family, amplitude, **settings)  # type: ignore[arg-type]
    return SetpointSignal(family, amplitude, exclude=tuple(exclude), **settings)  # type: ignore[arg-type]


class _Objective:
    """The design objective on the squared scales q (one per candidate component).

    ``count``: verdicts decidable after ``hours``; ``smooth``: the same count with each
    parameter's step softened to a logistic in log(half-width / gap) (slope ``beta``), which
    the search climbs; parameters no record can see are left out.
    """

    def __init__(
        self, cli: ClosedLoopInformation, hours: float, bases: list[Basis], beta: float = 4.0
    ) -> None:
        self.cli, self.hours, self.bases, self.beta = cli, hours, bases, beta
        self.truth = cli.truth

    def bounds(self, q: np.ndarray):
        parts = [(b, math.sqrt(x)) for b, x in zip(self.bases, q, strict=True) if x > 0]
        return self.cli.bounds(self.cli.information(parts), self.hours)

    def count(self, q: np.ndarray) -> int:
        return decidable_verdicts(self.bounds(q), self.truth)

    def smooth(self, q: np.ndarray) -> float:
        total = 0.0
        for b in self.bounds(q):
            t = self.truth[(b.output, b.input)]
            for p in PARTS:
                if t[p] is None:
                    continue
                half, gap = b.margin[p]
                if gap <= 0 or not math.isfinite(half) or half <= 0:
                    continue
                x = self.beta * math.log(half / gap)
                total += 1.0 / (1.0 + math.exp(min(x, 50.0)))
        return total


def _climb(obj: _Objective, q0: np.ndarray, V, W, lim_cv, lim_mv, iters: int = 60) -> np.ndarray:
    """Coordinate pattern search on log q, every point rescaled onto the budget edge: each
    component's share up or down by a factor, kept when the smooth count rises."""
    q = q0.copy()
    best = obj.smooth(q)
    step = 4.0
    seed_share = 0.05 * float(q.max()) / max(len(q), 1)
    for _ in range(iters):
        moved = False
        for n in np.argsort(-q):
            for f in (step, 1 / step):
                trial = q.copy()
                trial[n] = trial[n] * f if trial[n] > 0 else (seed_share if f > 1 else 0.0)
                t = _scale_to_budget(trial, V, W, lim_cv, lim_mv)
                if not (t > 0 and math.isfinite(t)):
                    continue
                trial = trial * t
                s = obj.smooth(trial)
                if s > best + 1e-6:
                    q, best, moved = trial, s, True
                    break
        if not moved:
            if step < 1.2:
                break
            step = math.sqrt(step)
    return q


def _scale_to_budget(w, V, W, limits_cv, limits_mv) -> float:
    """The largest t with Σ t w_c V_c ≤ limit on every CV and MV (inf if unbounded)."""
    t = math.inf
    for load, lim in ((w @ V, limits_cv), (w @ W, limits_mv)):
        with np.errstate(divide="ignore"):
            r = np.where(load > 0, lim / np.where(load > 0, load, 1.0), np.inf)
        t = min(t, float(r.min()))
    return t


def design_excitation(
    cli: ClosedLoopInformation,
    hours: float,
    cv_budget: float = 1.0,
    move_budget: float = 1.0,
    exclude: tuple[tuple[float | str, float | str], ...] = (),
    n_starts: int = 3,
    progress=None,
) -> Design:
    """Search the excitation that decides the most verdicts after ``hours`` (see module).

    Parameters
    ----------
    cli : ClosedLoopInformation
        The closed loop, plant hypothesis, noise and basis length.
    hours : float
        The test length the design is for.
    cv_budget, move_budget : float
        Multiples of the paper dither's CV standard deviation and MV move standard
        deviation and travel per hour (`paper_dither`), per variable.
    exclude : tuple of (low, high)
        Frequency bands the set-points must not excite (`parse_frequency` forms); only
        band-limited multisines are searched then.
    n_starts : int
        Local searches, from the best single-shape excitations.
    progress : callable, optional
        Called with a short text at each step.
    """
    for name, b in (("cv_budget", cv_budget), ("move_budget", move_budget)):
        if not (math.isfinite(b) and b > 0):
            raise SettingsError(f"{name}={b!r} must be a positive number", parameter=name)
    model = cli.model
    say = progress or (lambda text: None)
    paper = paper_dither(model, cli.noise)
    paper_pred = cli.predict(paper, hours)
    p_bases = cli.bases(paper)
    ref_cv = sum(b.cv_var for b in p_bases)
    ref_mv = sum(b.move_var for b in p_bases)
    lim_cv = cv_budget**2 * ref_cv
    lim_mv = move_budget**2 * ref_mv
    cvs = list(paper.signals)
    amp = {cv: s.amplitude for cv, _, s in paper.components()}
    cands = _candidates(cli, exclude)
    say(f"{len(cands)} candidate signals × {len(cvs)} set-points: closed-loop runs")
    keys = [(cv, c) for cv in cvs for c in range(len(cands))]
    bases = [cli.basis(cv, _signal(*cands[c], amp[cv], exclude), c) for cv, c in keys]
    V = np.array([b.cv_var for b in bases])  # (n_components, ny)
    W = np.array([b.move_var for b in bases])  # (n_components, nu)
    obj = _Objective(cli, hours, bases)
    best_q = _best_split(obj, keys, len(cands), V, W, lim_cv, lim_mv, n_starts, say)
    q = _pruned(best_q, keys, cvs, V, W, lim_cv, lim_mv)
    kappa = np.sqrt(q)
    # travel per hour is not quadratic: measure it on the mixed run and scale down if over
    du = sum(k * b.du for b, k in zip(bases, kappa, strict=True))
    y = sum(k * b.y for b, k in zip(bases, kappa, strict=True))
    cost = ExcitationCost.of(model, du, y)
    over = max(
        cost.travel[v] / (move_budget * paper_pred.cost.travel[v])
        for v in cost.travel
        if paper_pred.cost.travel[v] > 0
    )
    if over > 1:
        kappa = kappa / over
    signals: dict[str, list[SetpointSignal]] = {}
    for (cv, c), k in zip(keys, kappa, strict=True):
        if k > 0:
            signals.setdefault(cv, []).append(_signal(*cands[c], float(k * amp[cv]), exclude))
    table = dict(zip(keys, bases, strict=True))
    recipe = ExcitationRecipe(
        {cv: tuple(c) for cv, c in signals.items()},
        name="designed excitation",
        description=(
            f"designed for {hours:g} h on model {model.name} at plant hypothesis "
            f"{cli.scenario.name!r}, within {cv_budget:g}× the paper dither's CV std and "
            f"{move_budget:g}× its MV move std and travel per hour"
        ),
    )
    pred = cli.predict(recipe, hours)
    recipe = replace(
        recipe,
        design={
            "hours": hours,
            "cv_budget": cv_budget,
            "move_budget": move_budget,
            "plant_hypothesis": cli.scenario.name,
            "noise": cli.noise,
            "predicted_decidable": f"{pred.decidable} of {pred.total}",
            "paper_dither_decidable": f"{paper_pred.decidable} of {paper_pred.total}",
        },
    )
    pred = replace(pred, excitation=recipe)  # the provenance does not change the signal
    unreachable = _unreachable(cli, hours, table, lim_cv, lim_mv, pred)
    return Design(recipe, pred, paper_pred, cv_budget, move_budget, unreachable, len(cands))


def _best_split(obj, keys, n_shapes, V, W, lim_cv, lim_mv, n_starts, say) -> np.ndarray:
    """The κ² split with the most decidable verdicts: pattern searches from the
    ``n_starts`` best single shapes (each on every CV at once, on the budget edge)."""
    starts = []
    for c in range(n_shapes):
        w = np.array([1.0 if kc == c else 0.0 for _, kc in keys])
        t = _scale_to_budget(w, V, W, lim_cv, lim_mv)
        if t > 0 and math.isfinite(t):
            starts.append(t * w)
    ranked = sorted(starts, key=obj.smooth, reverse=True)[: max(n_starts, 1)]
    best_q, best = ranked[0], (-1, -math.inf)
    for k, q0 in enumerate(ranked):
        q = _climb(obj, q0, V, W, lim_cv, lim_mv)
        score = (obj.count(q), obj.smooth(q))
        say(f"search {k + 1}/{len(ranked)}: {score[0]} decidable (smooth {score[1]:.2f})")
        if score > best:
            best_q, best = q, score
    return best_q


def _pruned(q, keys, cvs, V, W, lim_cv, lim_mv) -> np.ndarray:
    """``q`` without components under 2 % of their CV's excitation variance, scaled back
    onto the budget edge."""
    keep = np.zeros(len(keys), dtype=bool)
    for cv in cvs:
        idx = [n for n, (x, _) in enumerate(keys) if x == cv]
        tot = sum(q[n] for n in idx)
        for n in idx:
            keep[n] = tot > 0 and q[n] > 0.02 * tot
    q = np.where(keep, q, 0.0)
    t = _scale_to_budget(q, V, W, lim_cv, lim_mv)
    return q * (t if math.isfinite(t) else 1.0)


def _unreachable(cli, hours, table, lim_cv, lim_mv, pred):
    """Parameters the design leaves undecided that no single searched signal within the
    budgets decides either: the best half-width reached, and what binds it."""
    open_ = [
        (b.output, b.input, p)
        for b in pred.bounds
        for p in PARTS
        if not b.decidable[p] and pred.truth[(b.output, b.input)][p] is not None
    ]
    if not open_:
        return {}
    best: dict = {}
    for (cv, _c), basis in table.items():
        V, W = basis.cv_var[None, :], basis.move_var[None, :]
        t = _scale_to_budget(np.ones(1), V, W, lim_cv, lim_mv)
        if not (t > 0 and math.isfinite(t)):
            continue
        binding = _binding(cli.model, basis, t, lim_cv, lim_mv)
        bounds = {
            (b.output, b.input): b
            for b in cli.bounds(cli.information([(basis, math.sqrt(t))]), hours)
        }
        for key in open_:
            half, gap = bounds[key[:2]].margin[key[2]]
            if key not in best or half < best[key][0]:
                need = hours * (half / gap) ** 2 if gap > 0 and math.isfinite(half) else math.inf
                best[key] = (half, gap, need, f"{cv} {basis.signal.family}: {binding}")
    return {k: v for k, v in best.items() if v[0] >= v[1]}


def _binding(model, basis: Basis, t: float, lim_cv, lim_mv) -> str:
    cv_use = t * basis.cv_var / np.where(lim_cv > 0, lim_cv, np.inf)
    mv_use = t * basis.move_var / np.where(lim_mv > 0, lim_mv, np.inf)
    if cv_use.max() >= mv_use.max():
        return f"{model.outputs[int(cv_use.argmax())].name} CV budget binds"
    return f"{model.inputs[int(mv_use.argmax())].name} move budget binds"


def _freq(w: float, model) -> str:
    """A frequency in rad per the model's time unit, written with its unit."""
    return f"{float(w):.4g}rad/{model.time_unit}"
