"""Time-domain PMR estimate: exact on clean data, calibrated intervals under noise in closed loop.

The truth here is a plant written by hand (an `Element` with chosen gain, pole and delay) in
a proportional feedback loop coded in the test, not the project's simulator or MPC.
"""

import math
import warnings

import numpy as np
import pytest

from mpmkit.detection import Tolerances, pole_limit
from mpmkit.detection._estimate import ChannelEstimate
from mpmkit.detection._verdicts import judge
from mpmkit.detection.timedomain import (
    RowData,
    _fit,
    _linalg,
    _model,
    _optimize,
    _profiles,
    fit_row,
    response,
    row_fisher,
)
from mpmkit.models import Element

TS = 1.0
MODEL = Element.fotd(gain=2.0, time_constant=8.0, delay=3.0)
# the plant: gain ×1.25, time constant ×0.8, delay +1.4 samples
PLANT = Element.fotd(gain=2.5, time_constant=6.4, delay=4.4)


def closed_loop(plant: Element, n: int, seed: int, noise: float, ar: float = 0.0):
    """u_n = r_n − K y_meas,n with white set-point dither; y_meas = plant output + noise."""
    rng = np.random.default_rng(seed)
    d = plant.discretize(TS)
    r = rng.standard_normal(n)
    e = rng.standard_normal(n) * noise
    v = np.zeros(n)
    for k in range(n):  # AR(1) measurement noise (white when ar = 0)
        v[k] = (ar * v[k - 1] if k else 0.0) + e[k]
    u, y = np.zeros(n), np.zeros(n)
    x = 0.0
    for k in range(n):
        y[k] = x + v[k]
        u[k] = r[k] - 0.15 * y[k]
        u0 = u[k - d.d] if k - d.d >= 0 else 0.0
        u1 = u[k - d.d - 1] if k - d.d - 1 >= 0 else 0.0
        x = d.a * x + d.b0 * u0 + d.b1 * u1
    return u[:, None], y


def fit(u, y, element=MODEL):
    return fit_row([element], [0], RowData([u], [y], 0), TS, [element.alpha == 0.0])


def truth_of(plant=PLANT, model=MODEL):
    return plant.k / model.k, plant.alpha, plant.theta - model.theta


def test_clean_closed_loop_data_give_the_plant_exactly():
    u, y = closed_loop(PLANT, 600, seed=1, noise=0.0)
    f = fit(u, y)
    rho, alpha, dth = truth_of()
    # noise-free data in the fitted form: the cost goes to round-off and the fit stops on
    # least_squares xtol 1e-10 (`_refine`): 1e-6 leaves margin for the delay's refinement
    np.testing.assert_allclose([f.rho[0], f.alpha[0], f.dtheta[0]], [rho, alpha, dth], rtol=1e-6)


def test_fractional_delay_interval_at_the_bound_stays_honest():
    """Plant and model without delay: Δθ ≥ 0 is a bound; the interval must start there."""
    model = Element.fotd(2.0, 8.0, 0.0)
    u, y = closed_loop(model, 800, seed=2, noise=0.3)
    f = fit(u, y, element=model)
    lo, hi = f.delay_ci[0]
    assert lo == 0.0 and hi > 0.0


@pytest.mark.parametrize("ar", [0.0, 0.8], ids=["white", "ar1"])
def test_95_percent_intervals_cover_the_truth_about_95_percent_of_the_time(ar):
    """Coverage of gain ratio, time-constant ratio and delay difference over 150 seeds.

    Intervals 1.5 times too wide would cover 99.7 %, 1.5 times too narrow 81 % (measured
    on these seeds: 98.7–100 % and 80–85 %); per parameter in [0.89, 0.99] and pooled over
    the three in [0.92, 0.985] tells either apart from 95 %.
    """
    tol = Tolerances()
    K, tau = PLANT.static_gain / MODEL.static_gain, PLANT.time_constant / MODEL.time_constant
    dth = PLANT.theta - MODEL.theta
    hits = np.zeros(3)
    n_seeds = 150
    for seed in range(n_seeds):
        u, y = closed_loop(PLANT, 500, seed=100 + seed, noise=0.5, ar=ar)
        f = fit(u, y)
        est = ChannelEstimate(
            False, f.rho[0], f.alpha[0], f.dtheta[0], f.cov[0], delay_ci=f.delay_ci[0]
        )
        c = judge(MODEL, est, tol, TS)
        for k, (v, true) in enumerate(((c.gain, K), (c.dynamics, tau), (c.delay, dth))):
            hits[k] += v.ci[0] <= true <= v.ci[1]
    coverage = hits / n_seeds
    # 95 % intervals over the seeds: binomial margins (about 3 SDs each way)
    assert np.all((coverage >= 0.89) & (coverage <= 0.99)), coverage
    assert 0.92 <= coverage.mean() <= 0.985, coverage


def test_cramer_rao_bound_matches_the_spread_of_the_estimates():
    """The bound's standard deviation of ρ against the spread over seeds (white noise)."""
    est, bounds = [], []
    for seed in range(40):
        u, y = closed_loop(PLANT, 500, seed=500 + seed, noise=0.5)
        est.append(fit(u, y).rho[0])
        cov = row_fisher([PLANT], [MODEL], [0], RowData([u], [y], 0), TS, [False], 0.5)
        bounds.append(math.sqrt(cov[0, 0, 0]))
    ratio = np.std(est) / np.mean(bounds)
    # an SD from 40 seeds is known to ±11 % (1 SE): 0.7–1.4 is about 3 SEs
    assert 0.7 < ratio < 1.4, ratio


def test_pole_limit_is_where_the_horizon_response_falls_short_by_the_gain_tolerance():
    tol = Tolerances(gain=0.05, horizon_samples=20)
    a = pole_limit(10.0, tol)
    T = 200.0
    # a root of this formula (brentq, default xtol 2e-12 on αT ≈ 0.1): ~1e-11; 1e-9
    assert 1 - (1 - math.exp(-a * T)) / (a * T) == pytest.approx(0.05, rel=1e-9)


def test_corrected_model_removes_the_model_residual(tmp_path):
    """Re-identification: the model's error against the true plant (on the recorded MVs)
    shrinks on every row whose channels take the decided parameters."""
    import warnings

    import mpmkit
    from mpmkit.cli import main
    from mpmkit.detection import corrected_model, estimate_pmr
    from mpmkit.models import load_model
    from mpmkit.simulation import load_scenario

    noise = {"PSE": 5e-4, "JT": 5e-4, "SLEV": 0.05}
    rec = mpmkit.simulate(scenario="paper", hours=60, seed=4, noise=noise)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = estimate_pmr(rec)
    new, changed = corrected_model(res)
    assert changed  # the paper scenario has mismatches the day decides

    plant = load_scenario("paper").plant(rec.model)
    ts = rec.model.sample_time
    y_true = plant.G.channel_outputs(rec.du, ts).sum(axis=1).T  # noise-free plant output

    def error_rms(model):
        yhat = model.G.channel_outputs(rec.du, ts).sum(axis=1).T
        return np.sqrt(np.mean((y_true - yhat) ** 2, axis=0))

    before, after = error_rms(rec.model), error_rms(new)
    for i in {i for i, _ in changed}:
        assert after[i] < before[i], (i, before[i], after[i])
    # row JT: every channel's integrator gain decided, the error nearly gone
    assert {(1, 0), (1, 1), (1, 2)} <= set(changed)
    assert after[1] < 0.2 * before[1], (before[1], after[1])
    # the CLI writes it as a model file that loads back as the same model
    data = tmp_path / "d.parquet"
    rec.write(data)
    out = tmp_path / "corrected.toml"
    strict = ["--tolerance", "strict"]  # the decided parameters of the paper's strict table
    assert main(["diagnose", str(data), "--write-model", str(out), *strict]) == 0
    text = out.read_text()
    assert "# re-identified from data" in text
    back = load_model(out).model
    # written with 15 significant digits (repr of a %.15g) and read back: ~1e-15
    for i, j in changed:
        np.testing.assert_allclose(back.G[i, j].k, new.G[i, j].k, rtol=1e-12)
        np.testing.assert_allclose(back.G[i, j].theta, new.G[i, j].theta, rtol=1e-12)
    assert main(["diagnose", str(data), "--write-model", str(data)]) == 2
    # a model taken from the data file keeps the controller the data recorded
    tuned = mpmkit.MPCTuning(horizon=35, r=(1.0, 0.5, 0.2))
    run = mpmkit.simulate(scenario="paper", hours=6, seed=5, noise=noise, tuning=tuned)
    run.write(tmp_path / "tuned.parquet")
    out2 = tmp_path / "tuned.toml"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert main(["diagnose", str(tmp_path / "tuned.parquet"), "--write-model", str(out2)]) == 0
    mpc = load_model(out2).mpc
    assert mpc["horizon"] == 35 and list(mpc["r"]) == [1.0, 0.5, 0.2], mpc


def test_a_whole_sample_shift_of_a_response_is_the_response_with_that_much_more_delay():
    # the delay scan shifts one filtered response instead of filtering again; the truth is
    # the element's own exact discretisation at each delay, through the same A(q) prefilter
    from mpmkit.detection.timedomain import RowModel

    rng = np.random.default_rng(4)
    segs = [rng.standard_normal((n, 1)) for n in (300, 41, 500)]
    data = RowData(segs, [rng.standard_normal(len(s)) for s in segs], skip=7)
    model = RowModel([MODEL], [0], data, TS, [False], ar=np.array([1.0, -0.6, 0.2]))
    s, d0 = math.log(MODEL.alpha) + 0.1, -MODEL.theta + 0.5  # a fractional delay to start
    raw = model.raw_basis(0, s, d0)
    for k in (0, 1, 4, 9):
        direct = model.basis(0, s, d0 + k * TS)
        # one filtered response shifted vs filtered again: the same recursions, round-off
        assert np.allclose(model.shifted(raw, k), direct, rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("ar", [[1.0, -0.6], [1.0]], ids=["ar1", "white"])
def test_lagged_inner_products_are_those_of_the_responses_at_each_delay(ar):
    # the one-pass inner products of every shift (blocks of rows, a segment shorter than
    # its warm-up, one of warm-up + 1 samples, shifts longer than a segment, a block
    # boundary inside a segment) against the element's own exact discretisation at each
    # delay, through the same A(q) prefilter (none for white noise)
    import mpmkit.detection.timedomain as td

    rng = np.random.default_rng(8)
    segs = [rng.standard_normal((n, 2)) for n in (300, 5, 41, 9, 700)]
    data = RowData(segs, [rng.standard_normal(len(s)) for s in segs], skip=8 - len(ar))
    model = td.RowModel([MODEL, MODEL], [0, 1], data, TS, [False, False], ar=ar)
    s, d0 = math.log(MODEL.alpha) + 0.1, -MODEL.theta + 0.5
    raws = [model.raw_basis(0, s, d0), model.raw_basis(1, s - 0.3, d0)]
    M = rng.standard_normal((model.target.size, 3))
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(_linalg, "LAG_BLOCK", 64)
        (C, c1), S = model.lagged(raws, [M, model.target], 50)
    # inner products of O(1) vectors of ~1,000 samples, blocked vs whole (BLAS summation
    # orders differ): round-off ~1e-13 of their size; 1e-10
    for k in range(50):
        x = [model.basis(0, s, d0 + k * TS), model.basis(1, s - 0.3, d0 + k * TS)]
        for r in range(2):
            np.testing.assert_allclose(C[:, r, k], M.T @ x[r], rtol=1e-10, atol=1e-10)
            assert c1[0, r, k] == pytest.approx(model.target @ x[r], rel=1e-10, abs=1e-10)
            for q in range(2):
                assert S[r, q, k] == pytest.approx(x[r] @ x[q], rel=1e-10, abs=1e-10)


def test_the_delay_grid_costs_are_those_of_the_projection_at_each_delay():
    # the grid's costs from inner products against the variable projection it replaces
    # (every channel's ρ and the constants refitted at each trial delay)
    import mpmkit.detection.timedomain as td

    rng = np.random.default_rng(9)
    segs = [rng.standard_normal((n, 2)) for n in (400, 900)]
    data = RowData(segs, [rng.standard_normal(len(s)) for s in segs], skip=7)
    model = td.RowModel([MODEL, MODEL], [0, 1], data, TS, [False, False], ar=[1.0, -0.5])
    eta = np.array([math.log(MODEL.alpha), 0.3 * TS, math.log(MODEL.alpha) - 0.2, 0.0])
    grid = _model._whole_samples(-MODEL.theta + 0.4 * TS, MODEL.theta + 6 * TS, TS)
    got = _optimize._grid_costs(model, eta, 1, grid)
    for n, d in enumerate(grid):
        trial = eta.copy()
        trial[3] = d
        # the same least squares by inner products vs a projection (well conditioned
        # random data): round-off of the cost, ~1e-12; 1e-9
        assert got[n] == pytest.approx(np.sum(model.project(trial)[1] ** 2), rel=1e-9)


def test_the_gram_pseudo_inverse_gives_a_least_squares_solution():
    # a rank-deficient X (a column repeated, columns of very different scales): the fit of
    # the SVD's least squares, and the minimum norm in the columns' unit-norm scaling
    from mpmkit.detection.timedomain._linalg import pinv_solve

    rng = np.random.default_rng(3)
    X = rng.standard_normal((500, 4)) * [1.0, 1e3, 1.0, 1e-2]
    X = np.column_stack([X, 2.0 * X[:, 1]])
    y = rng.standard_normal(500)
    x = pinv_solve(X.T @ X, X.T @ y)
    # fitted values of O(1) and scaled coefficients: measured 1e-14 under three BLAS
    # settings (the repeated column is cut by the pseudo-inverse's rank rule); 1e-10
    np.testing.assert_allclose(X @ x, X @ np.linalg.lstsq(X, y, rcond=None)[0], atol=1e-10)
    d = np.linalg.norm(X, axis=0)
    np.testing.assert_allclose(x * d, np.linalg.lstsq(X / d, y, rcond=None)[0], atol=1e-10)


def test_gram_scan_equals_the_projected_least_squares():
    # the long-record scan's SSR from inner products against the QR projection it replaces
    from mpmkit.detection.timedomain._linalg import _GramScan

    rng = np.random.default_rng(5)
    J = rng.standard_normal((4000, 8))
    cols = [0, 1, 2, 5, 6, 7]
    Q, _ = np.linalg.qr(J[:, cols])
    base = rng.standard_normal(4000)
    base -= Q @ (Q.T @ base)
    X = rng.standard_normal((4000, 2)) + J[:, [1]]  # partly in the others' span
    Xp = X - Q @ (Q.T @ X)
    coef = np.linalg.lstsq(Xp, base, rcond=None)[0]
    want = float(np.sum((base - Xp @ coef) ** 2))
    got = _GramScan(J, cols, base).ssr(X.T @ X, J.T @ X, X.T @ base)
    # one residual sum of squares two ways on random, well-conditioned 4000 × 8: round-off
    assert got == pytest.approx(want, rel=1e-9)


def test_a_long_record_gives_the_ordinary_fit(monkeypatch):
    # the long-record arithmetic (Gauss-Newton holding one Jacobian, Gram projections)
    # against the ordinary one (scipy's trust region, QR) on the same data: the same fit

    for seed in (11, 12, 13):
        u, y = closed_loop(PLANT, 6000, seed=seed, noise=0.05)
        ordinary = fit(u, y)
        with monkeypatch.context() as mp:
            mp.setattr(_linalg, "LONG_RECORD", 1500)
            long = fit(u, y)
        sd = np.sqrt(np.diag(ordinary.cov[0]))
        # two optimisers on one cost, each stopping within ~0.06 SE of the minimum (ftol
        # 0.004/n, `_refine` / `_gauss_newton`): they agree to a fraction of an SE
        assert abs(long.rho[0] - ordinary.rho[0]) < 0.05 * sd[0]
        assert abs(long.alpha[0] - ordinary.alpha[0]) < 0.05 * sd[1]
        assert abs(long.dtheta[0] - ordinary.dtheta[0]) < 0.05 * sd[2]
        lo, hi = ordinary.delay_ci[0]
        assert long.delay_ci[0] == pytest.approx((lo, hi), abs=0.05 * (hi - lo))


def test_the_noise_model_recovers_a_known_autoregression():
    # an AR(2) noise, A(q) = 1 − 1.2 q⁻¹ + 0.5 q⁻², in two segments: the order BIC picks,
    # the coefficients within 4 standard errors, and the least squares on the lag matrix
    from scipy import signal

    from mpmkit.detection import ar_fit

    rng = np.random.default_rng(21)
    segs = [signal.lfilter([1.0], [1.0, -1.2, 0.5], rng.standard_normal(n)) for n in (7000, 13000)]
    a = ar_fit(segs, 5, 10)
    assert a.size == 3
    # within 4 of their asymptotic standard errors √((1 − a₂²)/n)
    np.testing.assert_allclose(a, [1.0, -1.2, 0.5], atol=4 * math.sqrt((1 - 0.5**2) / 20000))
    kept = [x[5:] for x in segs]  # the warm-up left out, then 10 samples of lags
    X = np.vstack([np.column_stack([x[10 - k : x.size - k] for k in (1, 2)]) for x in kept])
    t = np.concatenate([x[10:] for x in kept])
    want = np.linalg.lstsq(X, t, rcond=None)[0]
    np.testing.assert_allclose(-a[1:], want, rtol=1e-9)  # one 2-column least squares: round-off


def test_the_block_r_factor_has_the_singular_values_of_the_whole():
    # the tall-skinny QR of a long Jacobian against the singular values of the whole

    rng = np.random.default_rng(6)
    J = rng.standard_normal((5000, 6)) * np.logspace(0, 5, 6)
    J[:, 5] = J[:, 0] + 1e-9 * J[:, 5]  # a nearly dependent column
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(_linalg, "LONG_RECORD", 1000)
        mp.setattr(_linalg, "LAG_BLOCK", 700)
        R = _linalg._r_factor(J)
    assert R.shape == (6, 6)
    want = np.linalg.svd(J, compute_uv=False)
    # Householder QR is backward stable column by column: measured 9e-14 relative on the
    # smallest singular value too, under three BLAS settings; 1e-9
    np.testing.assert_allclose(np.linalg.svd(R, compute_uv=False), want, rtol=1e-9)


def test_a_slow_coloured_disturbance_under_feedback_gives_no_wrong_direction(tmp_path):
    # the known gap (README): a 2 × 2 tank at 5 s, an ARMA(1,1) disturbance (pole 0.95) on
    # the level about as large as the dither's effect, a random walk on the temperature.
    # The level row's gains depend on the noise model's low-frequency gain: with the exact
    # whitening filter they come out near 1, with the AR(3) chosen from the first residuals
    # at 0.6–0.75 with narrow intervals. Iterating the prefilter to convergence whitens the
    # residuals and said `lower` on this seed (truth: unchanged); the fit must withhold
    # rather than name a wrong direction. Truth from the scenario, not from the estimator.
    import json
    import re

    from _plants import PLANT
    from mpmkit import load_scenario
    from mpmkit.cli import main
    from mpmkit.models import load_model

    text = PLANT.replace('"min"', '"s"').replace("sample_time = 1.0", "sample_time = 5.0")
    taus, delays = iter(("150.0", "100.0", "200.0", "250.0")), iter(("15.0", "10.0", "5.0", "5.0"))
    text = re.sub(r"time_constant = [0-9.]+", lambda m: f"time_constant = {next(taus)}", text)
    text = re.sub(r"delay = [0-9.]+", lambda m: f"delay = {next(delays)}", text)
    (tmp_path / "tank.toml").write_text(text)
    (tmp_path / "mis.toml").write_text(
        '[[channel]]\noutput = "TT"\ninput = "FH"\ngain = 1.3\n\n'
        '[[channel]]\noutput = "LT"\ninput = "FC"\ndelay_shift = 10.0\n'
    )
    data, out = tmp_path / "d.parquet", tmp_path / "d.json"
    sim = ["simulate", "--model", str(tmp_path / "tank.toml"), "--duration", "1d"]
    sim += ["--scenario", str(tmp_path / "mis.toml"), "--noise", "TT=0.04,LT=0.04", "--seed", "1"]
    sim += ["--disturbance", "TT:walk=0.01", "--disturbance", "LT:arma=0.03,0.95,0.5"]
    assert main([*sim, "--out", str(data)]) == 0
    assert main(["diagnose", str(data), "--json", str(out)]) == 0
    model = load_model(tmp_path / "tank.toml").model
    truth = load_scenario(tmp_path / "mis.toml").visible_truth(model)
    for ch in json.loads(out.read_text())["channels"]:
        want = truth[(ch["output"], ch["input"])]
        for key in ("gain", "dynamics", "delay"):
            said = ch[key]["verdict"]
            assert said in ("inconclusive", want[key]), (ch["output"], ch["input"], key, said)


def _collinear_case(seed: int, trial: int):
    """Random rows of an independent review (1–2 channels, 1–2 segments, step-like MVs that
    every fourth trial move almost as one), drawn in order up to ``trial``; the plant is
    the model with k × 1.3, α × 0.8 and θ + 1.4 samples."""
    from scipy import signal

    rng = np.random.default_rng(seed)
    for n in range(trial + 1):
        nc = int(rng.integers(1, 3))
        els = [
            Element(
                float(rng.uniform(0.5, 2)),
                float(rng.choice([0.2, 0.05, 0.01])),
                float(rng.integers(0, 5) + rng.choice([0, 0.5])),
            )
            for _ in range(nc)
        ]
        lens = [int(rng.integers(300, 1500)) for _ in range(int(rng.integers(1, 3)))]
        kind, u, y = n % 4, [], []
        for L in lens:
            base = np.cumsum(rng.standard_normal((L, 1)) * (rng.random((L, 1)) < 0.03), axis=0)
            uu = np.cumsum(rng.standard_normal((L, nc)) * (rng.random((L, nc)) < 0.03), axis=0)
            u.append(base + 1e-3 * uu if kind == 1 and nc > 1 else uu)
        noise = [0.05, 0.05, 1e-6, 0.05][kind]
        for uu in u:
            yy = sum(
                response(e, 1.3, e.alpha * 0.8, 1.4, 1.0, uu[:, j]) for j, e in enumerate(els)
            )
            w = noise * rng.standard_normal(len(yy))
            y.append(yy + (signal.lfilter([1], [1, -0.95], w) if kind == 3 else w))
    return els, RowData(u, y, skip=12)


def test_a_long_record_with_collinear_mvs_gives_the_ordinary_fit(monkeypatch):
    # two MVs that move almost as one, two segments: the long-record arithmetic (blocks of
    # 113 rows) must reach the ordinary fit; a Gram pseudo-inverse as the least-squares
    # fallback took one delay to +13.5 samples (truth +1.4) at 900 times the cost

    els, data = _collinear_case(7, 17)
    args = (els, list(range(len(els))), data, 1.0, [False] * len(els))
    ordinary = fit_row(*args)
    with monkeypatch.context() as mp:
        mp.setattr(_linalg, "LONG_RECORD", 400)
        mp.setattr(_linalg, "LAG_BLOCK", 113)
        long = fit_row(*args)
    # noise 0.05 on collinear MVs: the delays within 0.05 samples of the truth; the two
    # optimisers' answers on one cost within the stopping rule (1e-3, ~0.06 SE; a wrong
    # local minimum is samples away)
    np.testing.assert_allclose(ordinary.dtheta, [1.4, 1.4], atol=0.05)
    np.testing.assert_allclose(long.dtheta, ordinary.dtheta, atol=1e-3)
    np.testing.assert_allclose(long.rho, ordinary.rho, rtol=1e-3)


def test_the_block_qr_least_squares_is_as_exact_as_an_svd(monkeypatch):
    # nearly dependent columns (1e-7 apart), where the normal equations lose the answer:
    # the fitted values and coefficients of numpy's SVD least squares

    rng = np.random.default_rng(12)
    a, b, c = rng.standard_normal((3, 3000))
    X = np.column_stack([a, a + 1e-7 * b, c])
    y = 1e3 * (X[:, 1] - X[:, 0]) + 1e-6 * rng.standard_normal(3000)
    monkeypatch.setattr(_linalg, "LAG_BLOCK", 250)
    want = np.linalg.lstsq(X, y, rcond=None)[0]
    # cond(X) = 2e7: the ±1000 coefficients to κ·eps ~ 4e-9 relative (measured 2e-10; the
    # normal equations, κ²·eps, lose them entirely): rtol 1e-6. The third, 1.4e-8, is the
    # noise's share on an orthogonal column, known to ~1e-14 absolute (was rtol alone:
    # 3.7e-7 of it under another BLAS kernel, a margin of 3): atol 1e-13
    np.testing.assert_allclose(_linalg.qr_lstsq(X, y), want, rtol=1e-6, atol=1e-13)
    # the well-conditioned sub-problem: round-off (assert_allclose's default rtol 1e-7)
    np.testing.assert_allclose(_linalg.qr_lstsq(X, y, [0, 2]), np.linalg.lstsq(X[:, [0, 2]], y)[0])


def test_the_curvature_with_nuisance_columns_is_the_block_of_the_whole_inverse():
    # the channel block of the inverse of the whole curvature [J N]ᵀ[J N] (numpy's inverse):
    # the noise model's uncertainty carried into the channels' (Frisch–Waugh)
    from mpmkit.detection.timedomain._linalg import inverse_curvature

    rng = np.random.default_rng(13)
    J = rng.standard_normal((2000, 4)) * [1.0, 10.0, 0.1, 1.0]
    N = 0.6 * J[:, [0, 1]] + rng.standard_normal((2000, 2))  # correlated with J
    full = np.linalg.inv(np.column_stack([J, N]).T @ np.column_stack([J, N]))[:4, :4]
    # a block of the inverse two ways (cond ~1e4): measured 2e-13 under three BLAS settings
    np.testing.assert_allclose(inverse_curvature(J, nuisance=N), full, rtol=1e-9)
    alone = np.linalg.inv(J.T @ J)
    assert np.all(np.diag(inverse_curvature(J, nuisance=N)) > np.diag(alone))


def test_a_weak_ratios_profile_interval_covers_the_truth_about_95_percent_of_the_time():
    """A gain ratio of 3 and a time-constant ratio of 0.5 with noise that leaves the gain's
    Wald relative SE at about 0.22 (median): above the 0.2 gate, where the ratio used to
    be withheld. With tolerances that make every Wald interval decide, every gain and
    most time constants get profile intervals; over 100 seeds they must cover the truth
    89–99 % of the time (measured 91 % and 93 %; 1.5× too narrow would give 81 %)."""
    tol = Tolerances(
        gain=0.001, time_constant=0.001, max_relative_error=1e-3, direction_confidence=0.95
    )
    plant = Element.fotd(gain=6.0, time_constant=4.0, delay=4.4)
    truth = (plant.static_gain / MODEL.static_gain, plant.time_constant / MODEL.time_constant)
    hits, n = np.zeros(2), np.zeros(2)
    for seed in range(100):
        u, y = closed_loop(plant, 500, seed=100 + seed, noise=10.0)
        f = fit_row([MODEL], [0], RowData([u], [y], 0), TS, [False], tol=tol)
        for k, ci in enumerate((f.gain_ci[0], f.dynamics_ci[0])):
            if ci:
                (lo, hi), (s_lo, s_hi) = ci
                assert s_lo <= lo < hi <= s_hi  # the direction level is the wider one
                n[k] += 1
                hits[k] += lo <= truth[k] <= hi
    assert n[0] == 100 and n[1] >= 40, n
    coverage = hits / n
    assert np.all((coverage >= 0.89) & (coverage <= 0.99)), coverage


def _held(p, model, theta, c, kind, x, free):
    """The row's residual with channel c's log ratio held at x and the rest ``p``."""
    t = theta.copy()
    t[free] = p
    log_am = 0.0 if model.integrating[c] else math.log(model.el[c].alpha)
    if kind == "dynamics":
        t[3 * c + 1] = log_am - x
    elif model.integrating[c]:
        t[3 * c] = math.copysign(math.exp(x), theta[3 * c])
    else:
        t[3 * c] = math.copysign(math.exp(x - log_am + t[3 * c + 1]), theta[3 * c])
    return model.residual_full(t)


def test_the_profile_is_the_minimum_over_every_other_parameter(monkeypatch):
    """Each point of a ratio's profile is the least cost with that ratio held, the other
    parameters free within the fit's bounds: checked against scipy's bounded least
    squares started from the fit itself. On the mill's JT row (integrating channels, the
    plant poles at their bound α_p = 0) a Gauss–Newton walk that clipped its steps to the
    bound stalled at 1.7 × the limit where the minimum is 0.002 ×, and its intervals
    covered the JT/CFF gain 66 % of the time."""
    from scipy import optimize

    import mpmkit
    from mpmkit.detection import PMRSettings, estimate_pmr

    walks = []
    walk = _profiles._ratio_walk

    def record(model, theta, c, kind, center, step0, top):
        pts = walk(model, theta, c, kind, center, step0, top)
        walks.append((model, theta.copy(), c, kind, pts, top))
        return pts

    monkeypatch.setattr(_profiles, "_ratio_walk", record)
    noise = {"PSE": 5e-4, "JT": 5e-4, "SLEV": 0.05}
    rec = mpmkit.simulate(scenario="paper", hours=24, seed=3, noise=noise)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        estimate_pmr(rec, PMRSettings(estimator="time"))
    integrating = [w for w in walks if w[0].integrating[w[2]] and w[3] == "gain"]
    assert integrating, "no integrating channel's gain was profiled"
    for model, theta, c, kind, pts, top in walks[:6]:
        k = 3 * c if kind == "gain" else 3 * c + 1
        free = [m for m in range(theta.size) if m != k]
        lo, hi = _model._full_bounds(model, theta.size)
        ssr0 = float(np.sum(model.residual_full(theta) ** 2))
        for x, v in pts[1:]:
            x0 = np.clip(theta[free], lo[free] + 1e-12, hi[free] - 1e-12)
            sol = optimize.least_squares(
                _held,
                x0,
                bounds=(lo[free], hi[free]),
                x_scale="jac",
                args=(model, theta, c, kind, x, free),
            )
            # scipy's default ftol 1e-8 on a cost of n σ²: the profile's points within
            # 2 % of the top it reads the crossing at
            assert abs(v - (2 * sol.cost - ssr0)) <= 0.02 * top, (kind, c, x, v / top)


def test_a_profile_interval_replaces_the_gate_on_a_weak_ratio():
    """Gain ratio 0.40 with a Wald SE of 0.10 (relative 25 %, above the 20 % gate): the
    Wald verdict is withheld. Given profile intervals that clear the tolerance at the
    direction level the verdict is `lower`; one whose direction interval reaches zero
    (the sign not established) stays `inconclusive`; so does one reaching the band."""
    tol = Tolerances()
    model = Element.fotd(gain=2.0, time_constant=8.0, delay=3.0)
    rho, alpha = 0.4, model.alpha  # K_p/K_m = ρ α/α_p = 0.4, τ ratio 1
    cov = np.diag([0.1**2, (0.01 * alpha) ** 2, 0.01])

    def gain(profile=None):
        est = ChannelEstimate(False, rho, alpha, 0.0, cov, gain_profile=profile)
        fit = judge(model, est, tol, TS)
        return fit.gain.verdict, fit.gain.ci

    assert gain()[0] == "inconclusive"
    assert gain(((0.25, 0.60), (0.18, 0.75))) == ("lower", (0.25, 0.60))
    assert gain(((0.25, 0.60), (0.0, 0.75)))[0] == "inconclusive"
    assert gain(((0.25, 0.60), (0.18, 0.97)))[0] == "inconclusive"
    # the same for a time-constant ratio: τ_p/τ_m profile [1.3, 1.9], [1.2, 2.3] → slower
    est = ChannelEstimate(False, 1.0, alpha, 0.0, cov, dynamics_profile=((1.3, 1.9), (1.2, 2.3)))
    fit = judge(model, est, tol, TS)
    assert fit.dynamics.verdict == "slower"


@pytest.mark.parametrize(
    ("kind", "value", "sd"),
    [
        ("gain", 1.30, 0.08),
        ("gain", 1.12, 0.03),
        ("gain", 0.99, 0.012),
        ("gain", 1.03, 0.02),
        ("gain", 0.50, 0.2),
        ("gain", -0.5, 0.2),
        ("gain", -1.0, 0.3),
        ("time constant", 2.0, 0.6),
        ("time constant", 0.7, 0.1),
        ("time constant", 1.01, 0.015),
    ],
)
def test_the_chance_of_a_verdict_is_that_of_an_estimate_scattering_about_the_truth(
    kind, value, sd
):
    """`expected_verdicts`' per-parameter chance against Monte Carlo: estimates drawn about
    the truth with the bound's SD (a time-constant ratio log-normal, as the verdict reads
    it), each judged by the tool's own verdict on its interval of that SD; the share
    decided in the right word must match to ±0.035 (2,000 draws: a binomial SD of at
    most 0.011). Inverted gains and time constants were off by up to 0.72 before."""
    from mpmkit.detection._bound import _chance
    from mpmkit.detection._verdicts import gain_verdict, time_constant_verdict

    tol = Tolerances()
    rng = np.random.default_rng(7)
    x = rng.standard_normal(2000)
    if kind == "gain":
        est = value + sd * x
        got = [gain_verdict(g, g - tol.z * sd, g + tol.z * sd, tol) for g in est]
        words = ("inverted", "lower", "higher")
        chance = _chance(value, sd, tol.gain_edges, tol, gain=True)
    else:
        r = sd / value
        est = value * np.exp(r * x)
        got = [
            time_constant_verdict(t, t * math.exp(-tol.z * r), t * math.exp(tol.z * r), tol)
            for t in est
        ]
        words = ("faster", "faster", "slower")
        chance = _chance(value, sd, tol.time_constant_edges, tol, log=True)
    edge = tol.gain if kind == "gain" else tol.time_constant
    if abs(value - 1) <= edge:
        want = "none"
    else:
        want = words[0] if value < 0 else (words[1] if value < 1 else words[2])
    share = np.mean([v == want for v in got])
    assert abs(chance - share) < 0.035, (chance, share)  # 3 binomial SDs of 2,000 draws


def test_the_past_input_test_is_calibrated_for_a_slowly_varying_input():
    """A white residual independent of an MV that varies slowly (AR(1), pole 0.95, like a
    closed-loop MV under a held set-point): the p-value of `input_correlation` must be
    uniform, so p < 0.05 in 2–9 % of 300 trials (measured 3.7 %). The statistic without
    the MV's autocorrelation, N Σ r_k², rejected 23 % there (18.7 % at p < 0.01), and
    withheld mill rows that fitted as well as the true parameters."""
    from scipy import signal

    from mpmkit.detection.timedomain import RowModel, input_correlation

    rng = np.random.default_rng(3)
    p = []
    for _ in range(300):
        u = signal.lfilter([1.0], [1.0, -0.95], rng.standard_normal(2000))
        e = rng.standard_normal(2000)
        model = RowModel([MODEL], [0], RowData([u[:, None]], [e], 0), TS, [False])
        p.append(input_correlation(model, e))
    share = np.mean(np.array(p) < 0.05)
    assert 0.02 <= share <= 0.09, share


def _two_mode_loop(n: int, seed: int, noise: float, fast_gain: float):
    """As `closed_loop`, the plant MODEL plus a mode 8× faster with gain ``fast_gain``."""
    rng = np.random.default_rng(seed)
    parts = [MODEL.discretize(TS)]
    if fast_gain:
        parts.append(Element.fotd(fast_gain, 1.0, MODEL.theta).discretize(TS))
    r = rng.standard_normal(n)
    v = rng.standard_normal(n) * noise
    u, y = np.zeros(n), np.zeros(n)
    x = [0.0] * len(parts)
    for k in range(n):
        y[k] = sum(x) + v[k]
        u[k] = r[k] - 0.15 * y[k]
        for m, d in enumerate(parts):
            u0 = u[k - d.d] if k - d.d >= 0 else 0.0
            u1 = u[k - d.d - 1] if k - d.d - 1 >= 0 else 0.0
            x[m] = d.a * x[m] + d.b0 * u0 + d.b1 * u1
    return u[:, None], y


def test_the_element_form_test_is_calibrated_and_sees_a_mode_the_element_lacks():
    """`form_test`: on the model's own form its p-value is uniform (p < 0.05 in 2–9 % of
    150 seeds); with a mode 8× faster and of an eighth of the gain added to the plant
    (which a first-order fit absorbs into its gain and pole: ρ 1.46, Ljung–Box p < 0.01
    in 0 of 40 seeds, the past-input test in 30 %) it rejects at p < 0.01 in at least
    75 % of 40 seeds (measured 90 %)."""
    null = []
    for seed in range(150):
        u, y = _two_mode_loop(600, 3000 + seed, 0.5, fast_gain=0.0)
        null.append(fit(u, y).form_p)
    share = np.mean(np.array(null) < 0.05)
    assert 0.02 <= share <= 0.09, share
    seen = []
    for seed in range(40):
        u, y = _two_mode_loop(600, 4000 + seed, 0.5, fast_gain=0.25)
        seen.append(fit(u, y).form_p < 0.01)
    assert np.mean(seen) >= 0.75, np.mean(seen)


def test_the_profile_limit_carries_the_noise_models_share_of_the_variance(monkeypatch):
    """The profile holds the noise model's coefficients fixed; its limit must be scaled so
    that the interval keeps the Wald width that carries their uncertainty. With the
    variance inflated 1, 2 and 4 times over the fixed-noise one, the profile's log
    half-width over the Wald one must stay within 0.9–1.25 (measured 1.07 each; the
    scale inverted gave 1.07, 0.54, 0.27). At the default direction level the profile's
    direction interval must be z_dir / z times as wide (±10 %: the cost is near
    quadratic here)."""

    calls = []
    inner = _fit._profile_ratios

    def spy(*args):
        calls.append(args)
        return inner(*args)

    monkeypatch.setattr(_fit, "_profile_ratios", spy)
    tol = Tolerances(
        gain=0.001, time_constant=0.001, max_relative_error=1e-3, direction_confidence=0.95
    )
    plant = Element.fotd(gain=6.0, time_constant=4.0, delay=4.4)
    u, y = closed_loop(plant, 2000, seed=5, noise=3.0)
    fit_row([MODEL], [0], RowData([u], [y], 0), TS, [False], tol=tol, noise_model=False)
    model, theta, cov_fixed, _, c, sigma2, _ = calls[0]
    g = np.array([1 / theta[0], -1.0])
    blk = np.ix_([0, 1], [0, 1])
    for inflation in (1.0, 2.0, 4.0):
        cov = cov_fixed * inflation
        (lo, hi), _ = inner(model, theta, cov_fixed, cov, c, sigma2, tol)[0]
        wald = tol.z * math.sqrt(g @ cov[blk] @ g)
        ratio = (math.log(hi) - math.log(lo)) / 2 / wald
        assert 0.9 <= ratio <= 1.25, (inflation, ratio)  # profile vs Wald: a physical margin
    strict = Tolerances(gain=0.001, time_constant=0.001, max_relative_error=1e-3)
    (lo, hi), (s_lo, s_hi) = inner(model, theta, cov_fixed, cov_fixed, c, sigma2, strict)[0]
    widen = (math.log(s_hi) - math.log(s_lo)) / (math.log(hi) - math.log(lo))
    assert abs(widen / (strict.z_direction / strict.z) - 1) < 0.1, widen  # ~Wald: 10 %


def test_a_profile_open_on_its_far_side_still_gives_a_direction():
    """τ_p/τ_m profile [1.3, ∞) (the pole reaches its search bound): `slower`; a gain
    `lower` held only by the sign rule reports no record length (a longer record is not
    what it takes)."""
    tol = Tolerances()
    model = Element.fotd(gain=2.0, time_constant=8.0, delay=3.0)
    cov = np.diag([0.1**2, (0.01 * model.alpha) ** 2, 0.01])
    est = ChannelEstimate(
        False,
        0.4 / 1.5,  # K_p/K_m = ρ α/α_p = 0.4 and τ_p/τ_m = α/α_p = 1.5
        model.alpha / 1.5,
        0.0,
        cov,
        length=100.0,
        dynamics_profile=((1.3, math.inf), (1.2, math.inf)),
        gain_profile=((0.25, 0.60), (0.0, 0.75)),
    )
    fit = judge(model, est, tol, TS)
    assert fit.dynamics.verdict == "slower"
    assert fit.gain.verdict == "inconclusive" and math.isnan(fit.gain.record_needed)


def test_a_sum_of_elements_is_fitted_as_its_shape_and_its_ratios_cover_the_truth():
    from mpmkit.models import SumElement, TransferMatrix

    # an inverse response: the plant is the model's shape, gain ×1.25, 25 % faster, +2 samples
    model = SumElement([Element.fotd(1.5, 2.0, 1.0), Element.fotd(-4.0, 12.0, 3.0)])
    lam = 1.25
    plant = model.mismatched(1.25 * lam, lam * model.alpha, 2.0)
    ss = TransferMatrix([[plant]]).realize(TS)
    rng = np.random.default_rng(3)
    n = 4000
    r, v = rng.standard_normal(n), 0.05 * rng.standard_normal(n)
    u, y, x = np.zeros(n), np.zeros(n), np.zeros(ss.n_states)
    for k in range(n):  # u = r − 0.05 y under feedback, as `closed_loop`
        y[k] = (ss.C @ x)[0] + v[k]
        u[k] = r[k] - 0.05 * y[k]
        x = ss.A @ x + ss.B[:, 0] * u[k]
    f = fit_row([model], [0], RowData([u[:, None]], [y], 0), TS, [False])
    sd = np.sqrt(np.diag(f.cov[0]))
    assert abs(f.rho[0] - 1.25 * lam) < 3 * sd[0]  # 3 standard errors
    assert abs(f.alpha[0] - lam * model.alpha) < 3 * sd[1]
    lo, hi = f.delay_ci[0]
    assert lo <= 2.0 <= hi
    # and on clean data exactly
    y0 = ss.simulate(u[:, None])[:, 0]
    g = fit_row([model], [0], RowData([u[:, None]], [y0], 0), TS, [False], noise_model=False)
    # noise-free: exact up to the fit's stopping rule (xtol 1e-10), 1e-5
    np.testing.assert_allclose(
        [g.rho[0], g.alpha[0], g.dtheta[0]], [1.25 * lam, lam * model.alpha, 2.0], rtol=1e-5
    )


def test_an_integrating_sum_moves_only_its_integrators_pole():
    from mpmkit.models import SumElement

    # an integrator with a lag beside it; the plant's integrator has leaked (α_p = 0.005)
    model = SumElement([Element(0.01, 0.0), Element(-0.05, 0.1, 2.0)])
    plant = SumElement([Element(0.01, 0.005), Element(-0.05, 0.1, 2.0)])
    assert model.mismatched(1.0, 0.005, 0.0, integrating=True) == plant
    rng = np.random.default_rng(1)
    u = np.repeat(rng.choice([-1.0, 1.0], 150), 20)
    y = plant.discretize(TS).filter(u) + 0.01 * rng.standard_normal(u.size)
    f = fit_row([model], [0], RowData([u[:, None]], [y], 0), TS, [True])
    sd = np.sqrt(np.diag(f.cov[0]))
    assert abs(f.alpha[0] - 0.005) < 3 * sd[1] and abs(f.rho[0] - 1.0) < 3 * sd[0]  # 3 SEs
    # a near-integrator reference (α = 1e-6, read as integrating) moves only its own pole
    # too: the lag's stays where it is
    near = SumElement([Element(0.01, 1e-6), Element(-0.05, 0.1, 2.0)])
    moved = near.mismatched(1.0, 0.005, 0.0, integrating=True)
    assert [p.alpha for p in moved.parts] == [0.005, 0.1]


def test_a_delay_that_trades_for_a_weak_neighbours_reaches_the_truth(monkeypatch):
    """Under a 30-min PRBS the mill's MVs move together and PSE/CFF's weakly determined
    delay (its interval 4 samples wide) can trade for PSE/SFW's: on seed 2 the fit put
    CFF 2.6 samples late and SFW's linearised profile interval, (0.22, 0.89) samples,
    left out its truth 0. Held at SFW's truth with CFF at a whole sample near its own,
    every other parameter refitted by scipy's bounded least squares from the fit, the
    cost is within the 95 % limit: the data do not reject the truth, and the interval
    must reach it."""
    from scipy import optimize

    import mpmkit
    from mpmkit.detection import PMRSettings, estimate_pmr
    from mpmkit.simulation import Excitation

    calls = []
    traded = _fit._traded_delays

    def record(model, theta, J, profiles, sigma2, zs):
        out = traded(model, theta, J, profiles, sigma2, zs)
        calls.append((model, theta.copy(), profiles, out, sigma2, zs))
        return out

    monkeypatch.setattr(_fit, "_traded_delays", record)
    noise = {"PSE": 5e-4, "JT": 5e-4, "SLEV": 0.05}
    ex = Excitation(kind="prbs", prbs_hold=180)
    rec = mpmkit.simulate(scenario="paper", excitation=ex, hours=24, seed=2, noise=noise)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = estimate_pmr(rec, PMRSettings(estimator="time"))
    mill = mpmkit.mill()
    ts = mill.sample_time
    pse = [c for c in calls if c[0].el[2] == mill.G[0, 2] and len(c[0].cols) == 3][-1]
    model, theta, before, after, sigma2, zs = pse
    sfw, cff = 3 * 2 + 2, 3 * 0 + 2
    assert not before[2][0][0] <= 0.0 <= before[2][0][1], "the case no longer trades"
    assert after[2][0][0] <= 0.0 <= after[2][0][1]
    # what the diagnosis reports is the spied call's result, same process: round-off
    assert res.fits[0][2].delay.ci == pytest.approx(after[2][0], rel=1e-12)
    lo, hi = _model._full_bounds(model, theta.size)
    free = [m for m in range(theta.size) if m not in (sfw, cff)]
    ssr0 = float(np.sum(model.residual_full(theta) ** 2))

    def held(p, d_cff):
        t = theta.copy()
        t[free] = p
        t[sfw], t[cff] = 0.0, d_cff
        return model.residual_full(t)

    best = math.inf
    for m in (0, 1, 2):
        x0 = np.clip(theta[free], lo[free] + 1e-12, hi[free] - 1e-12)
        sol = optimize.least_squares(
            held, x0, bounds=(lo[free], hi[free]), x_scale="jac", args=(m * ts,)
        )
        best = min(best, 2 * sol.cost - ssr0)
    assert best <= zs[0] ** 2 * sigma2


def test_a_record_that_starts_away_from_rest_fits_the_free_response_at_the_plants_pole():
    """A record that starts while the loop is moving (a historian export, a segment after
    a gap) carries the plant's free response from its unknown initial state. Fitted at the
    model's pole, that response left the gain ratio of a plant with τ_p = 2 τ_m at 0.83
    against a truth of 1, `lower` at the direction level on 30 of 30 records; fitted at
    the plant pole with the other parameters, the intervals cover the truth."""
    from scipy import stats

    model = Element.fotd(gain=1.0, time_constant=10.0, delay=2.0)
    plant = Element.fotd(gain=1.0, time_constant=20.0, delay=2.0)
    covered, wrong = 0, 0
    for seed in range(30):
        rng = np.random.default_rng(seed)
        n, pre = 600, 500
        prbs = np.repeat(rng.choice([-1.0, 1.0], size=(n + pre) // 10 + 1), 10)[:n]
        u = np.r_[np.full(pre, 20.0), 20.0 + prbs]  # the MV sat 20 above rest before
        y = plant.discretize(TS).filter(u)[pre:] + 0.05 * rng.standard_normal(n)
        data = RowData(u=[u[pre:, None]], y=[y], skip=30, away=(True,))
        f = fit_row([model], [0], data, TS, [False], noise_model=False)
        rho, a = f.rho[0], f.alpha[0]
        gain = rho * model.alpha / a
        grad = np.array([model.alpha / a, -rho * model.alpha / a**2])
        sd = math.sqrt(grad @ f.cov[0][:2, :2] @ grad)
        covered += abs(gain - 1.0) <= 1.96 * sd
        z = stats.norm.ppf(0.999)
        wrong += (gain + z * sd < 0.95) or (gain - z * sd > 1.05)
    assert wrong == 0
    assert covered >= 25  # 95 % of 30: 28.5; the binomial 1st percentile is 25


def test_a_mill_day_under_coloured_disturbances_is_diagnosed_without_overflow():
    # truth: plant = model. On this record the fit's free response at a fast pole had a
    # coefficient of -1.7e156; the tolerance-edge refit, started at the model's slower
    # pole with it, overflowed and scipy's SVD raised ValueError out of estimate_pmr
    import warnings

    from mpmkit.data import Record
    from mpmkit.detection import PMRSettings, estimate_pmr
    from mpmkit.models import mill
    from mpmkit.simulation import Disturbance, simulate

    dist = (Disturbance.arma("PSE", 3e-4, 0.95, 0.5), Disturbance.arma("JT", 3e-4, 0.95, 0.5),
            Disturbance.arma("SLEV", 0.03, 0.95, 0.5))  # fmt: skip
    rec = simulate(mill(), "none", "dither", duration=48.0, seed=400,
                   noise={"PSE": 5e-4, "JT": 5e-4, "SLEV": 0.05}, disturbances=dist)  # fmt: skip
    cut = rec.time >= 36.00000000000001  # the monitor's cut that met it
    day = Record(time=rec.time[cut], u=rec.u[cut], y=rec.y[cut], r=None, model=rec.model)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = estimate_pmr(day, PMRSettings(warmup=6.0))
    directions = {"higher", "lower", "inverted", "faster", "slower", "longer", "shorter"}
    said = [(c["output"], c["input"], p, c[p]["verdict"]) for c in res.channels()
            for p in ("gain", "dynamics", "delay") if c[p]["verdict"] in directions]  # fmt: skip
    assert not said  # the plant is the model: no direction is right
