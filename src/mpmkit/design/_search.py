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

The design aims 2.5 % under each standard deviation (`AIM`), so that a fresh draw or a
plant other than the hypothesis still keeps within 1.05×.

Every candidate on every CV is one component with its own squared scale q ≥ 0 (any sum of
them on a CV is allowed), and the information M(q) = M_v + Σ q_n M_n is linear in q. A
parameter is decidable after ``hours`` when its bound's variance cᵀM(q)⁻¹c is below the
value that just clears its gap, a linear matrix inequality by the Schur complement; so
whether a set of parameters can all be decided within the budgets is a convex (semidefinite)
feasibility problem, the classical convex form of optimal input design, solved by Clarabel
through CVXPY. The set is grown greedily, easiest parameter first; with the set held, the
variances of the rest relative to the paper dither's are minimised, which shortens the hours
to decide them. Components under 2 % of their CV's excitation are then dropped (under less,
if that loses a verdict: `decidable_verdicts`). Each candidate's information is the mean of several
independent draws (`ClosedLoopInformation.basis`), which keeps the search from leaning on one
draw's luck; a fresh draw still moves a borderline parameter by a few per cent.
"""

from __future__ import annotations

import itertools
import math
import warnings
from dataclasses import dataclass, replace

import cvxpy as cp
import numpy as np

from mpmkit.design._predict import (
    Basis,
    ClosedLoopInformation,
    ExcitationCost,
    Prediction,
    paper_dither,
)
from mpmkit.detection import decidable_verdicts, parameter_gradients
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

    Examples
    --------
    The search solves a semidefinite programme per step (seconds to a minute):

    >>> from mpmkit.models import wood_berry
    >>> noise = {"XD": 0.03, "XB": 0.015}
    >>> cli = ClosedLoopInformation(wood_berry(), noise=noise, duration=1440.0)
    >>> design = design_excitation(cli, hours=24.0)  # doctest: +SKIP
    >>> design.prediction.decidable >= design.paper.decidable  # doctest: +SKIP
    True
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


def _targets(cli: ClosedLoopInformation, hours: float, bases: list[Basis], paper: Prediction):
    """Every parameter the plant hypothesis leaves visible, as (row, u, paper ratio, key):
    its bound's interval after ``hours`` clears the gap when uᵀM̃⁻¹u ≤ 1, M̃ the row's
    information (basis length) scaled by ``_scales``; the paper ratio is the paper
    dither's half-width over the gap (``paper``: its prediction after ``hours``). The
    threshold comes from the information of all candidates together, where every
    parameter is seen."""
    ref_info = cli.information([(b, 1.0) for b in bases])
    ref = {(b.output, b.input): b for b in cli.bounds(ref_info, hours)}
    pap = {(b.output, b.input): b for b in paper.bounds}
    scales = _scales(ref_info)
    out = []
    for i, rows in parameter_gradients(cli.model, cli.plant, cli.duration, cli.tol).items():
        Ms = ref_info[i] / np.outer(scales[i], scales[i])
        for o, u_name, part, c in rows:
            if (o, u_name) not in ref:
                continue  # a CV without a noise level: every parameter known exactly
            if cli.truth[(o, u_name)][part] is None:
                continue  # no record can see it: `none` and `inconclusive` are both right
            half, gap = ref[(o, u_name)].margin[part]
            if not (gap > 0 and math.isfinite(half) and half > 0):
                continue
            v = c / scales[i]
            q = float(v @ np.linalg.lstsq(Ms, v, rcond=None)[0])
            if not q > 0:
                continue
            ph, pg = pap[(o, u_name)].margin[part]
            ratio = ph / pg if math.isfinite(ph) else math.inf
            out.append((i, v / math.sqrt(q * (gap / half) ** 2), ratio, (o, u_name, part)))
    return sorted(out, key=lambda t: t[2]), scales


def _scales(info: dict[int, np.ndarray]) -> dict[int, np.ndarray]:
    return {i: np.sqrt(np.where(np.diag(m) > 0, np.diag(m), 1.0)) for i, m in info.items()}


def _lmi(M, u, corner):
    """[[M, u], [uᵀ, corner]] ⪰ 0, which is uᵀM⁻¹u ≤ corner (Schur complement)."""
    col = cp.reshape(u, (-1, 1), order="C")
    blk = cp.bmat([[M, col], [col.T, cp.reshape(corner, (1, 1), order="C")]])
    return (blk + blk.T) / 2 >> 0


#: The design aims at this share of each budget's variance (2.5 % under on the standard
#: deviations): a fresh draw, or a plant other than the hypothesis, moves a CV's standard
#: deviation by a few per cent (the mill's JT by up to 4 % at the paper scenario).
AIM = 0.95

#: A kept parameter's variance may reach this share of the one that just decides it: a
#: fresh draw moves a borderline variance by up to about 8 % (Wood–Berry, drift scenario).
MARGIN = 0.9


def _convex_split(cli, hours, bases, limits, paper, score_of, say) -> np.ndarray | None:
    """The κ² split that makes the most parameters decidable after ``hours`` (``limits``:
    (V, W, CV limits, MV limits) of `_scale_to_budget`).

    The information M(q) = M_v + Σ q_n M_n is linear in the squared scales q and so are
    the budgets; "the bound decides parameter k" is cᵀM(q)⁻¹c ≤ t_k, a linear matrix
    inequality by the Schur complement, so whether a set of parameters can all be decided
    within the budgets is a convex feasibility problem (a semidefinite programme; the
    classical convex form of optimal input design). The set is grown greedily, easiest
    first (by the paper dither's half-width over its gap): a parameter is kept when the set
    with it is still feasible with `MARGIN` to spare. Then, the kept set held decidable, the
    rest's variances relative to the paper dither's are minimised, which shortens the hours
    to decide them (if that solve fails, the last feasible split of the growth is kept).
    Returns None when no parameter can be targeted or the solver finds no split at all.
    """
    V, W, lim_cv, lim_mv = limits
    targets, scales = _targets(cli, hours, bases, paper)
    n = len(bases)
    if not targets:
        return None
    q = cp.Variable(n, nonneg=True)
    M = {}
    for i in {t[0] for t in targets}:
        S = np.outer(scales[i], scales[i])
        p = S.shape[0]
        A = np.stack([b.info[i] / S for b in bases]).reshape(n, p * p)
        M[i] = cli.noise_basis.info[i] / S + cp.reshape(A.T @ q, (p, p), order="C")
    budget = [V.T @ q <= lim_cv, W.T @ q <= lim_mv]
    on = [cp.Parameter(nonneg=True, value=0.0) for _ in targets]
    lam = cp.Variable(nonneg=True)
    lmis = [_lmi(M[i], w * u, lam) for (i, u, _, _), w in zip(targets, on, strict=True)]
    kept, best = _greedy(targets, on, lam, q, cp.Problem(cp.Minimize(lam), budget + lmis))
    rest = [k for k, t in enumerate(targets) if k not in kept and math.isfinite(t[2])]
    cons = [_lmi(M[targets[k][0]], targets[k][1], MARGIN) for k in kept]
    goal = cp.Minimize(0)
    if rest:
        s = cp.Variable(len(rest), nonneg=True)
        cons += [_lmi(M[targets[k][0]], targets[k][1], s[m]) for m, k in enumerate(rest)]
        goal = cp.Minimize(np.array([1.0 / targets[k][2] ** 2 for k in rest]) @ s)
    if _solve(cp.Problem(goal, budget + cons)) and q.value is not None:
        best = np.clip(q.value, 0.0, None)
    if best is not None:
        say(f"{len(kept)} parameters decidable together, {score_of(best)[0]} verdicts")
    return best


def _greedy(targets, on, lam, q, problem) -> tuple[set[int], np.ndarray | None]:
    """The parameters decidable together, grown in the order of ``targets`` (each kept when
    the set with it is still feasible), and the split of the last feasible solve."""
    kept: set[int] = set()
    best = None
    for k in range(len(targets)):
        on[k].value = 1.0
        if _solve(problem) and lam.value is not None and lam.value <= MARGIN:
            kept.add(k)
            best = np.clip(q.value, 0.0, None)
        else:
            on[k].value = 0.0
    return kept, best


def _solve(problem) -> bool:
    """Solve with Clarabel; an inaccurate optimum is accepted (the split is checked by its
    count afterwards), a failure is "infeasible"."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            problem.solve(solver="CLARABEL")
    except cp.error.SolverError:
        return False
    return problem.status in ("optimal", "optimal_inaccurate")


def _score(cli: ClosedLoopInformation, hours: float, bases: list[Basis]):
    """q ↦ (verdicts decidable after ``hours``, −Σ log(half-width / gap) over the
    parameters still undecided): the count, ties broken towards deciding the rest sooner."""

    def score(q: np.ndarray) -> tuple[int, float]:
        parts = [(b, math.sqrt(x)) for b, x in zip(bases, q, strict=True) if x > 0]
        bounds = cli.bounds(cli.information(parts), hours)
        rest = 0.0
        for b in bounds:
            for p in PARTS:
                half, gap = b.margin[p]
                if cli.truth[(b.output, b.input)][p] is not None and gap > 0 and half > gap:
                    rest -= math.log(half / gap) if math.isfinite(half) else 50.0
        return decidable_verdicts(bounds, cli.truth), rest

    return score


def _scale_to_budget(w, V, W, limits_cv, limits_mv) -> float:
    """The largest t with Σ t w_c V_c ≤ limit on every CV and MV (inf if unbounded)."""
    t = math.inf
    for load, lim in ((w @ V, limits_cv), (w @ W, limits_mv)):
        with np.errstate(divide="ignore"):
            r = np.where(load > 0, lim / np.where(load > 0, load, 1.0), np.inf)
        t = min(t, float(r.min()))
    return t


#: Largest CV or move budget, × the paper dither's standard deviation (beyond, the
#: excitation would dwarf the operation it is meant to leave alone).
MAX_BUDGET = 1e3


def _check_budgets(**budgets: float) -> None:
    for name, b in budgets.items():
        if not (math.isfinite(b) and 0 < b <= MAX_BUDGET):
            raise SettingsError(
                f"{name}={b!r}: a multiple of the paper dither's, from 0 to {MAX_BUDGET:g}",
                parameter=name,
            )


def design_excitation(
    cli: ClosedLoopInformation,
    hours: float,
    cv_budget: float = 1.0,
    move_budget: float = 1.0,
    exclude: tuple[tuple[float | str, float | str], ...] = (),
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
    progress : callable, optional
        Called with a short text at each step.

    Returns
    -------
    Design
        The recipe found, its prediction beside the paper dither's, the budgets and what
        stays out of reach.

    Examples
    --------
    >>> from mpmkit.models import wood_berry
    >>> noise = {"XD": 0.03, "XB": 0.015}
    >>> cli = ClosedLoopInformation(wood_berry(), noise=noise, duration=1440.0)
    >>> design = design_excitation(cli, hours=24.0, cv_budget=4.0)  # doctest: +SKIP
    >>> print(design.recipe.to_toml())  # doctest: +SKIP
    """
    _check_budgets(cv_budget=cv_budget, move_budget=move_budget)
    model = cli.model
    say = progress or (lambda text: None)
    paper = paper_dither(model, cli.noise)
    paper_pred = cli.predict(paper, hours)
    p_bases = cli.bases(paper)
    ref_cv = sum(b.cv_var for b in p_bases)
    ref_mv = sum(b.move_var for b in p_bases)
    lim_cv = AIM * cv_budget**2 * ref_cv
    lim_mv = AIM * move_budget**2 * ref_mv
    cvs = list(paper.signals)
    amp = {cv: s.amplitude for cv, _, s in paper.components()}
    cands = _candidates(cli, exclude)
    say(f"{len(cands)} candidate signals × {len(cvs)} set-points: closed-loop runs")
    keys = [(cv, c) for cv in cvs for c in range(len(cands))]
    bases = [cli.basis(cv, _signal(*cands[c], amp[cv], exclude), c) for cv, c in keys]
    V = np.array([b.cv_var for b in bases])  # (n_components, ny)
    W = np.array([b.move_var for b in bases])  # (n_components, nu)
    q = _split(cli, hours, bases, keys, len(cands), (V, W, lim_cv, lim_mv), paper_pred, say)
    kappa = _within_travel(model, bases, np.sqrt(q), paper_pred.cost, move_budget)
    signals: dict[str, list[SetpointSignal]] = {}
    for (cv, c), k in zip(keys, kappa, strict=True):
        if k > 0:
            signals.setdefault(cv, []).append(_signal(*cands[c], float(k * amp[cv]), exclude))
    table = dict(zip(keys, bases, strict=True))
    budgets = (cv_budget, move_budget)
    recipe, pred = _designed_recipe(cli, hours, signals, budgets, paper_pred)
    unreachable = _unreachable(cli, hours, table, lim_cv, lim_mv, pred)
    return Design(recipe, pred, paper_pred, cv_budget, move_budget, unreachable, len(cands))


def _designed_recipe(
    cli: ClosedLoopInformation,
    hours: float,
    signals: dict[str, list[SetpointSignal]],
    budgets: tuple[float, float],
    paper_pred: Prediction,
) -> tuple[ExcitationRecipe, Prediction]:
    """The recipe of ``signals``, with how it came about (``budgets``: the CV and move
    budgets), and its prediction after ``hours``."""
    cv_budget, move_budget = budgets
    recipe = ExcitationRecipe(
        {cv: tuple(c) for cv, c in signals.items()},
        name="designed excitation",
        description=(
            f"designed for {hours:g} h on model {cli.model.name} at plant hypothesis "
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
    return recipe, replace(pred, excitation=recipe)  # the provenance: not the signal


def _split(cli, hours, bases, keys, n_shapes, limits, paper: Prediction, say) -> np.ndarray:
    """The squared scales of the design: the convex split (`_convex_split`), else the best
    single signal, with the solver's dust dropped (least first: a small component can carry
    a borderline verdict). ``limits``: (V, W, CV limits, MV limits) of `_scale_to_budget`."""
    V, W, lim_cv, lim_mv = limits
    say("convex search of the split (a semidefinite programme per step)")
    score = _score(cli, hours, bases)
    best_q = _convex_split(cli, hours, bases, limits, paper, score, say)
    if best_q is None or not np.any(best_q > 0):
        say("the convex search found no split: the best single signal instead")
        best_q = _best_single(keys, n_shapes, V, W, lim_cv, lim_mv, score)
    cvs = list(dict.fromkeys(cv for cv, _ in keys))
    for share in (0.02, 0.005, 0.001, 1e-6):
        q = _pruned(best_q, keys, cvs, V, W, lim_cv, lim_mv, share)
        if score(q) >= score(best_q):
            break
    return q


def _within_travel(model, bases, kappa, paper_cost: ExcitationCost, move_budget: float):
    """``kappa`` scaled down if the mix's travel per hour exceeds ``move_budget`` × the
    paper dither's on any MV (travel is not quadratic in the amplitudes: it is measured on
    the mixed run)."""
    du = sum(k * b.du for b, k in zip(bases, kappa, strict=True))
    y = sum(k * b.y for b, k in zip(bases, kappa, strict=True))
    cost = ExcitationCost.of(model, du, y)
    over = max(
        cost.travel[v] / (move_budget * paper_cost.travel[v])
        for v in cost.travel
        if paper_cost.travel[v] > 0
    )
    return kappa / over if over > 1 else kappa


def _best_single(keys, n_shapes, V, W, lim_cv, lim_mv, score) -> np.ndarray:
    """The one candidate signal, on every CV at once and scaled onto the budget edge, that
    decides the most (the fallback when the solver finds no split)."""
    best, best_score = np.zeros(len(keys)), (-1, -math.inf)
    for c in range(n_shapes):
        w = np.array([1.0 if kc == c else 0.0 for _, kc in keys])
        t = _scale_to_budget(w, V, W, lim_cv, lim_mv)
        if t > 0 and math.isfinite(t) and (sc := score(t * w)) > best_score:
            best, best_score = t * w, sc
    return best


def _pruned(q, keys, cvs, V, W, lim_cv, lim_mv, share: float = 0.02) -> np.ndarray:
    """``q`` without components under ``share`` of their CV's excitation variance, scaled
    back onto the budget edge."""
    keep = np.zeros(len(keys), dtype=bool)
    for cv in cvs:
        idx = [n for n, (x, _) in enumerate(keys) if x == cv]
        tot = sum(q[n] for n in idx)
        for n in idx:
            keep[n] = tot > 0 and q[n] > share * tot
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
    """A frequency in rad per the model's time unit, written with its unit in 4 significant
    digits, rounded down (the top edge is the Nyquist frequency: rounded up, every run of
    the recipe would warn that its band reaches above it)."""
    w = float(w)
    if w > 0:
        step = 10.0 ** (math.floor(math.log10(w)) - 3)
        w = math.floor(w / step * (1 + 1e-12)) * step  # 1e-12: a power of ten stays whole
    return f"{w:.4g}rad/{model.time_unit}"
