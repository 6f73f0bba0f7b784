"""Every input path is checked before it is read: a regular file of bounded size.

A device, a named pipe, a folder, a socket or a loop of symbolic links given where a file
belongs is one message naming the path and what it is (exit 2), never a hang, an
exhausted memory or a traceback; a deeply nested TOML file is a TOML error.
"""

import os
import socket
import subprocess
import sys

import numpy as np
import pytest

import mpmkit
from mpmkit.errors import DataError, ModelError
from mpmkit.files import check_input, read_text_input


@pytest.fixture
def odd_paths(tmp_path):
    """Paths that are not regular files, each with the word its message must hold."""
    fifo = tmp_path / "pipe.toml"
    os.mkfifo(fifo)
    a, b = tmp_path / "a.toml", tmp_path / "b.toml"
    a.symlink_to(b)
    b.symlink_to(a)
    broken = tmp_path / "gone.toml"
    broken.symlink_to(tmp_path / "nothing-here.toml")
    sock_path = tmp_path / "s.toml"
    sock = socket.socket(socket.AF_UNIX)
    sock.bind(str(sock_path))
    yield {
        "/dev/urandom": "character device",
        str(fifo): "named pipe",
        str(a): "loop of symbolic links",
        str(broken): "symbolic link to a missing file",
        str(tmp_path): "folder",
        str(sock_path): "socket",
    }
    sock.close()


def test_check_input_names_each_kind_of_non_file(odd_paths):
    for path, kind in odd_paths.items():
        with pytest.raises(ModelError, match=kind) as err:
            check_input(path, "model", ModelError)
        assert str(err.value).startswith(f"{path}: "), err.value


def test_a_file_over_its_bound_is_refused_before_it_is_read(tmp_path):
    f = tmp_path / "big.toml"
    f.write_bytes(b"# " + b"x" * 2000 + b"\n")
    with pytest.raises(DataError, match=r"big\.toml: 1\.96 kiB is larger than a model"):
        read_text_input(f, "model", DataError, max_bytes=1024)
    assert read_text_input(f, "model", DataError, max_bytes=4096).startswith("# x")


def test_not_utf8_names_the_line_and_byte(tmp_path):
    f = tmp_path / "latin.toml"
    f.write_bytes(b'name = "a"\ndescription = "caf\xe9"\n')
    with pytest.raises(ModelError, match=r"latin\.toml:2: not UTF-8 text \(byte 0xe9"):
        read_text_input(f, "model", ModelError)


def _mpmkit(*args, cwd):
    return subprocess.run(
        [sys.executable, "-m", "mpmkit", *args],
        capture_output=True,
        text=True,
        timeout=120,  # a hang (a pipe read, /dev/zero read whole) fails here, not forever
        cwd=cwd,
    )


@pytest.mark.parametrize(
    "args",
    [
        ["model", "show", "{p}"],
        ["simulate", "--scenario", "{p}", "--hours", "1", "--out", "o.csv"],
        ["simulate", "--excitation", "{p}.csv", "--hours", "1", "--out", "o.csv"],
        ["diagnose", "{p}.csv"],
        ["diagnose", "data.csv", "--model", "{p}"],
        ["campaign", "report", "{p}.parquet"],
    ],
    ids=["model", "scenario", "excitation", "data", "data-model", "campaign"],
)
def test_every_input_path_refuses_a_pipe_and_a_device(tmp_path, args):
    (tmp_path / "data.csv").write_text("time,PSE\n0,1\n")
    for name in ("p", "p.csv", "p.parquet"):
        os.mkfifo(tmp_path / name)  # a reader that opened it would wait for a writer
    run = _mpmkit(*[a.format(p="p") for a in args], cwd=tmp_path)
    assert run.returncode == 2, run.stderr
    assert "named pipe (FIFO)" in run.stderr and "Traceback" not in run.stderr
    assert not (tmp_path / "o.csv").exists()


def test_a_model_that_is_a_device_is_refused_at_once(tmp_path):
    run = _mpmkit("diagnose", "d.csv", "--model", "/dev/zero", cwd=tmp_path)
    assert run.returncode == 2
    assert (
        run.stderr.strip() == "mpmkit: error: /dev/zero: is a character device, not a model file"
    )


def test_deeply_nested_toml_is_a_toml_error(tmp_path):
    f = tmp_path / "deep.toml"
    f.write_text("a = " + "[" * 5000 + "]" * 5000 + "\n")
    run = _mpmkit("model", "show", str(f), cwd=tmp_path)
    assert run.returncode == 2, run.stderr
    assert "deep.toml: not valid TOML: nested too deeply" in run.stderr


def test_a_pasted_megabyte_is_not_echoed_whole(tmp_path):
    name = "m" * 100_000
    run = _mpmkit("model", "show", name, cwd=tmp_path)
    assert run.returncode == 2
    assert len(run.stderr) < 500 and "(100000 characters)" in run.stderr


def test_a_hold_longer_than_any_run_is_refused_and_a_long_one_costs_no_memory():
    model = mpmkit.mill()
    with pytest.raises(mpmkit.SettingsError, match=r"3\.6e\+11 samples .* from 1 to 20,000,000"):
        mpmkit.Excitation(kind="prbs", prbs_hold="1e9h").hold_samples(model)
    # a hold longer than the run is one block: n rows, not hold rows
    r = mpmkit.Excitation(kind="prbs", prbs_hold="3e4h").setpoints(
        model, 360, np.random.default_rng(0)
    )
    assert r.shape == (360, 3) and np.all(r == r[0])  # never switches within the run


def test_a_design_longer_than_any_run_is_refused_before_work(tmp_path):
    run = _mpmkit("design", "--model", "mill", "--hours", "1e12", "--noise",
                  "PSE=0.001,JT=0.001,SLEV=0.05", cwd=tmp_path)  # fmt: skip
    assert run.returncode == 2, run.stderr
    assert "--hours: duration 1e+12 h is 3.6e+14 samples" in run.stderr


def _server(kind: str):
    """A loopback server that is not Dask: ``http`` answers at once with an HTTP error,
    ``silent`` takes connections and never answers. Returns (address, stop)."""
    import threading

    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(8)
    srv.settimeout(0.2)
    held, stop = [], threading.Event()

    def serve():
        while not stop.is_set():
            try:
                conn, _ = srv.accept()
            except TimeoutError:
                continue
            if kind == "http":
                conn.sendall(b"HTTP/1.1 400 Bad Request\r\nContent-Length: 0\r\n\r\n")
                conn.close()
            else:
                held.append(conn)

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()

    def close():
        stop.set()
        thread.join()
        for c in held:
            c.close()
        srv.close()

    return f"tcp://127.0.0.1:{srv.getsockname()[1]}", close


@pytest.mark.parametrize(
    ("kind", "said"),
    [("http", "answered, but not as a Dask scheduler"), ("silent", "never answered")],
)
def test_a_scheduler_that_is_not_dask_is_refused_and_leaves_no_file(
    tmp_path, monkeypatch, kind, said
):
    from mpmkit.campaign import CampaignSettings, _campaign, run_campaign

    monkeypatch.setattr(_campaign, "SCHEDULER_TIMEOUT", 1.0)  # the silent one waits it out
    address, close = _server(kind)
    try:
        with pytest.raises(mpmkit.SettingsError, match=said):
            settings = CampaignSettings(2, 1, (1.0,))
            run_campaign(settings, tmp_path / "c.parquet", scheduler=address)
    finally:
        close()
    assert list(tmp_path.iterdir()) == []  # no OUT.parts/, no campaign.json


def test_a_malformed_scheduler_address_leaves_no_file(tmp_path):
    run = _mpmkit("campaign", "--cases", "2", "--out", "c.parquet", "--scheduler", "garbage",
                  "--hours", "1", cwd=tmp_path)  # fmt: skip
    assert run.returncode == 2 and "expected a Dask scheduler address" in run.stderr
    assert list(tmp_path.iterdir()) == []


def test_a_model_variable_named_time_is_refused():
    with pytest.raises(mpmkit.ModelError, match="variable name 'time' is the data files' time"):
        mpmkit.Variable("time", "h", 1.0, 0.0, 2.0)


def test_a_time_column_that_is_a_model_variable_is_refused(tmp_path):
    rec = mpmkit.simulate(duration="1h", seed=1)
    f = rec.write(tmp_path / "d.csv")
    with pytest.raises(mpmkit.DataError, match="time column 'PSE' is also a variable"):
        mpmkit.read_record(f, time_column="PSE")


@pytest.mark.parametrize("flag", ["--noise", "--dither"])
def test_a_value_given_twice_is_refused(tmp_path, flag):
    run = _mpmkit("simulate", flag, "JT=0.001,JT=0.002", "--hours", "1", "--out", "o.csv",
                  cwd=tmp_path)  # fmt: skip
    assert run.returncode == 2
    assert "JT is given twice (0.001 and 0.002)" in run.stderr
    assert not (tmp_path / "o.csv").exists()


def test_a_csv_cut_inside_its_last_value_leaves_that_row_out(tmp_path):
    import warnings

    rec = mpmkit.simulate(duration="1h", seed=2)
    f = rec.write(tmp_path / "d.csv")
    whole = f.read_bytes()
    cut = whole[: whole.rstrip(b"\n").rfind(b",") + 3]  # "4.487…" becomes "4."
    f.write_bytes(cut)
    with warnings.catch_warnings(record=True) as said:
        warnings.simplefilter("always")
        back = mpmkit.read_record(f)
    assert back.n_samples == rec.n_samples - 1
    assert any("last line has no line end" in str(w.message) for w in said)
    # the values read are the file's own (CSV text of 10 significant digits)
    np.testing.assert_allclose(back.y, rec.y[:-1], rtol=1e-9)


def test_a_cv_held_at_its_limit_is_not_called_another_unit(tmp_path):
    import warnings

    rec = mpmkit.simulate(
        excitation=mpmkit.Excitation.step(cv="SLEV", to=9.5),
        duration="6h",
        seed=3,
        noise={"SLEV": 0.05},
    )
    f = rec.write(tmp_path / "step.csv")
    with warnings.catch_warnings(record=True) as said:
        warnings.simplefilter("always")
        mpmkit.read_record(f)
    text = [str(w.message) for w in said]
    assert not any("another unit" in t and "SLEV" in t for t in text), text
    assert any("'SLEV': median" in t and "sits at its high limit 9.5" in t for t in text), text


def _mill_file(tmp_path, edit=lambda s: s):
    run = _mpmkit("model", "show", "mill", cwd=tmp_path)
    f = tmp_path / "m.toml"
    f.write_text(edit(run.stdout), encoding="utf-8")
    return f


def test_a_bad_time_cell_is_named_at_its_own_line(tmp_path):
    rec = mpmkit.simulate(duration="1h", seed=4)
    f = rec.write(tmp_path / "d.csv")
    lines = f.read_text(encoding="utf-8").splitlines(keepends=True)
    assert lines[0].startswith("#") and lines[1].startswith("time,")  # line 3: first row
    lines[12] = "abc" + lines[12][lines[12].index(",") :]  # line 13
    f.write_text("".join(lines), encoding="utf-8")
    with pytest.raises(mpmkit.DataError, match=r"time column, line 13: 'abc' is not a number"):
        mpmkit.read_record(f)


def test_an_unknown_key_under_a_commented_table_header_has_its_line(tmp_path):
    # a header with a comment, as a person writes one (the written file's carry none)
    edit = lambda s: s.replace("[mpc]\n", "[mpc]      # MPC tuning\nfoo = 1\n", 1)  # noqa: E731
    f = _mill_file(tmp_path, edit)
    want = f.read_text(encoding="utf-8").splitlines().index("foo = 1") + 1
    assert "[mpc]  " in f.read_text(encoding="utf-8")  # the header carries a comment
    run = _mpmkit("model", "show", str(f), cwd=tmp_path)
    assert run.returncode == 2
    assert f"m.toml:{want}: unknown key 'foo' in [mpc]" in run.stderr


def test_a_tiny_sample_time_is_not_printed_as_a_300_digit_number(tmp_path):
    import re

    f = _mill_file(
        tmp_path, lambda s: re.sub(r"(?m)^sample_time = \S+", "sample_time = 1e-300", s)
    )
    run = _mpmkit("model", "show", str(f), cwd=tmp_path)
    assert run.returncode == 2
    assert len(run.stderr) < 300 and "e+" in run.stderr, run.stderr


def test_a_model_name_of_megabytes_is_refused_and_never_echoed_whole(tmp_path):
    big = "n" * 2_000_000
    f = _mill_file(tmp_path, lambda s: s.replace('name = "mill"', f'name = "{big}"', 1))
    run = _mpmkit("model", "show", str(f), cwd=tmp_path)
    assert run.returncode == 2 and len(run.stderr) < 400
    assert "model name of 2,000,000 characters" in run.stderr


def test_a_disturbance_beyond_ten_ranges_is_named_before_the_qp_fails(tmp_path):
    run = _mpmkit("simulate", "--hours", "1", "--disturbance", "JT:step@0.5=1e12", "--out",
                  "o.csv", cwd=tmp_path)  # fmt: skip
    assert run.returncode == 2, run.stderr
    assert "--disturbance: disturbance JT:step@0.5: it reaches 1e+12 fraction" in run.stderr
    assert "daqp" not in run.stderr


def test_a_missing_column_blames_no_flag(tmp_path):
    rec = mpmkit.simulate(duration="1h", seed=5)
    f = rec.write(tmp_path / "d.csv")
    lines = f.read_text(encoding="utf-8").splitlines()[1:]  # without the metadata line
    k = lines[0].split(",").index("SLEV")
    f.write_text(
        "\n".join(",".join(c for n, c in enumerate(x.split(",")) if n != k) for x in lines) + "\n",
        encoding="utf-8",
    )
    run = _mpmkit("diagnose", "d.csv", "--model", "mill", cwd=tmp_path)
    assert run.returncode == 2
    assert run.stderr.startswith("mpmkit: error: d.csv: missing column(s) SLEV"), run.stderr


def test_ctrl_c_on_a_campaign_leaves_no_leaked_semaphore_warning(tmp_path):
    import signal
    import time

    def ignore_sigint() -> None:  # as a shell starts `cmd &`: SIGINT ignored, inherited
        signal.signal(signal.SIGINT, signal.SIG_IGN)

    out = tmp_path / "c.parquet"
    p = subprocess.Popen(
        [sys.executable, "-m", "mpmkit", "campaign", "--cases", "200", "--out", str(out),
         "--hours", "24", "--workers", "2", "--quiet"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
        preexec_fn=ignore_sigint,
    )  # fmt: skip
    parts = tmp_path / "c.parquet.parts"
    deadline = time.time() + 180  # spawned workers import for seconds before a first case
    while time.time() < deadline and len(list(parts.glob("*.parquet"))) < 1:
        time.sleep(0.2)
    os.killpg(p.pid, signal.SIGINT)  # as a terminal's Ctrl-C: the whole process group
    _, err = p.communicate(timeout=120)
    time.sleep(0.5)  # multiprocessing's tracker writes its report as the last process ends
    assert p.returncode == 130, err
    assert "campaign interrupted" in err
    assert "leaked" not in err and "Traceback" not in err, err


def test_a_design_budget_beyond_reason_is_refused_not_an_internal_error(tmp_path):
    noise = "PSE=0.001,JT=0.001,SLEV=0.05"
    run = _mpmkit("design", "--model", "mill", "--hours", "1", "--noise", noise,
                  "--cv-budget", "1e300", cwd=tmp_path)  # fmt: skip
    assert run.returncode == 2, run.stderr  # was 70: an overflow squaring the budget
    assert "--cv-budget: cv_budget=1e+300: a multiple of the paper dither's" in run.stderr


def test_deviation_variables_at_op_zero_are_not_called_another_unit(tmp_path):
    import warnings

    from mpmkit.models import ProcessModel, TransferMatrix

    g = TransferMatrix([[mpmkit.Element(k=0.5, alpha=1.0, theta=0.1)]])
    model = ProcessModel(
        "dev", (mpmkit.Variable("u1", "-", 0.0, -1.0, 1.0),),
        (mpmkit.Variable("y1", "-", 0.0, -0.5, 0.5),), g, "h", 0.05,
    )  # fmt: skip
    t = np.arange(400) * 0.05
    y = np.where(t > 1, 0.56, 0.0) + 0.001 * np.sin(t)  # a step test ending past its limit
    f = tmp_path / "steps.csv"
    f.write_text(
        "time,u1,y1\n" + "".join(f"{a:g},{1.0 if a > 1 else 0.0:g},{b:g}\n" for a, b in
                                  zip(t, y, strict=True)),
        encoding="utf-8",
    )  # fmt: skip
    with warnings.catch_warnings(record=True) as said:
        warnings.simplefilter("always")
        rec = mpmkit.read_record(f, model=model)  # was refused: "logged in another unit"
    assert rec.n_samples == 400
    assert not any("×" in str(w.message) and "inf" in str(w.message) for w in said)


def test_a_reader_that_stops_reading_the_table_loses_no_file(tmp_path):
    rec = mpmkit.simulate(duration="2h", seed=6)
    rec.write(tmp_path / "d.parquet")
    run = subprocess.run(
        f"{sys.executable} -m mpmkit diagnose d.parquet --json out.json | head -1",
        shell=True, capture_output=True, text=True, timeout=300, cwd=tmp_path,
    )  # fmt: skip
    assert run.stdout.startswith("Control relevance")  # the controller's answer comes first
    doc = __import__("json").loads((tmp_path / "out.json").read_text(encoding="utf-8"))
    assert doc["method"] == "pmr" and len(doc["channels"]) == 9


def test_the_scheduler_probe_works_inside_a_running_event_loop_and_names_tls(monkeypatch):
    import asyncio

    from mpmkit.campaign import _campaign

    monkeypatch.setattr(_campaign, "SCHEDULER_TIMEOUT", 1.0)
    address, close = _server("http")

    async def in_a_notebook():  # a caller whose thread already runs an event loop
        with pytest.raises(mpmkit.SettingsError, match="answered, but not as a Dask"):
            _campaign._connect(address)

    try:
        asyncio.run(in_a_notebook())
    finally:
        close()
    with pytest.raises(mpmkit.SettingsError, match=r"cannot connect .* tls://.*TLS"):
        _campaign._connect("tls://127.0.0.1:9")


def test_spaces_after_the_last_line_end_keep_the_last_row(tmp_path):
    rec = mpmkit.simulate(duration="1h", seed=7)
    f = rec.write(tmp_path / "d.csv")
    f.write_bytes(f.read_bytes() + b"   \t")
    assert mpmkit.read_record(f).n_samples == rec.n_samples
