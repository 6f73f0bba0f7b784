"""Set-point excitation: the PRBS hold in samples or as a duration, its amplitude."""

import numpy as np
import pytest

import mpmkit
from mpmkit import Excitation
from mpmkit.cli import main
from mpmkit.errors import MpmkitError
from mpmkit.models import wood_berry


def test_hold_as_a_duration_is_converted_by_the_model_time_unit(mill):
    wb = wood_berry()
    assert Excitation(kind="prbs", prbs_hold="30min").hold_samples(mill) == 180
    assert Excitation(kind="prbs", prbs_hold="0.5h").hold_samples(mill) == 180
    assert Excitation(kind="prbs", prbs_hold="30min").hold_samples(wb) == 30
    assert Excitation(kind="prbs", prbs_hold="30").hold_samples(wb) == 30  # model unit: min
    assert Excitation(kind="prbs", prbs_hold=7).hold_samples(wb) == 7  # int: samples
    assert Excitation(kind="prbs").hold_samples(mill) == 6
    with pytest.raises(MpmkitError, match="whole number of samples"):
        Excitation(kind="prbs", prbs_hold="25s").hold_samples(mill)
    for bad in ("thirty", "-5min", 2.5, 0):
        with pytest.raises(MpmkitError):
            Excitation(kind="prbs", prbs_hold=bad)


def test_prbs_holds_its_level_at_the_dither_amplitude(mill):
    exc = Excitation(kind="prbs", prbs_hold="30min")
    r = exc.setpoints(mill, 1800, np.random.default_rng(0)) - mill.y_op
    sigma = np.array(list(exc.sigmas(mill).values()))
    # ±σ exactly up to round-off (assert_allclose's default rtol 1e-7)
    np.testing.assert_allclose(np.abs(r), np.broadcast_to(sigma, r.shape))
    blocks = r.reshape(10, 180, 3)
    assert np.all(blocks == blocks[:, :1, :])  # constant within each 30 min block
    assert np.any(blocks[1:, 0] != blocks[:-1, 0])  # and switching between blocks
    # a duration equal to the default is the default
    same = Excitation(kind="prbs", prbs_hold="60s").setpoints(mill, 600, np.random.default_rng(1))
    default = Excitation(kind="prbs").setpoints(mill, 600, np.random.default_rng(1))
    assert np.array_equal(same, default)


def test_record_states_the_hold_in_samples_and_time():
    rec = mpmkit.simulate(
        wood_berry(), "none", Excitation(kind="prbs", prbs_hold="30min"), duration="3h"
    )
    assert rec.meta["excitation"]["hold"] == 30
    assert rec.meta["excitation"]["hold_time"] == 30.0
    assert rec.meta["excitation"]["sigma"] == {"XD": 0.1, "XB": 0.05}


def test_cli_prbs_hold(tmp_path, capsys):
    out = tmp_path / "p.csv"
    base = ["simulate", "--excitation", "prbs", "--duration", "2h", "--out", str(out), "--force"]
    assert main([*base, "--prbs-hold", "30min"]) == 0
    assert mpmkit.read_record(out).meta["excitation"]["hold"] == 180
    capsys.readouterr()
    assert main([*base, "--prbs-hold", "25s"]) == 2
    assert "--prbs-hold" in capsys.readouterr().err
    dither = ["simulate", "--duration", "1h", "--prbs-hold", "30min", "--out", str(out), "--force"]
    assert main(dither) == 2
    assert "prbs only" in capsys.readouterr().err


def test_exclude_takes_one_band_or_several_and_a_band_must_lie_below_nyquist(tmp_path):
    """`exclude = [0.1, 0.2]` (one band, as `band` is written) failed with "'float' object
    is not iterable", and with units with a band of characters; a band above the Nyquist
    frequency was accepted and gave no signal."""
    from mpmkit.errors import ScenarioError
    from mpmkit.simulation import load_excitation

    head = '[[signal]]\ncv = "PSE"\nfamily = "multisine"\namplitude = 0.001\n'
    for text, bands in (
        ('exclude = ["1rad/h", "2rad/h"]', 1),
        ("exclude = [1.0, 2.0]", 1),
        ('exclude = [["1rad/h", "2rad/h"], [5.0, 6.0]]', 2),
    ):
        f = tmp_path / "e.toml"
        f.write_text(head + text + "\n")
        sig = load_excitation(str(f)).signals["PSE"][0]
        assert len(sig.exclude) == bands
    f.write_text(head + "exclude = [1.0, 2.0, 3.0]\n")
    with pytest.raises(ScenarioError, match=r"each band is a pair \[low, high\]"):
        load_excitation(str(f))
    f.write_text(head + 'band = ["2000rad/h", "3000rad/h"]\n')
    with pytest.raises(ScenarioError, match=r"lies above the Nyquist frequency 1131 rad/h"):
        mpmkit.simulate(excitation=load_excitation(str(f)), hours=1)
