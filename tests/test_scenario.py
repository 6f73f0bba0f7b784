"""Mismatch scenarios: the built-in paper scenario and TOML files with line-numbered errors."""

import numpy as np
import pytest

from mpmkit.errors import ScenarioError
from mpmkit.simulation import (
    ChannelMismatch,
    Scenario,
    check_scenario_file,
    load_scenario,
    simulate,
)


def test_paper_scenario_matches_spec_section_3(mill):
    plant = load_scenario("paper").plant(mill)
    G, P = mill.G, plant.G
    # gains k, row 1 and 2 (SPEC §3); a product each: round-off, far below approx's 1e-6
    for j, g in enumerate([1.31, 1.14, 1.31]):
        assert P[0, j].k == pytest.approx(G[0, j].k * g)
    for j, g in enumerate([0.35, 0.89, 0.84]):
        assert P[1, j].k == pytest.approx(G[1, j].k * g)
    for j, a in enumerate([1.18, 1.0, 1.19]):
        assert P[0, j].alpha == pytest.approx(G[0, j].alpha * a)
    assert P[0, 0].theta == pytest.approx(0.01397)
    assert all(P[2, j] == G[2, j] for j in range(3))
    # static gain ratios of row 1 (SPEC truth table)
    ratios = [P[0, j].static_gain / G[0, j].static_gain for j in range(3)]
    np.testing.assert_allclose(ratios, [1.31 / 1.18, 1.14, 1.31 / 1.19])


def test_true_ratio_is_the_analytic_pmr(mill):
    w = np.array([0.0, 1.0, 10.0])
    pi = load_scenario("paper").true_ratio(mill, w)
    Km, Kp = mill.G[0, 0], load_scenario("paper").plant(mill).G[0, 0]
    tm, tp = 1 / Km.alpha, 1 / Kp.alpha
    mag = (1.31 / 1.18) * np.sqrt((1 + tm**2 * w**2) / (1 + tp**2 * w**2))
    dphase = -w * (Kp.theta - Km.theta) + np.arctan(tm * w) - np.arctan(tp * w)
    # two formulas for one ratio: round-off
    np.testing.assert_allclose(pi[0, 0], mag * np.exp(1j * dphase), rtol=1e-12)
    np.testing.assert_allclose(pi[2], 1.0)


def test_toml_scenario_round_trip(tmp_path, mill):
    f = tmp_path / "s.toml"
    f.write_text(
        'name = "slow-jt"\n[[channel]]\noutput = "JT"\ninput = "MFO"\ngain = 0.7\n'
        "delay_shift = 0.002\n"
    )
    s = check_scenario_file(f, mill)
    assert s.name == "slow-jt"
    (c,) = s.channels
    assert (c.output, c.input, c.gain, c.pole, c.delay, c.delay_shift) == (
        "JT",
        "MFO",
        0.7,
        1.0,
        1.0,
        0.002,
    )
    assert load_scenario(_write(tmp_path, s.to_toml())) == s


def _write(tmp_path, text):
    f = tmp_path / "w.toml"
    f.write_text(text)
    return f


@pytest.mark.parametrize(
    ("text", "pattern"),
    [
        (
            '[[channel]]\noutput = "JT"\ninput = "MFO"\ngian = 0.7\n',
            r"w\.toml:4: unknown key 'gian'",
        ),
        (
            '[[channel]]\noutput = "JT"\ninput = "MFO"\n\n'
            '[[channel]]\noutput = "XX"\ninput = "MFO"\n',
            r"w\.toml:6: .*output 'XX'",
        ),
        ('[[channel]]\noutput = "JT"\ninput = "ORE"\n', r"w\.toml:3: .*input 'ORE'"),
        ('[[channel]]\noutput = "JT"\ninput = "MFO"\ngain = "big"\n', r"w\.toml:4: gain = 'big'"),
        ("colour = 1\n", r"w\.toml:1: unknown top-level key 'colour'"),
        ('[[channel]]\ninput = "MFO"\n', r"needs output"),
        ("[[channel]\n", r"not valid TOML"),
        ('[[channel]]\noutput = "JT"\ninput = "MFO"\ndelay_shift = -1.0\n', r"negative delay"),
    ],
)
def test_bad_scenario_files_name_the_line(tmp_path, mill, text, pattern):
    with pytest.raises(ScenarioError, match=pattern):
        check_scenario_file(_write(tmp_path, text), mill)


def test_unknown_builtin_is_an_error():
    with pytest.raises(ScenarioError, match="neither a built-in"):
        load_scenario("papr")


def test_a_channel_changing_during_the_run_follows_its_ramp_exactly():
    # truth: each element of the model filtered on the recorded MVs, plus for the changing
    # channel (gain − 1) × its element filtered on share(t)·u (the change acting on the MV
    # from its start on, in closed form)
    from mpmkit.models import mill

    model = mill()
    start, ramp = 5.0, "2h"  # h (model units) and a duration
    sc = Scenario("drop", (ChannelMismatch("JT", "MFO", gain=0.7, start=start, ramp=ramp),))
    assert sc.varying and not sc.initial().channels
    rec = simulate(model, sc, "dither", duration=10.0, seed=4)
    i, j = model.output_index("JT"), model.input_index("MFO")
    du = rec.u - model.u_op
    share = np.clip((rec.time - start) / 2.0, 0.0, 1.0)
    want = np.zeros(rec.n_samples)
    for jj in range(3):
        e = model.G[i, jj]
        if e is not None:
            want += e.discretize(model.sample_time).filter(du[:, jj])
    e = model.G[i, j].discretize(model.sample_time)
    want += (0.7 - 1) * e.filter(share * du[:, j])
    got = rec.y[:, i] - model.y_op[i]
    # the same linear filters two ways (the plant's realisation vs the elements): round-off
    # of 3,600-step recursions on O(0.01) outputs, ~1e-14: 1e-9
    assert np.max(np.abs(got - want)) < 1e-9
    # JT/MFO integrates: after the ramp its rate is 0.7 × the model's, its level continuous
    assert np.max(np.abs(np.diff(got))) < 10 * np.std(np.diff(got))  # no jump: 10 SDs
    # before the start the run is the run without the change, sample for sample
    ref = simulate(model, "none", "dither", duration=10.0, seed=4)
    before = rec.time < start
    # the same QPs in this process (the plant differs only later): round-off, 1e-9
    assert np.allclose(rec.u[before], ref.u[before], rtol=0, atol=1e-9)
    # the metadata keeps when: a record of it reads back the same scenario
    back = Scenario.from_dict(rec.meta["scenario"])
    assert back.channels[0].start == 5.0 and back.channels[0].ramp == "2h"


def test_bad_change_times_are_refused_with_the_channel_named(tmp_path):
    with pytest.raises(ScenarioError, match="JT/MFO: start=-1"):
        ChannelMismatch("JT", "MFO", gain=0.7, start=-1.0)
    with pytest.raises(ScenarioError, match=r"JT/MFO: .*soon"):
        ChannelMismatch("JT", "MFO", gain=0.7, start="soon")
    f = tmp_path / "s.toml"
    f.write_text('[[channel]]\noutput = "JT"\ninput = "MFO"\ngain = 0.7\nstart = true\n')
    with pytest.raises(ScenarioError, match=r"s.toml:5: start = True is not a duration"):
        load_scenario(f)
    f.write_text('[[channel]]\noutput = "JT"\ninput = "MFO"\ngain = 0.7\nstart = "7d"\n')
    assert load_scenario(f).channels[0].time_in("start", "h") == 168.0
