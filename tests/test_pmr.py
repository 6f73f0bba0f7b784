"""Plant-model ratio against the analytic ratio of known mismatches (SPEC §3, §5)."""

import warnings

import numpy as np
import pytest

import mpmkit
from mpmkit.detection import PMRSettings, estimate_pmr, score_verdicts
from mpmkit.simulation import ChannelMismatch, Scenario, load_scenario

# SPEC §3 truth table: (gain, dynamics, delay); None = "none" or "inconclusive"
TRUTH = {
    ("PSE", "CFF"): ("higher", "faster", "longer"),
    ("PSE", "MFO"): ("higher", "none", "none"),
    ("PSE", "SFW"): ("higher", "faster", "none"),
    ("JT", "CFF"): ("lower", None, "none"),
    ("JT", "MFO"): ("lower", None, "none"),
    ("JT", "SFW"): ("lower", None, "none"),
    ("SLEV", "CFF"): ("none", "none", "none"),
    ("SLEV", "MFO"): ("none", "none", "none"),
    ("SLEV", "SFW"): ("none", "none", "none"),
}


def diagnose(rec, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return estimate_pmr(rec, PMRSettings(**kw))


@pytest.fixture(scope="module", params=["time", "spectral"])
def paper_result(paper_dither, request):
    """The paper scenario diagnosed by each estimator: the verdict tests hold for both."""
    return diagnose(paper_dither, estimator=request.param)


@pytest.fixture(scope="module")
def spectral_result(paper_dither):
    return diagnose(paper_dither, estimator="spectral")


def discrete_truth(model, scenario, w):
    """Ratio of the exact ZOH responses of plant and model elements (what sampled data show)."""
    plant = scenario.plant(model)
    ts = model.sample_time
    return np.array(
        [
            [
                plant.G[i, j].discretize(ts).freqresp(w) / model.G[i, j].discretize(ts).freqresp(w)
                for j in range(3)
            ]
            for i in range(3)
        ]
    )


def test_all_36_verdicts_of_the_paper_scenario(paper_result):
    got = {(c["output"], c["input"]): c for c in paper_result.channels()}
    assert len(got) == 9
    for key, expected in TRUTH.items():
        c = got[key]
        assert c["mismatch"] == ("yes" if any(e not in (None, "none") for e in expected) else "no")
        for part, want in zip(("gain", "dynamics", "delay"), expected, strict=True):
            v = c[part]["verdict"]
            assert v in ("none", "inconclusive") if want is None else v == want, (key, part, v)


def test_estimate_lies_in_its_band_around_the_analytic_ratio(spectral_result, mill):
    r = spectral_result
    truth = discrete_truth(mill, load_scenario("paper"), r.omega)
    z = r.settings.tolerances.z
    for i in range(3):
        b = r.coherent[i]
        assert b.sum() > 100
        inside = np.abs(r.Pi[i][:, b] - truth[i][:, b]) <= z * r.stderr[i][:, b]
        # a 95 % band over > 100 correlated frequencies: at least 90 % inside
        assert np.all(inside.mean(axis=1) > 0.9), (i, inside.mean(axis=1))


def test_rows_jt_slev_within_2_percent_pse_within_10_percent_at_low_frequency(
    spectral_result, mill
):
    r = spectral_result
    cont = load_scenario("paper").true_ratio(mill, r.omega)  # continuous analytic Π (SPEC §5)
    for i in (1, 2):
        b = r.coherent[i]
        # the spectral estimate's smoothing and leakage bias (SPEC §5): 2 %, PSE 10 %
        assert np.max(np.abs(r.Pi[i][:, b] / cont[i][:, b] - 1)) < 0.02
    low = r.coherent[0] & (r.omega < 10.0)
    err = np.median(np.abs(r.Pi[0][:, low] / cont[0][:, low] - 1), axis=1)
    assert np.all(err < 0.10), err


def test_fitted_parameters_match_the_scenario(paper_result, mill):
    fits = paper_result.fits
    # static-gain ratios (SPEC §3 table) and integrator-gain ratios: the spectral
    # estimator's bias (smoothing, leakage) is a few %; the time-domain fit is exact on this
    # noise-free run. 1–5 % still fails the smallest paper mismatch (11 %)
    np.testing.assert_allclose(
        [fits[0][j].gain.estimate for j in range(3)], [1.31 / 1.18, 1.14, 1.31 / 1.19], rtol=0.02
    )
    np.testing.assert_allclose(
        [fits[1][j].gain.estimate for j in range(3)], [0.35, 0.89, 0.84], rtol=0.01
    )
    np.testing.assert_allclose(fits[0][0].dynamics.estimate, 1 / 1.18, rtol=0.03)
    np.testing.assert_allclose(fits[0][0].delay.estimate, 0.011 * 0.27, rtol=0.05)
    lo, hi = fits[0][0].delay.ci
    assert lo <= 0.011 * 0.27 * 1.001 and hi >= 0.011 * 0.27 * 0.999  # covers it (0.1 %)


def test_swapped_cross_spectrum_conjugates_pi_and_flips_the_phase(spectral_result):
    """Π = S_XX⁻¹ s_Xy with s_Xy = csd(ŷ, y); csd(y, ŷ) would give conj(Π): ΔP flips sign."""
    r = spectral_result
    b = r.coherent[0] & (r.omega > 50)
    # plant delay longer on PSE/CFF: ΔP falls with ω at high frequency (SPEC §5)
    slope = np.polyfit(r.omega[b], r.phase[0, 0, b], 1)[0]
    assert slope < 0
    assert np.polyfit(r.omega[b], np.unwrap(np.angle(np.conj(r.Pi[0, 0, b]))), 1)[0] > 0


def test_time_domain_ratio_equals_the_analytic_ratio_on_clean_data(mill):
    """G(p̂)/Ĝ of the time-domain fit against the exact ZOH ratio of the scenario."""
    rec = mpmkit.simulate(scenario="paper", hours=6, seed=7)
    r = diagnose(rec)
    assert r.estimator == "time"
    truth = discrete_truth(mill, load_scenario("paper"), r.omega)
    # noise-free data in the fitted form: exact up to the fit's stopping rule (least_squares
    # ftol/xtol, `_refine` in src/mpmkit/detection/timedomain/_optimize.py), measured 9.6e-7 under
    # two BLAS kernels; one iteration more or less moves it by up to ~10×: 1e-4 (was 1e-5),
    # which still fails a 1 % error
    assert np.max(np.abs(r.Pi / truth - 1)) < 1e-4


@pytest.mark.parametrize("estimator", ["direct", "setpoint", "time"])
def test_both_estimators_agree_on_noise_free_data(paper_dither, estimator):
    r = diagnose(paper_dither, estimator=estimator)
    assert r.estimator == estimator
    got = {(c["output"], c["input"]): c["gain"]["verdict"] for c in r.channels()}
    assert got == {k: v[0] for k, v in TRUTH.items()}


SINGLE = [
    (("PSE", "CFF", {"gain": 1.3}), ("higher", "none", "none")),
    (("PSE", "CFF", {"gain": 0.7}), ("lower", "none", "none")),
    (("PSE", "CFF", {"pole": 0.7}), ("higher", "slower", "none")),  # τ up: K = k/α up too
    (("PSE", "CFF", {"pole": 1.4}), ("lower", "faster", "none")),
    (("PSE", "CFF", {"delay_shift": 0.003}), ("none", "none", "longer")),
    (("PSE", "SFW", {"delay_shift": -0.005}), ("none", "none", "shorter")),
    (("PSE", "MFO", {"gain": -1.0}), ("inverted", "none", "none")),
    (("JT", "SFW", {"gain": -1.0}), ("inverted", "none", "none")),
    (("JT", "MFO", {"gain": 0.7}), ("lower", "none", "none")),
    (("SLEV", "SFW", {"gain": 1.3}), ("higher", "none", "none")),
    (("JT", "CFF", {"delay_shift": 0.003}), ("none", "none", "longer")),
]


@pytest.mark.parametrize(
    ("change", "expected"), SINGLE, ids=[f"{c[0]}-{c[1]}-{c[2]}" for c, _ in SINGLE]
)
def test_single_channel_mismatch_is_isolated_with_its_direction(change, expected):
    out, inp, kw = change
    rec = mpmkit.simulate(scenario=Scenario("one", (ChannelMismatch(out, inp, **kw),)), seed=3)
    r = diagnose(rec)
    for c in r.channels():
        if (c["output"], c["input"]) == (out, inp):
            assert c["mismatch"] == "yes"
            got = tuple(c[p]["verdict"] for p in ("gain", "dynamics", "delay"))
            assert got == expected
        else:
            assert c["mismatch"] != "yes", c


@pytest.mark.parametrize(
    "noise", [None, {"PSE": 5e-4, "JT": 5e-4, "SLEV": 0.05}], ids=["clean", "noisy"]
)
def test_scenario_none_raises_few_false_alarms(noise):
    seeds = range(100, 105)
    yes = total = 0
    for s in seeds:
        r = diagnose(mpmkit.simulate(scenario="none", seed=s, noise=noise))
        yes += sum(c["mismatch"] == "yes" for c in r.channels())
        total += 9
    assert yes / total <= 0.05


def test_an_mv_that_never_moves_makes_its_channels_inconclusive(paper_dither):
    rec = paper_dither
    u = rec.u.copy()
    u[:, 1] = rec.model.u_op[1]  # MFO frozen at its operating point
    frozen = mpmkit.Record(rec.time, u, rec.y, rec.r, rec.model, rec.meta)
    with pytest.warns(UserWarning, match="MFO never moves"):
        r = estimate_pmr(frozen)
    for c in r.channels():
        if c["input"] == "MFO":
            assert c["mismatch"] == "inconclusive"
            assert all(c[p]["verdict"] == "inconclusive" for p in ("gain", "dynamics", "delay"))


def test_too_little_data_is_an_error_naming_the_need():
    rec = mpmkit.simulate(hours=0.5)
    with pytest.raises(mpmkit.DataError, match="too little data"):
        estimate_pmr(rec, PMRSettings(estimator="spectral", nperseg=4096))


def test_result_tables_and_plots(paper_result):
    df = paper_result.to_pandas()
    assert len(df) == 9 and {"gain", "gain_ratio", "delay_ci_low"} <= set(df.columns)
    text = paper_result.summary().as_text()
    assert "PSE/CFF" in text and "higher" in text and "Δθ [samples of 10 s]" in text
    assert "<table" in paper_result.summary().as_html()
    fig = paper_result.plot("phase")
    assert len([a for a in fig.axes if a.lines]) == 9


def test_an_mv_held_off_its_operating_point_is_taken_at_the_model():
    # truth: plant = model; SFW held 10 m³/h above its operating point the whole record,
    # CFF and MFO moving, MFO also drifting as a controller would against the ramp that
    # JT integrates from SFW's offset: the row fit must take JT/SFW at the model, not
    # leave its ramp to JT/MFO
    from mpmkit.data import Record
    from mpmkit.models import mill

    model = mill()
    rng = np.random.default_rng(8)
    n = 4320  # 12 h at 10 s
    du = np.zeros((n, 3))
    du[:, 0] = np.repeat(rng.standard_normal(n // 36), 36) * 20.0
    du[:, 1] = np.repeat(rng.standard_normal(n // 36), 36) * 5.0 - np.linspace(0, 10, n)
    du[:, 2] = 10.0
    y = model.G.realize(model.sample_time).simulate(du)
    y += rng.standard_normal(y.shape) * [5e-4, 5e-4, 0.05]
    rec = Record(time=np.arange(n) * model.sample_time, u=du + model.u_op, y=y + model.y_op,
                 r=None, model=model, meta={"starts_at_rest": True})  # fmt: skip
    res = estimate_pmr(rec)
    ch = {(c["output"], c["input"]): c for c in res.channels()}
    assert ch[("JT", "SFW")]["gain"]["verdict"] == "inconclusive"  # no information
    for inp in ("CFF", "MFO"):
        g = ch[("JT", inp)]["gain"]
        assert g["ci"][0] < 1.0 < g["ci"][1], (inp, g)


def test_the_record_needed_reads_as_a_sentence_beyond_ten_thousand_years():
    """'about 4.3 d more … (5.3 d in all)', but no 'about more than 10,000 years more'; an
    interval beyond the tolerance at 95 % but not at the direction level says why."""
    from types import SimpleNamespace

    from mpmkit.detection import Tolerances
    from mpmkit.detection._summary import _needs

    result = SimpleNamespace(
        model=SimpleNamespace(time_unit="h", sample_time=10 / 3600),
        n_samples=8640,
        settings=SimpleNamespace(tolerances=Tolerances()),
    )

    def channel(need, ci=(0.9, 1.1)):
        words = {"verdict": "inconclusive", "ci": [0.9, 1.1]}
        return {
            "output": "TR",
            "input": "FC",
            "integrating": False,
            "gain": {**words, "record_needed": need, "ci": list(ci)},
            "dynamics": words,
            "delay": {**words, "ci": [-1e-4, 1e-4]},
        }

    (near,) = _needs(result, channel(24 + 103.2))
    assert near == (
        "TR/FC gain: inconclusive, about 4.3 d more of this excitation would decide it "
        "(5.3 d in all)"
    )
    (far,) = _needs(result, channel(1e9))
    assert far == (
        "TR/FC gain: inconclusive, more than 10,000 years of this excitation would decide it"
    )
    # an estimate next to an edge inside its interval: no extrapolated years, the reason
    on_edge = channel(1e6, ci=(0.751, 1.351))
    on_edge["gain"]["ratio"] = 1.051
    (edge,) = _needs(result, on_edge)
    assert edge == (
        "TR/FC gain: inconclusive, its estimate 1.051 sits 0.001 from the tolerance edge "
        "1.05, inside its interval [0.751, 1.351]: no record of practical length decides "
        "which side it is on (a band of your own, --band, asks another question)"
    ), edge
    # ... but an interval the table calls "not estimable" keeps the plain line
    wild = channel(1e9, ci=(-4.4e37, 4.4e37))
    wild["gain"]["ratio"] = -2.8e18
    assert _needs(result, wild) == [far]
    # a 95 % interval beyond the tolerance whose direction level is not yet says so
    (beyond,) = _needs(result, channel(24 + 103.2, ci=(0.80, 0.93)))
    assert beyond.startswith(
        "TR/FC gain: inconclusive (its 95% interval lies beyond the tolerance, its 99.8% one "
        "not yet), about 4.3 d more"
    ), beyond


def test_a_sum_channel_is_diagnosed_and_corrected_as_its_shape():
    from mpmkit.detection import PMRSettings, corrected_model, estimate_pmr
    from mpmkit.models import Element, SumElement
    from mpmkit.simulation import load_scenario, simulate

    # PSE/CFF as an inverse response; the paper scenario scales all of its parts alike
    m = mpmkit.mill()
    e = m.G[0, 0]
    shape = SumElement([e, Element(-0.3 * e.k * 10, 10 * e.alpha, e.theta)])
    m = m.with_G(m.G.map(lambda i, j, x: shape if (i, j) == (0, 0) else x))
    scenario = load_scenario("paper")
    plant = scenario.plant(m).G[0, 0]
    rec = simulate(model=m, scenario="paper", hours=12, seed=1)
    res = estimate_pmr(rec, PMRSettings(estimator="time"))
    c = next(c for c in res.channels() if (c["output"], c["input"]) == ("PSE", "CFF"))
    truth = scenario.visible_truth(m)[("PSE", "CFF")]
    assert [c[p]["verdict"] for p in ("gain", "dynamics", "delay")] == [
        truth[p] for p in ("gain", "dynamics", "delay")
    ]
    # noise-free run, the sum fitted as its shape: exact up to the stopping rule, 1e-3
    assert c["gain"]["ratio"] == pytest.approx(plant.static_gain / shape.static_gain, rel=1e-3)
    fixed, changed = corrected_model(res)
    assert (0, 0) in changed
    got = fixed.G[0, 0]
    assert len(got.parts) == 2
    w = np.array([0.1, 1.0, 10.0])
    # the corrected sum is the fitted one (exact up to the stopping rule on this noise-free
    # run): 1 % over 0.1–10 rad/h, which still fails the scenario's 30 % change
    np.testing.assert_allclose(got.freqresp(w), plant.freqresp(w), rtol=1e-2)


def test_a_segment_after_a_gap_starts_where_the_loop_was():
    """A simulator record starts at rest, but a segment after a gap does not: 200 rows
    cut from a noise-free step test, its second segment was fitted as if from rest and
    PSE/MFO came out `faster` (τ ratio 0.83 [0.81, 0.85], truth 1). Such segments get
    the historian warm-up, and the free response of every model pole from an unknown
    initial state is fitted with them: every verdict decided is the scenario's."""
    from mpmkit.data import Record
    from mpmkit.detection import score_verdicts
    from mpmkit.simulation import Excitation

    mill = mpmkit.mill()
    rec = mpmkit.simulate(mill, "paper", Excitation(kind="step"), hours=10, seed=1)
    n = len(rec.time)
    keep = np.r_[0 : n // 3, n // 3 + 200 : n]
    cut = Record(
        rec.time[keep], rec.u[keep], rec.y[keep], rec.r[keep], mill, rec.meta, (0, n // 3)
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = estimate_pmr(cut, PMRSettings(estimator="time"))
    right, wrong, _ = score_verdicts(res.channels(), load_scenario("paper").visible_truth(mill))
    assert wrong == 0 and right >= 34
    assert any("segments after its first do not start at rest" in w for w in res.warnings)


def test_a_plant_that_changes_within_the_record_is_not_averaged_into_a_verdict(tmp_path):
    """PSE/CFF's gain ×0.8 and PSE/SFW's ×1.15 from half way through a noisy day: fitted
    as a constant plant, a change like it came out an average of before and after with
    an interval as narrow as a constant plant's. The break test sees it and the row is
    withheld, naming the monitor; on the same day without the change it does not fire."""
    noise = {"PSE": 5e-4, "JT": 5e-4, "SLEV": 0.05}
    scen = tmp_path / "half.toml"
    scen.write_text(
        'name = "half"\n[[channel]]\noutput = "PSE"\ninput = "CFF"\ngain = 0.8\nstart = "12h"\n'
        '[[channel]]\noutput = "PSE"\ninput = "SFW"\ngain = 1.15\nstart = "12h"\n'
    )
    rec = mpmkit.simulate(scenario=str(scen), hours=24, seed=1, noise=noise)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = estimate_pmr(rec, PMRSettings(estimator="time"))
        same = estimate_pmr(
            mpmkit.simulate(scenario="none", hours=24, seed=1, noise=noise),
            PMRSettings(estimator="time"),
        )
    said = [w for w in res.warnings if w.startswith("row PSE") and "changed within" in w]
    assert said and "mpmkit monitor" in said[0]
    assert all(c["mismatch"] == "inconclusive" for c in res.channels() if c["output"] == "PSE")
    assert not [w for w in same.warnings if "changed within" in w]


def test_an_integrating_channel_that_changes_within_the_record_is_not_averaged(tmp_path):
    """JT/MFO's integrator gain ×0.8 and SLEV/SFW's ×1.2 from half way through a noisy
    day. Fitted as a constant plant they come out an average of before and after (the
    review's tank: 0.895 [0.879, 0.911] for a truth of 0.8 after the change). The
    integrating channels' break test, at its stricter level, withholds both rows; the
    same day without the change keeps them."""
    noise = {"PSE": 5e-4, "JT": 5e-4, "SLEV": 0.05}
    scen = tmp_path / "half.toml"
    scen.write_text(
        'name = "half"\n[[channel]]\noutput = "JT"\ninput = "MFO"\ngain = 0.8\nstart = "12h"\n'
        '[[channel]]\noutput = "SLEV"\ninput = "SFW"\ngain = 1.2\nstart = "12h"\n'
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = estimate_pmr(mpmkit.simulate(scenario=str(scen), hours=24, seed=1, noise=noise))
        same = estimate_pmr(mpmkit.simulate(scenario="none", hours=24, seed=1, noise=noise))
    rows = {r["output"]: r for r in res.rows}
    for cv in ("JT", "SLEV"):
        assert rows[cv]["break_integrating_p"] < 1e-5
        assert any(w.startswith(f"row {cv}") and "changed within" in w for w in res.warnings)
        assert all(c["mismatch"] == "inconclusive" for c in res.channels() if c["output"] == cv)
        # more of the same record would average the same two plants: no length promised
        assert not [p for c in res.channels() if c["output"] == cv
                    for p in ("gain", "dynamics", "delay") if "record_needed" in c[p]]  # fmt: skip
    assert not [w for w in same.warnings if "changed within" in w]
    assert all(r["break_integrating_p"] > 1e-5 for r in same.rows if r["output"] != "PSE")


def test_a_direction_whose_tolerance_edge_the_data_do_not_reject_is_withheld():
    """Two cases of a noisy 24-h mill campaign (seed 3) that named wrong directions on
    matched channels. Case 24: the PSE row's optimum lay in a basin far from the model
    (PSE/CFF's pole 12× the model's) and put matched PSE/SFW at `lower` 0.668 [0.506,
    0.831]; held at 0.95 and refitted from the model's values the cost rose by 2.1 σ².
    Case 12: matched SLEV/MFO, a weak channel, `inverted` −4.6 at a delay 19 samples off,
    picked from the delay scan (dropping it cost 12.9 σ², below the scan's Bonferroni
    level). Both directions are now withheld, with the reason; the truly changed channels
    keep theirs."""
    from mpmkit.campaign import CampaignSettings, draw_case

    noise = {"PSE": 5e-4, "JT": 5e-4, "SLEV": 0.05}
    m = mpmkit.models.mill()
    for case, wrong in ((24, ("PSE", "SFW")), (12, ("SLEV", "MFO"))):
        spec = draw_case(case, CampaignSettings(1, 3, (24.0,), noise))
        rec = mpmkit.simulate(m, spec.scenario, "dither", None, spec.seed, noise, hours=24.0)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            chans = {(c["output"], c["input"]): c for c in estimate_pmr(rec).channels()}
        truth = spec.scenario.visible_truth(m)
        _, bad, _ = score_verdicts(list(chans.values()), truth)
        assert bad == 0, [(k, c["gain"], c["dynamics"]) for k, c in chans.items()]
        assert chans[wrong]["mismatch"] == "inconclusive"
        assert "refitted from the model's values" in chans[wrong]["reason"]
        if case == 12:  # JT/CFF and JT/MFO changed, and said so
            assert chans[("JT", "CFF")]["gain"]["verdict"] == "higher"
            assert chans[("JT", "MFO")]["gain"]["verdict"] == "higher"
