"""``monitor --source opc.tcp://…``: a real OPC UA server (asyncua) this test starts on
127.0.0.1, publishing a simulated plant sample after sample, killed and started again
mid-run; the monitor must read every sample once: its updates equal a batch run's on the
same data."""

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from _servers import free_port
from mpmkit.cli import main
from mpmkit.models import wood_berry
from mpmkit.simulation import simulate

SERVER = Path(__file__).with_name("_opcua_server.py")
NODES = ["--node", "R=ns=2;i=1001", "--node", "S=ns=2;i=1002", "--node", "XD=ns=2;i=1003",
         "--node", "XB=ns=2;i=1004"]  # fmt: skip
WINDOW = ["--window", "200", "--every", "50", "--quiet"]


def _start(port: int, folder: Path) -> subprocess.Popen:
    cmd = [sys.executable, str(SERVER), "--port", str(port), "--data", str(folder / "plant.csv"),
           "--history", str(folder / "history.sql"), "--state", str(folder / "state.txt"),
           "--every", "0.01"]  # fmt: skip
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "ready", proc.stderr.read()[-2000:]
    return proc


def _published(folder: Path) -> int:
    try:
        return int((folder / "state.txt").read_text())
    except (OSError, ValueError):
        return 0


def _wait(what, seconds: float = 120.0) -> None:
    deadline = time.monotonic() + seconds
    while not what():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.1)


@pytest.fixture(scope="module")
def plant(tmp_path_factory):
    """600 one-minute samples of the drifted column, as the server publishes them and as
    a historian's CSV export of the same samples (the batch run's data)."""
    folder = tmp_path_factory.mktemp("opc")
    rec = simulate(wood_berry(), "wood-berry-drift", "dither", duration=600.0, seed=5,
                   noise={"XD": 0.01, "XB": 0.01})  # fmt: skip
    df = rec.to_pandas()[["time", "R", "S", "XD", "XB"]]
    df.to_csv(folder / "plant.csv", index=False)
    stamps = pd.Timestamp("2026-03-01 06:00:00") + pd.to_timedelta(np.round(df["time"] * 60), "s")
    df.assign(time=stamps.dt.strftime("%Y-%m-%d %H:%M:%S")).to_csv(folder / "export.csv",
                                                                  index=False)  # fmt: skip
    return folder


def test_monitor_reads_every_sample_once_across_a_server_restart(plant, tmp_path):
    port = free_port()
    url = f"opc.tcp://127.0.0.1:{port}/mpmkit/"
    server = _start(port, plant)
    follow = tmp_path / "follow.jsonl"
    cmd = [sys.executable, "-m", "mpmkit", "monitor", "--source", url, *NODES, "--model",
           "wood-berry", *WINDOW, "--follow", "--poll", "0.2", "--json", str(follow)]  # fmt: skip
    mon = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        _wait(lambda: _published(plant) >= 250)
        server.kill()  # no goodbye: the connection drops mid-read
        server.wait(timeout=30)
        time.sleep(1.5)  # polls fail while it is down
        server = _start(port, plant)  # the same history: it goes on from its last sample
        _wait(lambda: _published(plant) >= 600)
        _wait(lambda: follow.exists() and len(follow.read_text().splitlines()) >= 8)
        time.sleep(1.0)
    finally:
        mon.send_signal(signal.SIGTERM)
        _, err = mon.communicate(timeout=60)
        server.kill()
        server.wait(timeout=30)
    assert mon.returncode == 0, err
    assert "lost the connection to" in err and "reconnected; reading on from" in err
    batch = tmp_path / "batch.jsonl"
    export = str(plant / "export.csv")
    assert main(["monitor", export, "--model", "wood-berry", *WINDOW, "--json", str(batch)]) == 0
    got, want = ([json.loads(x) for x in p.read_text().splitlines()] for p in (follow, batch))
    assert len(got) == len(want) == 8  # no sample lost (fewer windows), none twice (more)
    for g, w in zip(got, want, strict=True):
        assert g["end"] == pytest.approx(w["end"], abs=1e-9)
        for cg, cw in zip(g["channels"], w["channels"], strict=True):
            assert cg["gain"]["ratio"] == pytest.approx(cw["gain"]["ratio"], rel=1e-9)


def test_a_node_the_server_lacks_and_a_missing_map_are_said(plant, tmp_path, capsys):
    args = ["monitor", "--source", "opc.tcp://127.0.0.1:9/x", "--model", "wood-berry"]
    assert main([*args, "--node", "R=ns=2;i=1001"]) == 2
    assert "no node for S, XD, XB" in capsys.readouterr().err
    assert main([*args, *NODES[:-2], "--node", "XB=nonsense"]) == 2
    assert "give NAME=NODEID" in capsys.readouterr().err
    port = free_port()
    server = _start(port, plant)
    try:
        url = f"opc.tcp://127.0.0.1:{port}/mpmkit/"
        wrong = [*NODES[:-2], "--node", "XB=ns=2;i=4242"]
        cmd = ["monitor", "--source", url, *wrong, "--model", "wood-berry", *WINDOW]
        assert main(cmd) == 2
        assert "node ns=2;i=4242 (XB)" in capsys.readouterr().err
    finally:
        server.kill()
        server.wait(timeout=30)
