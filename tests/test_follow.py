"""A followed file keeps its identity: replaced, truncated, rewritten or deleted, the
follow stops and says what happened, after the timeline of what came before is written.
"""

import os
import subprocess
import sys
import time

import pytest

from mpmkit import mill, simulate
from mpmkit.data import read_record
from mpmkit.monitoring import FollowedFileChanged, Follower, Monitor, MonitorSettings

NOISE = {"PSE": 0.0005, "JT": 0.0005, "SLEV": 0.05}


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Two 4-h CSV records of different runs (seeds), the second's start differs."""
    d = tmp_path_factory.mktemp("runs")
    a = simulate(mill(), "none", "dither", duration=4.0, seed=5, noise=NOISE)
    b = simulate(mill(), "none", "dither", duration=4.0, seed=6, noise=NOISE)
    return a.write(d / "a.csv"), b.write(d / "b.csv")


def _follower(path):
    mon = Monitor(mill(), MonitorSettings(window="1h", every="30min"))
    return Follower(path, mon, lambda p: read_record(p, model=mill()))


def _started(tmp_path, run, n=None):
    """``live.csv`` holding the first ``n`` lines of ``run`` (all: None), and a follower
    that has read it."""
    live = tmp_path / "live.csv"
    live.write_text("".join(_lines(run, n)), encoding="utf-8")
    f = _follower(live)
    f.update()
    return live, f


def _lines(path, n=None):
    lines = path.read_text(encoding="utf-8").splitlines(keepends=True)
    return lines if n is None else lines[:n]


def test_rows_appended_are_read_as_the_continuation(tmp_path, runs):
    live, f = _started(tmp_path, runs[0], 900)
    with open(live, "a", encoding="utf-8") as fh:
        fh.writelines(_lines(runs[0])[900:])
    f.update()
    assert f.monitor.n_seen == read_record(runs[0], model=mill()).n_samples
    f.close()


def test_a_file_replaced_by_another_runs_file_stops_the_follow(tmp_path, runs):
    live, f = _started(tmp_path, runs[0], 900)
    other = tmp_path / "other.csv"
    other.write_text("".join(_lines(runs[1])), encoding="utf-8")
    os.replace(other, live)  # longer, so its rows past the old length look like new ones
    with pytest.raises(FollowedFileChanged, match=r"live\.csv: was replaced by another file"):
        f.update()
    f.close()


def test_a_truncated_file_stops_the_follow(tmp_path, runs):
    live, f = _started(tmp_path, runs[0])
    size = live.stat().st_size
    with open(live, "r+", encoding="utf-8") as fh:  # cut to its first 2 h, same inode
        fh.truncate(len("".join(_lines(runs[0], 722)).encode()))
    with pytest.raises(FollowedFileChanged, match=rf"truncated from {size:,} to"):
        f.update()
    f.close()


def test_a_file_rewritten_in_place_stops_the_follow(tmp_path, runs):
    live, f = _started(tmp_path, runs[0], 900)
    with open(live, "w", encoding="utf-8") as fh:  # same inode, another run's rows
        fh.writelines(_lines(runs[1]))
    with pytest.raises(FollowedFileChanged, match=r"was rewritten \(its first 4,096 bytes"):
        f.update()
    f.close()


def test_an_atomic_save_with_the_same_beginning_is_read_on_with_a_note(tmp_path, runs):
    live, f = _started(tmp_path, runs[0], 900)
    tmp = tmp_path / ".live.csv.tmp"
    tmp.write_text("".join(_lines(runs[0])), encoding="utf-8")
    os.replace(tmp, live)  # a new inode holding the old rows and more
    f.update()
    assert f.monitor.n_seen == read_record(runs[0], model=mill()).n_samples
    assert any("saved anew (another inode)" in n for n in f.notes)
    f.close()


def test_a_deleted_file_stops_the_follow_and_the_timeline_is_written(tmp_path, runs):
    live = tmp_path / "live.csv"
    live.write_text("".join(_lines(runs[0])), encoding="utf-8")
    page = tmp_path / "t.html"
    out = tmp_path / "w.jsonl"
    mon = subprocess.Popen(
        [sys.executable, "-m", "mpmkit", "monitor", str(live), "--model", "mill", "--window",
         "1h", "--every", "30min", "--follow", "--poll", "0.1", "--json", str(out), "--html",
         str(page)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    deadline = time.time() + 120
    while time.time() < deadline and not (out.exists() and out.read_text().count("\n") >= 2):
        time.sleep(0.1)
    live.unlink()
    stdout, stderr = mon.communicate(timeout=120)
    assert mon.returncode == 2, stderr
    assert "live.csv: was deleted while followed; the follow stops" in stderr
    assert "Traceback" not in stderr
    assert page.exists() and "<html" in page.read_text(encoding="utf-8").lower()
    assert "updates" in stdout


def test_a_parquet_file_written_anew_with_more_rows_is_read_on(tmp_path):
    a = simulate(mill(), "none", "dither", duration=4.0, seed=5, noise=NOISE)
    live = tmp_path / "live.parquet"

    def part(n):
        from mpmkit.data import Record

        Record(time=a.time[:n], u=a.u[:n], y=a.y[:n], r=a.r[:n], model=a.model,
               meta=a.meta).write(live, force=True)  # fmt: skip

    part(900)
    f = _follower(live)
    f.update()
    part(1440)  # a Parquet file grows only by being written anew: a new inode, new bytes
    f.update()
    assert f.monitor.n_seen == 1440
    b = simulate(mill(), "none", "dither", duration=4.0, seed=6, noise=NOISE)
    b.write(live, force=True)  # another run's file of the same length and start time
    f._seen.clear()  # as if its size and time had changed too
    with pytest.raises(FollowedFileChanged, match="replaced by another file"):
        f.update()
    f.close()


def test_a_file_removed_from_a_followed_folder_after_it_was_read_is_a_note(tmp_path, runs):
    folder = tmp_path / "hours"
    folder.mkdir()
    lines = _lines(runs[0])
    head = lines[:2]  # the metadata line and the header
    (folder / "a.csv").write_text("".join(lines[:722]), encoding="utf-8")
    f = _follower(folder)
    f.update()
    (folder / "b.csv").write_text("".join(head + lines[722:]), encoding="utf-8")
    (folder / "a.csv").unlink()  # a retention job
    f.update()
    assert any("a.csv: removed from the folder after it was read" in n for n in f.notes)
    assert f.monitor.n_seen == read_record(runs[0], model=mill()).n_samples
    f.close()
