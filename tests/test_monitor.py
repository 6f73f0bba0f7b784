"""Online monitoring: alarms against a known change, silence on the null, noise told apart,
incremental updates equal to a batch run, and --follow on a file another process writes.

Truths that do not come from the code under test: the simulated change (channel, size,
start time), a null plant, a noise change made by hand on the recorded CV.
"""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from mpmkit.cli import main
from mpmkit.data import Record
from mpmkit.errors import DataError, SettingsError
from mpmkit.models import mill
from mpmkit.monitoring import Monitor, MonitorSettings
from mpmkit.simulation import ChannelMismatch, Scenario, simulate

NOISE = {"PSE": 5e-4, "JT": 5e-4, "SLEV": 0.05}
#: 12-h windows every hour, 4 days: the JT/MFO gain falls 30 % at 48 h.
SETTINGS = MonitorSettings(window="12h", every="1h")


def _run(scenario, seed: int, hours: float = 96.0) -> Record:
    return simulate(mill(), scenario, "dither", duration=hours, seed=seed, noise=NOISE)


@pytest.fixture(scope="module")
def fault():
    sc = Scenario("drop", (ChannelMismatch("JT", "MFO", gain=0.7, start="48h"),))
    return _run(sc, seed=1)


def test_a_gain_drop_raises_one_alarm_naming_channel_direction_and_start(fault):
    mon = Monitor(mill(), SETTINGS)
    mon.run(fault)
    model_alarms = [a for a in mon.alarms if a.kind == "model"]
    assert len(model_alarms) == 1, [a.text() for a in mon.alarms]
    a = model_alarms[0]
    assert (a.output, a.input, a.parameter, a.direction) == ("JT", "MFO", "gain", "lower")
    # physical margins of a 2-h-window monitor on a noisy week (not round-off):
    assert 48.0 < a.raised_at <= 48.0 + 12.0  # within 12 h of the change
    assert abs(a.start - 48.0) <= 3.0  # the start, within ±3 h
    # the range may begin at the change itself: block ends are sums of 10-s samples in
    # hours, 1e-9 h covers their round-off
    assert a.start_range[0] <= 48.0 + 1e-9 <= a.start_range[1] + 1.0
    # after the change has filled a window, the estimate is the truth within its interval
    last = mon.results[-1]
    jt_mfo = next(c for c in last.channels if (c["output"], c["input"]) == ("JT", "MFO"))
    lo, hi = jt_mfo["gain"]["ci"]
    assert lo < 0.7 < hi and hi < 0.95
    # the running line counts the alarm as active long after the update that raised it
    raised = next(r for r in mon.results if r.alarms and r.alarms[0].kind == "model")
    assert "alarms 1 active, 1 new" in raised.line("h")
    assert "alarms 1 active, 0 new" in last.line("h") and last.to_dict()["active_alarms"] == 1


def test_the_null_plant_raises_no_alarm_and_a_noisier_sensor_only_a_noise_change():
    rec = _run("none", seed=2)
    mon = Monitor(mill(), SETTINGS)
    mon.run(rec)
    assert mon.alarms == []
    assert all(w.false_alarms_per_30_days < 1.0 for w in mon.results)
    # JT's measurement noise doubled from 48 h on (added to the record by hand)
    y = rec.y.copy()
    later = rec.time >= 48.0
    rng = np.random.default_rng(5)
    y[later, 1] += rng.standard_normal(later.sum()) * NOISE["JT"] * np.sqrt(3.0)
    noisy = Record(time=rec.time, u=rec.u, y=y, r=rec.r, model=rec.model, meta=rec.meta)
    mon = Monitor(mill(), SETTINGS)
    mon.run(noisy)
    assert [(a.kind, a.output, a.direction) for a in mon.alarms] == [("noise", "JT", "noisier")]
    # a window's σ estimate from ~700 samples: SE ~3 %, 10 % is 3 SEs
    assert mon.results[-1].rows[1]["sigma_ratio"] == pytest.approx(2.0, rel=0.1)


def test_feeding_in_pieces_gives_the_windows_of_one_batch(fault):
    batch = Monitor(mill(), SETTINGS)
    batch.run(fault)
    pieces = Monitor(mill(), SETTINGS)
    rng = np.random.default_rng(0)
    cuts = np.sort(rng.choice(np.arange(1, fault.n_samples), size=40, replace=False))
    for lo, hi in zip(np.r_[0, cuts], np.r_[cuts, fault.n_samples], strict=True):
        pieces.feed(fault.u[lo:hi], fault.y[lo:hi], fault.time[lo:hi])
    assert len(pieces.results) == len(batch.results) > 0
    for a, b in zip(pieces.results, batch.results, strict=True):
        assert a.end == b.end
        for ca, cb in zip(a.channels, b.channels, strict=True):
            # the same windows fitted by the same code in this process (only the buffering
            # differs): equal to round-off
            assert ca["gain"]["ratio"] == pytest.approx(cb["gain"]["ratio"], rel=1e-9, abs=1e-12)
    assert [x.text() for x in pieces.alarms] == [x.text() for x in batch.alarms]


def test_bad_settings_and_data_are_named():
    with pytest.raises(SettingsError, match="whole number"):
        Monitor(mill(), MonitorSettings(window="90min", every="1h"))
    with pytest.raises(SettingsError, match="every"):
        Monitor(mill(), MonitorSettings(every="7s"))
    mon = Monitor(mill(), SETTINGS)
    with pytest.raises(DataError, match="NaN"):
        mon.feed(np.full((5, 3), np.nan), np.zeros((5, 3)))
    with pytest.raises(DataError, match="3 MV and 3 CV"):
        mon.feed(np.zeros((5, 2)), np.zeros((5, 3)))


def test_cli_monitor_writes_json_lines_a_timeline_and_refuses_bad_input(fault, tmp_path, capsys):
    data = fault.write(tmp_path / "d.parquet")
    out = tmp_path / "m.jsonl"
    html = tmp_path / "t.html"
    args = ["monitor", str(data), "--window", "12h", "--json", str(out), "--plot",
            str(tmp_path / "t.png"), "--html", str(html)]  # fmt: skip
    assert main(args) == 0
    text = capsys.readouterr().out
    assert "ALARM JT/MFO gain lower" in text
    lines = [json.loads(x) for x in out.read_text(encoding="utf-8").splitlines()]
    mon = Monitor(mill(), SETTINGS)
    first = (mon.n_warm + mon.n_window) * fault.model.sample_time  # warm-up and a window
    assert len(lines) == round(96 - first) + 1  # one an hour from the first full window on
    assert sum(len(x["alarms"]) for x in lines) == 1
    assert (tmp_path / "t.png").stat().st_size > 10_000 and "data:image/png" in html.read_text()
    assert main(args) == 2  # outputs exist: refused without --force
    assert "exists" in capsys.readouterr().err
    assert (
        main(["monitor", str(data), "--window", "90min", "--json", str(tmp_path / "x.jsonl")]) == 2
    )
    assert "whole number" in capsys.readouterr().err
    assert main(["monitor", str(tmp_path / "none.csv")]) == 2
    assert "no such file" in capsys.readouterr().err
    assert main(["monitor", str(data), "--window", "100h"]) == 2  # longer than the data
    assert "the first window needs" in capsys.readouterr().err


_WRITER = """
import sys, time
src, dst, chunk = sys.argv[1], sys.argv[2], int(sys.argv[3])
lines = open(src, encoding="utf-8").read().splitlines(keepends=True)
head = [x for x in lines[:3] if not x[0].isdigit()]
body = lines[len(head):]
with open(dst, "w", encoding="utf-8") as f:
    f.writelines(head)
    f.flush()
    for k in range(0, len(body), chunk):
        part = body[k:k + chunk]
        f.writelines(part[:-1])
        last = part[-1]
        f.write(last[: len(last) // 2])  # half a line, as a historian mid-write
        f.flush()
        time.sleep(0.15)
        f.write(last[len(last) // 2 :])
        f.flush()
print("done", flush=True)
"""


def test_follow_picks_up_each_new_hour_of_a_file_another_process_writes(tmp_path):
    rec = simulate(mill(), "none", "dither", duration=9.0, seed=3, noise=NOISE)
    src = rec.write(tmp_path / "src.csv")
    dst = tmp_path / "live.csv"
    writer = tmp_path / "writer.py"
    writer.write_text(_WRITER, encoding="utf-8")
    w = subprocess.Popen([sys.executable, str(writer), str(src), str(dst), "360"],
                         stdout=subprocess.PIPE, text=True)  # fmt: skip
    while not dst.exists():
        time.sleep(0.05)
    out = tmp_path / "live.jsonl"
    mon = subprocess.Popen(
        [sys.executable, "-m", "mpmkit", "monitor", str(dst), "--model", "mill", "--window", "2h",
         "--every", "30min", "--follow", "--poll", "0.1", "--json", str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )  # fmt: skip
    assert w.wait(timeout=120) == 0
    deadline = time.time() + 60
    probe = Monitor(mill(), MonitorSettings(window="2h", every="30min"))
    first = (probe.n_warm + probe.n_window) * rec.model.sample_time
    want = round((9.0 - first) / 0.5) + 1  # updates once the whole file is in
    while time.time() < deadline:
        n = len(out.read_text().splitlines()) if out.exists() else 0
        if n >= want:
            break
        time.sleep(0.2)
    mon.send_signal(signal.SIGTERM)
    stdout, stderr = mon.communicate(timeout=60)
    assert mon.returncode == 0, stderr
    assert "stopped" in stdout and "Traceback" not in stderr
    windows = [json.loads(x) for x in out.read_text().splitlines()]
    ends = [x["end"] for x in windows]
    assert ends == sorted(ends) and len(windows) >= want
    # window ends are sample times (the subprocess's via JSON repr): round-off of a
    # product of a count and the sample time, far below pytest.approx's default 1e-6
    assert np.allclose(np.diff(ends), 0.5)
    # the same windows as a batch run over the finished file
    batch = Monitor(mill(), MonitorSettings(window="2h", every="30min"))
    batch.run(rec)
    assert [r.end for r in batch.results][: len(ends)] == pytest.approx(ends)


@pytest.mark.parametrize("stop", [signal.SIGINT, signal.SIGHUP])
def test_follow_reads_a_folder_of_hourly_files_and_stops_on_ctrl_c(tmp_path, stop):
    """Ctrl-C and SIGHUP (the terminal closed) stop a follow cleanly, what was read kept."""
    rec = simulate(mill(), "none", "dither", duration=6.0, seed=4, noise=NOISE)
    n_hour = round(1.0 / rec.model.sample_time)
    folder = tmp_path / "hours"
    folder.mkdir()

    def hour(k: int) -> None:
        s = slice(k * n_hour, (k + 1) * n_hour)
        part = Record(time=rec.time[s], u=rec.u[s], y=rec.y[s], r=rec.r[s], model=rec.model,
                      meta=rec.meta)  # fmt: skip
        part.write(folder / f"h{k:02d}.parquet")

    hour(0)
    out = tmp_path / "f.jsonl"

    def default_hup() -> None:  # as from a terminal: the suite itself may run under nohup
        signal.signal(signal.SIGHUP, signal.SIG_DFL)

    mon = subprocess.Popen(
        [sys.executable, "-m", "mpmkit", "monitor", str(folder), "--window", "2h", "--every",
         "30min", "--follow", "--poll", "0.1", "--json", str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, preexec_fn=default_hup,
    )  # fmt: skip
    for k in range(1, 6):
        time.sleep(0.4)
        hour(k)
    probe = Monitor(mill(), MonitorSettings(window="2h", every="30min"))
    want = round((6.0 - (probe.n_warm + probe.n_window) * rec.model.sample_time) / 0.5) + 1
    deadline = time.time() + 60
    while time.time() < deadline and (
        not out.exists() or len(out.read_text().splitlines()) < want
    ):
        time.sleep(0.2)
    mon.send_signal(stop)
    stdout, stderr = mon.communicate(timeout=60)
    assert mon.returncode == 0, stderr
    assert "stopped" in stdout and "Traceback" not in stderr
    ends = [json.loads(x)["end"] for x in out.read_text().splitlines()]
    batch = Monitor(mill(), MonitorSettings(window="2h", every="30min"))
    batch.run(rec)
    assert ends == pytest.approx([r.end for r in batch.results])  # sample times: round-off


def test_a_gap_in_the_record_raises_no_false_alarm(tmp_path, capsys):
    # 3 h of rows missing from a null run: the integrating SLEV row used to see the level
    # it had reached as a gain change (each segment now has its own constant)
    from mpmkit.data import read_record

    rec = _run("none", seed=0)
    keep = ~((rec.time >= 40.0) & (rec.time < 43.0))
    cut = Record(time=rec.time[keep], u=rec.u[keep], y=rec.y[keep], r=rec.r[keep],
                 model=rec.model, meta=rec.meta)  # fmt: skip
    back = read_record(cut.write(tmp_path / "gap.parquet"))
    assert len(back.segment_slices()) == 2
    mon = Monitor(mill(), SETTINGS)
    mon.run(back)
    assert mon.alarms == [], [a.text() for a in mon.alarms]
    # the command says so
    assert main(["monitor", str(tmp_path / "gap.parquet"), "--window", "12h", "--quiet"]) == 0
    err = capsys.readouterr().err
    assert "gap from 39.9972 to 43 h" in err and "warm-up" in err and "jump" not in err


def test_a_delay_shift_is_named_a_delay_change_on_a_plant_with_dead_times():
    # truth: XD/R's dead time grows by 3 samples (1 → 4 min) at 48 h on the Wood–Berry
    # column; the linear screen sees part of it as gain, the confirming fit names the delay
    from mpmkit.models import wood_berry

    m = wood_berry()
    sc = Scenario("later", (ChannelMismatch("XD", "R", delay_shift=3.0, start="48h"),))
    rec = simulate(m, sc, "dither", duration="96h", seed=0, noise={"XD": 0.05, "XB": 0.05})
    mon = Monitor(m, MonitorSettings(window="12h", every="1h"))
    mon.run(rec)
    assert [(a.output, a.input, a.parameter, a.direction) for a in mon.alarms] == [
        ("XD", "R", "delay", "longer")
    ], [a.text() for a in mon.alarms]
    a = mon.alarms[0]
    # physical margins: the interval covers the true shift, the alarm within 12 h (in min)
    assert a.ci[0] < 3.0 < a.ci[1] and 2880.0 < a.raised_at <= 2880.0 + 720.0
    assert a.start_range[0] <= 2880.0 < a.start_range[1]
    # every window after the alarm reads the row in its words, none against them: the
    # screen, linearised at the model, misreads a change this large (as a gain)
    after = [r for r in mon.results if r.end > a.raised_at]
    assert after
    said = [c["delay"]["verdict"] for r in after for c in r.channels if c["output"] == "XD"
            and c["input"] == "R"]  # fmt: skip
    assert said.count("longer") >= len(said) // 2, said  # the alarm's word, not silence
    # no update states a direction the full diagnosis has not confirmed: the screen's own
    # directions are candidates (kept as screen_verdict), not words
    for r in mon.results:
        for c in r.channels:
            if not c["source"].startswith("screen"):
                continue
            for part in ("gain", "dynamics", "delay"):
                if c[part]["verdict"] in ("higher", "lower", "inverted", "faster", "slower",
                                          "longer", "shorter"):  # fmt: skip
                    assert c[part]["note"] == "the active alarm's diagnosis", (r.end, c)
                    # the alarm's reading (its confirming fit, refreshed by the full
                    # diagnosis of the data since its start), not the screen's: its
                    # interval holds the true 3 min, the screen's (a gain) did not
                    lo, hi = c[part]["ci"]
                    assert lo < 3.0 < hi and c[part]["difference"] != c[part]["screen"].get(
                        "difference"
                    )
                    # the estimate over a 1-min sample: one division, round-off
                    d = c[part]["difference"]
                    assert c[part]["difference_samples"] == pytest.approx(d / 1.0)
    for r in after:
        for c in r.channels:
            if c["output"] != "XD":
                continue
            for part in ("gain", "dynamics", "delay"):
                want = "longer" if (c["input"], part) == ("R", "delay") else None
                word = c[part]["verdict"]
                assert word == want or word in ("none", "inconclusive", None), (r.end, c)


def test_an_mv_the_controller_holds_leaves_its_channels_undecided_not_alarmed(tmp_path):
    # SFW held by a rate limit of 1e-9 m³/h a sample (in manual) on a null plant: its
    # regressors never move, so its channels must be undecided, no alarm raised, and the
    # JSON stay valid (a still column used to be solved into sd = 0 and NaN σ)
    from mpmkit.control import MPCTuning

    tuning = MPCTuning(rate_limits=(1e9, 1e9, 1e-9))
    rec = simulate(mill(), "none", "dither", duration=48.0, seed=3, noise=NOISE, tuning=tuning)
    assert np.ptp(rec.u[:, 2]) < 1e-6
    path = rec.write(tmp_path / "held.parquet")
    out = tmp_path / "held.jsonl"
    assert main(["monitor", str(path), "--window", "12h", "--json", str(out), "--quiet"]) == 0
    lines = [json.loads(x) for x in out.read_text().splitlines()]
    assert lines and not [a for x in lines for a in x["alarms"] if a["kind"] == "model"]
    last = {(c["output"], c["input"]): c for c in lines[-1]["channels"]}
    assert last[("JT", "SFW")]["gain"]["verdict"] == "inconclusive"


def test_a_change_after_a_gap_is_still_found_on_time(tmp_path):
    sc = Scenario("up", (ChannelMismatch("SLEV", "CFF", gain=1.3, start="48h"),))
    rec = _run(sc, seed=1)
    keep = ~((rec.time >= 44.0) & (rec.time < 45.0))
    cut = Record(time=rec.time[keep], u=rec.u[keep], y=rec.y[keep], r=rec.r[keep],
                 model=rec.model, meta=rec.meta)  # fmt: skip
    mon = Monitor(mill(), SETTINGS)
    mon.run(cut)
    found = [a for a in mon.alarms if (a.output, a.input, a.parameter) == ("SLEV", "CFF", "gain")]
    assert found and found[0].direction == "higher" and found[0].raised_at <= 48.0 + 8.0
    assert found[0].ci[0] < 1.3 < found[0].ci[1]
    # the start's search spans the gap: each segment keeps its own constant there too
    assert abs(found[0].start - 48.0) <= 1.0  # physical margin: the start within ±1 h


def test_a_folder_file_with_one_row_is_waited_for(tmp_path):
    from mpmkit.data import read_record
    from mpmkit.monitoring import Follower

    rec = _run("none", seed=0, hours=2.0)
    folder = tmp_path / "f"
    folder.mkdir()
    rec.write(folder / "h00.csv")
    lines = (folder / "h00.csv").read_text().splitlines(keepends=True)
    (folder / "h01.csv").write_text("".join(lines[:3]))  # metadata, header, one row
    fol = Follower(folder, Monitor(mill(), MonitorSettings(window="1h", every="30min")),
                   lambda p: read_record(p))  # fmt: skip
    fol.update()  # no error: the second file is not complete yet
    assert fol.monitor.n_seen == rec.n_samples


def test_a_confirmed_pole_on_an_integrating_channel_is_an_alarm_not_a_crash(fault):
    # the screen has no pole column for an integrating channel; the confirming fit can
    # still find one ("faster": the plant has a pole): the alarm takes the row's start
    mon = Monitor(mill(), SETTINGS)
    mon.run(fault)
    res = mon.results[-1]
    c = next(c for c in res.channels if (c["output"], c["input"]) == ("JT", "SFW"))
    assert c["integrating"]
    confirmed = {("JT", "SFW"): {**c, "dynamics": {"verdict": "faster", "plant_pole": 0.5,
                                                   "ci": [0.3, 0.7]}}}  # fmt: skip
    alarms = mon._confirmed_alarms("JT", confirmed, res)
    assert [(a.parameter, a.direction, a.estimate) for a in alarms] == [
        ("dynamics", "faster", 0.5)
    ]


def test_a_gap_inside_the_reference_window_leaves_its_noise_model_white():
    # truth: the noise is white (AR(0), σ 0.0005 on PSE and JT); a 1-h gap at 8 h inside
    # the reference window must not give the noise model an AR term or move σ
    rec = _run("none", seed=0, hours=48.0)
    keep = ~((rec.time >= 8.0) & (rec.time < 9.0))
    cut = Record(time=rec.time[keep], u=rec.u[keep], y=rec.y[keep], r=rec.r[keep],
                 model=rec.model, meta=rec.meta,
                 segments=(0, int(np.argmax(rec.time[keep] >= 9.0))))  # fmt: skip
    mon = Monitor(mill(), SETTINGS)
    mon.run(cut)
    assert [row.ar.size - 1 for row in mon.rows] == [0, 0, 0]
    for row, sigma in zip(mon.rows, (NOISE["PSE"], NOISE["JT"], NOISE["SLEV"]), strict=True):
        # the reference σ from ~17,000 samples (48 h less the warm-up): SE < 1 %, 5 %
        assert row.sigma_ref == pytest.approx(sigma, rel=0.05)
    assert mon.alarms == []


def test_an_alarm_on_a_change_never_seen_within_tolerance_says_it_may_predate_the_record():
    """A mismatch present from the record's start was reported as "started ≈ 180 min
    (between 120 and 540 min)": a start the data cannot show. An alarm whose parameter
    was never within tolerance since monitoring began says so."""
    from mpmkit.monitoring._alarms import Alarm

    args = ("model", "TR", "FC", "gain", "lower", 600.0, 180.0, (120.0, 540.0), 0.78)
    seen = Alarm(*args, (0.73, 0.82), "min")
    never = Alarm(*args, (0.73, 0.82), "min", from_start=True)
    assert "started ≈ 180 min" in seen.text() and "monitoring began" not in seen.text()
    assert "never within tolerance since monitoring began: present from the start, or " in (
        never.text()
    )
    assert never.to_dict()["from_start"] is True


def test_a_noise_free_record_is_monitored_to_its_end():
    # exact data leave a split's residual sum at round-off, possibly below 0: dating the
    # change (here the noise alarm's) must still find its best cut (it raised on an empty
    # band of cuts)
    from mpmkit.models import wood_berry
    from mpmkit.monitoring import Monitor, MonitorSettings
    from mpmkit.simulation import simulate

    m = wood_berry()
    rec = simulate(m, "wood-berry-drift", duration=1200, seed=1)  # 1200 samples of 1 min
    windows = Monitor(m, MonitorSettings(window=200, every=50, warmup=0)).run(rec)
    assert len(windows) == (1200 - 200) // 50 + 1  # one window per update, to the end
    assert windows[-1].end == rec.time[-1] + m.sample_time


def _wood_berry_change(channel: ChannelMismatch) -> Record:
    from mpmkit.models import wood_berry

    sc = Scenario("later", (channel,))
    return simulate(wood_berry(), sc, duration=2000, seed=2, noise={"XD": 0.01, "XB": 0.005})


def test_an_alarm_says_what_the_change_costs_and_the_truth_lies_in_its_interval():
    """Wood–Berry, XB/S gain ×1.6 from 600 min (the channel's control band ends at ×1.27):
    the alarm's cost interval holds the true plant's cost rise on the same profile, and
    the verdict is ``matters``; XD/R gain ×2 (its band reaches ×4) is ``harmless``."""
    from mpmkit.control import MPC
    from mpmkit.models import wood_berry
    from mpmkit.relevance import IMPACT_GRID, LinearController, frequency_grid, impact_of
    from mpmkit.relevance._channels import changed, replace_element

    model = wood_berry()
    rec = _wood_berry_change(ChannelMismatch("XB", "S", gain=1.6, start=600))
    mon = Monitor(model, MonitorSettings(window=200, every=50, warmup=0))
    mon.run(rec)
    (a,) = [a for a in mon.alarms if a.kind == "model"]
    assert (a.output, a.input, a.parameter, a.direction) == ("XB", "S", "gain", "higher")
    c = a.control
    assert c["verdict"] == "matters" and c["performance_loss"] == 0.1 and c["tuning"] == "given"
    assert "costs the MPC +" in a.text() and "(matters at +10 %)" in a.text()
    # the truth: the plant's XB/S gain ×1.6, costed on the profile of the alarm's impact
    lc = LinearController.of(MPC(model, rec.tuning), frequency_grid(IMPACT_GRID))
    _, prof = impact_of(mon._pmr.fits, mon._pmr.rows, model, rec.tuning, 0.1, controller=lc)
    Fr, Fv = prof.shaping(model, lc.w)
    G = replace_element(model.G, 1, 1, changed(model.G[1, 1], "gain", 1.6, False, 1.0))
    true = (
        float(lc.cost(lc.plant_response(G), Fr, Fv) / lc.cost(lc.plant_response(model.G), Fr, Fv))
        - 1
    )
    lo, hi = c["interval"]
    assert 0.1 < lo <= true <= hi, (lo, true, hi)
    harmless = Monitor(model, MonitorSettings(window=200, every=50, warmup=0))
    harmless.run(_wood_berry_change(ChannelMismatch("XD", "R", gain=2.0, start=600)))
    (b,) = [a for a in harmless.alarms if a.kind == "model"]
    assert b.control["verdict"] == "harmless" and b.control["interval"][1] < 0.1


def test_alarm_on_matters_lists_a_harmless_change_and_raises_one_that_matters(tmp_path, capsys):
    quiet = _wood_berry_change(ChannelMismatch("XD", "R", gain=2.0, start=600))
    data = quiet.write(tmp_path / "q.parquet")
    out = tmp_path / "q.jsonl"
    args = ["monitor", str(data), "--window", "200", "--every", "50", "--alarm-on", "matters",
            "--json", str(out), "--quiet"]  # fmt: skip
    assert main(args) == 0
    text = capsys.readouterr().out
    assert "ALARM XD/R" not in text and "not raised, XD/R gain higher" in text
    assert "harmless at +10 %" in text
    lines = [json.loads(x) for x in out.read_text(encoding="utf-8").splitlines()]
    assert not any(a["kind"] == "model" for x in lines for a in x["alarms"])
    assert sum(len(x["below_loss"]) for x in lines) == 1
    loud = _wood_berry_change(ChannelMismatch("XB", "S", gain=1.6, start=600))
    data = loud.write(tmp_path / "l.parquet")
    assert main(["monitor", str(data), "--window", "200", "--every", "50", "--alarm-on",
                 "matters", "--performance-loss", "20%", "--quiet"]) == 0  # fmt: skip
    assert "ALARM XB/S gain higher" in (t := capsys.readouterr().out)
    assert "(matters at +20 %)" in t
    with pytest.raises(SettingsError, match="alarm_on"):
        Monitor(mill(), MonitorSettings(alarm_on="sometimes"))


def test_a_batch_run_reports_progress_and_keeps_its_windows(tmp_path):
    from mpmkit.data import read_record
    from mpmkit.models import wood_berry
    from mpmkit.monitoring import Follower

    rec = _wood_berry_change(ChannelMismatch("XB", "S", gain=1.6, start=600))
    path = rec.write(tmp_path / "r.parquet")

    def windows(progress):
        mon = Monitor(wood_berry(), MonitorSettings(window=200, every=50, warmup=0))
        follower = Follower(path, mon, lambda p: read_record(p, wood_berry()))
        follower.progress = progress
        out = follower.update()
        follower.close()
        return [(w.end, [a.text() for a in w.alarms]) for w in out]

    calls = []
    with_bar = windows(lambda fed, total: calls.append((fed, total)))
    assert with_bar == windows(None)  # fed in pieces: the same windows and alarms
    fed = [c[0] for c in calls]
    assert fed == sorted(fed) and calls[-1] == (rec.n_samples, rec.n_samples)
    assert len(calls) >= 10
