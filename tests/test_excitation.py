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
