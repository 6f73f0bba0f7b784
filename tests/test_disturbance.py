"""Unmeasured disturbances: steps and drifts, random walks and ARMA(1,1) coloured noise."""

import json

import numpy as np
import pytest

import mpmkit
from mpmkit import Disturbance
from mpmkit.cli import main
from mpmkit.errors import ScenarioError
from mpmkit.simulation import disturbance_streams
from mpmkit.simulation._closed_loop import _noise_and_disturbances


def arma_rho(a, c, lags):
    rho1 = (1 + a * c) * (a + c) / (1 + 2 * a * c + c**2)
    return np.array([rho1 * a ** (k - 1) for k in lags])


def sample_acf(x, lags):
    x = x - x.mean()
    return np.array([x[k:] @ x[:-k] for k in lags]) / (x @ x)


def test_random_walk_increments_have_the_stated_std_per_sample():
    d = Disturbance.random_walk("PSE", 2e-4, at=10.0)
    t = np.arange(40_000) * 0.5
    x = d.signal(t, np.random.default_rng(1))
    assert np.all(x[t < 10.0] == 0.0)
    inc = np.diff(x[t >= 10.0])
    # ~40,000 increments: the sample SD is within 0.4 % (1 SE), 3 %; the mean within 3 SEs;
    # each autocorrelation's SE is 0.005, 0.03 is 6 SEs
    assert inc.std() == pytest.approx(2e-4, rel=0.03)
    assert abs(inc.mean()) < 3 * 2e-4 / np.sqrt(inc.size)
    # integrated white noise: increments uncorrelated, the walk itself not stationary
    assert np.all(np.abs(sample_acf(inc, [1, 2, 3])) < 0.03)


@pytest.mark.parametrize(("a", "c"), [(0.95, 0.5), (0.8, -0.4), (0.5, 0.0)])
def test_arma_autocorrelation_matches_the_closed_form(a, c):
    d = Disturbance.arma("JT", 3e-4, a, c)
    x = d.signal(np.arange(400_000.0), np.random.default_rng(2))
    lags = [1, 2, 3]
    # 400,000 samples: the ACF's SE is at most ~0.01 (a = 0.95), 0.02; the variance's
    # SE ~2.5 % at a = 0.95 (long memory), 8 % is 3 SEs
    assert sample_acf(x, lags) == pytest.approx(arma_rho(a, c, lags), abs=0.02)
    var = 3e-4**2 * (1 + 2 * a * c + c**2) / (1 - a**2)
    assert x.var() == pytest.approx(var, rel=0.08)


def test_arma_starts_in_its_stationary_state():
    d = Disturbance.arma("JT", 1.0, 0.9, 0.5, at=2.0)
    t = np.arange(6.0)
    first = np.array([d.signal(t, np.random.default_rng(s))[2] for s in range(4000)])
    # 4,000 draws: the variance's SE is 2.2 %, 10 % is 4.5 SEs
    assert first.var() == pytest.approx((1 + 2 * 0.45 + 0.25) / (1 - 0.81), rel=0.1)
    assert np.all(d.signal(t, np.random.default_rng(0))[:2] == 0.0)


def test_parse_the_command_line_forms():
    assert Disturbance.parse("PSE:step@5=-0.01") == Disturbance("PSE", "step", 5.0, -0.01)
    assert Disturbance.parse("JT:drift@2=0.001") == Disturbance("JT", "drift", 2.0, 0.001)
    assert Disturbance.parse("PSE:walk=1e-5") == Disturbance.random_walk("PSE", 1e-5)
    assert Disturbance.parse("PSE:walk@3=1e-5") == Disturbance.random_walk("PSE", 1e-5, at=3)
    arma = Disturbance.arma("JT", 3e-4, 0.95, 0.5)
    assert Disturbance.parse("JT:arma=0.0003,0.95,0.5") == arma
    assert Disturbance.parse("JT:arma=a=0.95,std=0.0003,c=0.5") == arma
    assert Disturbance.parse("JT:arma=0.0003,0.95") == Disturbance.arma("JT", 3e-4, 0.95)
    for bad in (
        "PSE:step=0.1",  # deterministic kinds need @T
        "PSE:walk",
        "PSE:noise=1",
        "JT:arma=0.0003",
        "JT:arma=0.0003,1.0,0.5",  # |a| < 1
        "JT:arma=std=1,c=0.5",
        "PSE:walk=-1",
        "PSE:walk=nan",
    ):
        with pytest.raises(ScenarioError):
            Disturbance.parse(bad)


def test_metadata_records_the_disturbance_and_its_stream():
    dist = [
        Disturbance("PSE", "step", 0.5, -0.001),
        Disturbance.random_walk("PSE", 1e-5),
        Disturbance.arma("JT", 2e-4, 0.9, 0.3),
    ]
    rec = mpmkit.simulate(scenario="none", hours=1, seed=4, disturbances=dist)
    meta = rec.meta["disturbances"]
    assert "stream" not in meta[0]
    assert meta[1]["stream"] == {"entropy": 4, "spawn_key": [2, 1]}
    assert meta[2]["stream"] == {"entropy": 4, "spawn_key": [2, 2]}
    assert [Disturbance.from_dict(m) for m in meta] == dist
    # the recorded stream regenerates the realisation
    s = meta[2]["stream"]
    gen = np.random.default_rng(np.random.SeedSequence(s["entropy"], spawn_key=s["spawn_key"]))
    stream = disturbance_streams(4, dist)[2]
    assert np.array_equal(
        dist[2].signal(rec.time, gen), dist[2].signal(rec.time, np.random.default_rng(stream))
    )
    json.dumps(rec.meta)


def test_same_seed_same_record_and_the_dither_does_not_move():
    dist = [Disturbance.random_walk("PSE", 2e-5), Disturbance.arma("JT", 3e-4, 0.95, 0.5)]
    noise = {"PSE": 5e-4, "JT": 5e-4, "SLEV": 0.05}
    runs = [
        mpmkit.simulate(scenario="paper", hours=2, seed=9, noise=noise, disturbances=d)
        for d in (dist, dist, (), dist[1:])
    ]
    assert np.array_equal(runs[0].y, runs[1].y) and np.array_equal(runs[0].u, runs[1].u)
    for other in runs[2:]:
        assert np.array_equal(other.r, runs[0].r)  # the dither stream is untouched
    assert not np.array_equal(runs[0].y, runs[2].y)
    other_seed = mpmkit.simulate(scenario="paper", hours=2, seed=10, disturbances=dist)
    assert not np.array_equal(other_seed.y, runs[2].y)


def test_disturbances_add_to_the_noise_without_changing_it():
    model = mpmkit.mill()
    n, noise = 500, {"PSE": 5e-4, "JT": 5e-4}
    dist = [Disturbance.random_walk("PSE", 1e-4), Disturbance.arma("JT", 3e-4, 0.9, 0.5)]

    def v(d):
        rng = np.random.default_rng(np.random.SeedSequence(3).spawn(2)[1])
        return _noise_and_disturbances(model, n, rng, noise, d, disturbance_streams(3, d))[0]

    t = np.arange(n) * model.sample_time
    streams = disturbance_streams(3, dist)
    diff = v(dist) - v(())
    for i, (d, s) in enumerate(zip(dist, streams, strict=True)):
        # (noise + disturbance) − noise: round-off of one addition on O(1e-3), ~1e-19
        assert np.allclose(diff[:, i], d.signal(t, np.random.default_rng(s)), rtol=0, atol=1e-15)
    assert np.all(diff[:, 2] == 0.0)


def test_cli_simulate_with_coloured_disturbances_is_reproducible(tmp_path, capsys):
    args = [
        "simulate",
        "--duration",
        "1h",
        "--seed",
        "5",
        "--disturbance",
        "PSE:walk=0.00002",
        "--disturbance",
        "JT:arma=0.0003,0.95,0.5",
    ]
    paths = [tmp_path / "a.csv", tmp_path / "b.csv"]
    for p in paths:
        assert main([*args, "--out", str(p)]) == 0
    capsys.readouterr()
    a, b = (mpmkit.read_record(p) for p in paths)
    assert np.array_equal(a.y, b.y)
    kinds = [d["kind"] for d in a.meta["disturbances"]]
    assert kinds == ["walk", "arma"]
    assert main([*args[:-1], "JT:arma=0.1", "--out", str(tmp_path / "c.csv")]) == 2
    assert "is not of the form" in capsys.readouterr().err


def test_a_well_formed_disturbance_with_a_bad_value_says_which_value():
    with pytest.raises(ScenarioError, match=r"arma pole a=1\.2 must satisfy \|a\| < 1"):
        Disturbance.parse("PSE:arma=0.1,1.2,0.5")
    with pytest.raises(ScenarioError, match="is not of the form"):
        Disturbance.parse("PSE:arma=0.1,x")


def test_a_negative_duration_is_called_negative_not_malformed():
    from mpmkit.errors import SettingsError
    from mpmkit.models import parse_duration

    with pytest.raises(SettingsError, match=r"'-2h' must be a positive duration"):
        parse_duration("-2h", "h", "ramp")
    assert parse_duration("+90min", "h") == pytest.approx(1.5)  # a unit conversion: round-off


def test_the_limit_warning_counts_the_cv_as_the_disturbance_moves_it():
    """A drift the MPC rejects keeps SLEV at its set-point (4.8–5.2 m³) while the plant's
    own level falls 7.6 m³ below it: no sample is at its limits [2, 9.5], so no warning
    (it counted the plant's output without the disturbance: 8,292 of 17,280 samples).
    A set-point step onto the limit is still counted."""
    model = mpmkit.mill()
    rec = mpmkit.simulate(duration="48h", seed=1,
                          disturbances=[Disturbance.parse("SLEV:drift@10=0.2")])  # fmt: skip
    slev = rec.y[:, model.output_index("SLEV")]
    assert 2.0 + 2.0 < slev.min() and slev.max() < 9.5 - 2.0  # the truth: far inside
    assert "SLEV" not in rec.meta["cv_at_limits"]
    from mpmkit.simulation._closed_loop import limit_samples

    y = np.tile(model.y_op, (10, 1))
    y[:4, model.output_index("SLEV")] = 9.5  # four samples on the upper limit
    assert limit_samples(model, np.tile(model.u_op, (10, 1)), y)["cv_at_limits"] == {"SLEV": 4}
