"""Fuzz: seeded random mutations of a valid CSV, Parquet, model TOML and scenario TOML;
drawn non-files given as every input, absurd sizes and names given twice.

No mutation may give a traceback (any exception but `MpmkitError`), hang (a time limit per
case), or a silent diagnosis of a file it made invalid: the mutations that surely make a
file invalid (a non-numeric cell, a missing or doubled column, a repeated timestamp, broken
metadata, a non-UTF-8 byte, a boolean column) must be refused with an error, and those
that cut rows must be said in a warning. The generator is seeded (`SEED`): a failure is
reproduced by its case number.
"""

import contextlib
import json
import random
import signal
import warnings

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

import mpmkit
from _plants import PLANT
from mpmkit.data import read_record
from mpmkit.errors import MpmkitError
from mpmkit.models import load_model
from mpmkit.report import diagnose_record
from mpmkit.simulation import check_scenario_file, simulate

SEED = 20261214
#: per case; a hang in Python code fails the case (SIGALRM cannot stop a C routine that
#: never returns: those are kept out by the size limits checked before any work)
LIMIT_S = 20
N_DATA, N_TOML = 120, 80
TOKENS = ['"x"', "-1", "0", "1e308", "-1e308", "1e-320", "nan", "inf", "true", "[1, 2]", "1e6"]
TOKENS += ["100000", '""', "{}", "0.0", "3", "-0.5", '"min"', '"FH"', '"TT"']


@contextlib.contextmanager
def time_limit(seconds: int, what: str):
    def fail(signum, frame):
        raise TimeoutError(f"{what}: no answer within {seconds} s")

    old = signal.signal(signal.SIGALRM, fail)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


@pytest.fixture(scope="module")
def valid(tmp_path_factory):
    """A valid model file, its 6 h dithered run as CSV and Parquet, and a scenario file."""
    d = tmp_path_factory.mktemp("fuzz")
    model_file = d / "plant.toml"
    model_file.write_text(PLANT, encoding="utf-8")
    model = load_model(model_file).model
    rec = simulate(model, "none", "dither", hours=6, seed=1, noise={"TT": 0.01, "LT": 0.01})
    csv, parquet = d / "run.csv", d / "run.parquet"
    rec.write(csv)
    rec.write(parquet)
    scen = d / "scen.toml"
    scen.write_text(
        'name = "s"\n[[channel]]\noutput = "TT"\ninput = "FH"\ngain = 1.3\n'
        "time_constant = 0.8\ndelay_shift = 1.0\n",
        encoding="utf-8",
    )
    return {"dir": d, "model": model_file, "csv": csv, "parquet": parquet, "scenario": scen}


def _diagnose(path) -> list[str]:
    """Read and diagnose ``path``; the warnings raised on the way."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        rec = read_record(path)
        diag = diagnose_record(rec, "pmr")
    return [str(w.message) for w in caught] + diag.all_warnings()


# -- CSV -------------------------------------------------------------------------------
def _csv_mutation(rng: random.Random, lines: list[str]) -> tuple[list[str] | bytes, str]:
    """One mutation of the CSV's lines: (new content, kind). Kinds: 'invalid' must be
    refused, 'gap' must be warned of, 'any' may pass."""
    head = lines[1].split(",")
    data = range(2, len(lines))
    k = rng.randrange(9)
    out = list(lines)
    if k == 0:  # a non-numeric cell
        n, c = rng.choice(data), rng.randrange(len(head))
        cells = out[n].split(",")
        cells[c] = rng.choice(["abc", "1.2.3", "--", "0x1g", "TRUE"])
        out[n] = ",".join(cells)
        return out, "invalid"
    if k == 1:  # a required column removed
        c = rng.randrange(len(head) - 2)  # time, MVs, CVs (not the set-points)
        out[1:] = [",".join(x for i, x in enumerate(ln.split(",")) if i != c) for ln in out[1:]]
        return out, "invalid"
    if k == 2:  # a header doubled
        a, b = rng.sample(range(1, len(head)), 2)
        cells = list(head)
        cells[b] = cells[a]
        out[1] = ",".join(cells)
        return out, "invalid"
    if k == 3:  # a timestamp repeated
        n = rng.choice(range(3, len(lines)))
        cells = out[n].split(",")
        cells[0] = out[n - 1].split(",")[0]
        out[n] = ",".join(cells)
        return out, "invalid"
    if k == 4:  # broken metadata JSON
        meta = out[0]
        cut = rng.randrange(len("# mpmkit-meta: {"), len(meta) - 1)
        out[0] = meta[:cut] + meta[cut + 1 + rng.randrange(5) :]
        try:
            json.loads(out[0][len("# mpmkit-meta: ") :])
            return out, "any"
        except json.JSONDecodeError:
            return out, "invalid"
    if k == 5:  # a non-UTF-8 byte
        raw = bytearray("\n".join(out).encode())
        raw.insert(rng.randrange(len(raw)), 0xFF)
        return bytes(raw), "invalid"
    if k == 6:  # rows cut out of the middle
        n = rng.choice(range(40, len(lines) - 40))
        del out[n : n + rng.randrange(2, 30)]
        return out, "gap"
    if k == 7:  # random bytes changed
        raw = bytearray("\n".join(out).encode())
        for _ in range(rng.randrange(1, 4)):
            raw[rng.randrange(len(raw))] = rng.randrange(32, 127)
        return bytes(raw), "any"
    # the file cut short anywhere
    raw = "\n".join(out).encode()
    return raw[: rng.randrange(len(raw))], "any"


def test_fuzz_csv(valid, tmp_path):
    rng = random.Random(SEED)
    lines = valid["csv"].read_text(encoding="utf-8").splitlines()
    seen = {"invalid": 0, "gap": 0, "any": 0, "refused": 0}
    for case in range(N_DATA):
        content, kind = _csv_mutation(rng, lines)
        path = tmp_path / f"c{case}.csv"
        if isinstance(content, bytes):
            path.write_bytes(content)
        else:
            path.write_text("\n".join(content) + "\n", encoding="utf-8")
        seen[kind] += 1
        try:
            with time_limit(LIMIT_S, f"csv case {case}"):
                notes = _diagnose(path)
        except MpmkitError:
            seen["refused"] += 1
            continue
        assert kind != "invalid", f"csv case {case}: an invalid file was diagnosed silently"
        if kind == "gap":
            assert any("jump(s) in time" in n for n in notes), (case, notes)
    # the generator exercised every kind
    assert min(seen["invalid"], seen["gap"], seen["any"]) >= 3, seen


# -- Parquet ---------------------------------------------------------------------------
def _parquet_case(rng: random.Random, table: pa.Table, meta: bytes, path) -> str:
    df = table.to_pandas()
    cols = ["FH", "FC", "TT", "LT"]
    k = rng.randrange(7)
    kind = "invalid"
    if k == 0:
        df = df.drop(columns=rng.choice([*cols, "time"]))
    elif k == 1:
        c = rng.choice(cols)
        df[c] = df[c].astype(str)
        df.loc[rng.randrange(len(df)), c] = "n/a?"
    elif k == 2:
        c = rng.choice(cols)
        df[c] = df[c] > df[c].median()
    elif k == 3:
        meta = meta[: rng.randrange(1, len(meta) - 1)]
    elif k == 4:
        c = rng.choice(cols)
        rows = rng.sample(range(len(df)), rng.randrange(1, 5))
        df.loc[rows, c] = rng.choice([np.nan, np.inf, -np.inf])
        kind = "gap-rows"
    else:
        kind = "any"
    out = pa.Table.from_pandas(df, preserve_index=False)
    pq.write_table(out.replace_schema_metadata({b"mpmkit": meta}), path)
    if k >= 5:  # bytes of the file changed
        raw = bytearray(path.read_bytes())
        for _ in range(rng.randrange(1, 20)):
            raw[rng.randrange(len(raw))] = rng.randrange(256)
        path.write_bytes(bytes(raw))
    return kind


def test_fuzz_parquet(valid, tmp_path):
    rng = random.Random(SEED + 1)
    table = pq.read_table(valid["parquet"])
    meta = table.schema.metadata[b"mpmkit"]
    kinds = []
    for case in range(N_DATA // 2):
        path = tmp_path / f"p{case}.parquet"
        kind = _parquet_case(rng, table, meta, path)
        kinds.append(kind)
        try:
            with time_limit(LIMIT_S, f"parquet case {case}"):
                notes = _diagnose(path)
        except MpmkitError:
            continue
        assert kind != "invalid", f"parquet case {case}: an invalid file was diagnosed silently"
        if kind == "gap-rows":
            assert any("missing or non-finite" in n for n in notes), (case, notes)
    assert {"invalid", "gap-rows", "any"} <= set(kinds), kinds


# -- model and scenario TOML -----------------------------------------------------------
#: Values no numeric key of a model or scenario file may take: each must be refused.
INVALID = ["nan", "inf", "-inf", '"x"', "true", "[1, 2]", "1e308", "{}"]


def _invalidate(rng: random.Random, text: str, keys: tuple[str, ...]) -> str:
    """One numeric key of ``keys`` set to a value of `INVALID` (the file must be refused)."""
    lines = text.splitlines()
    n = rng.choice([i for i, ln in enumerate(lines) if ln.split("=")[0].strip() in keys])
    lines[n] = f"{lines[n].split('=')[0]}= {rng.choice(INVALID)}"
    return "\n".join(lines) + "\n"


def _toml_mutation(rng: random.Random, text: str) -> str:
    lines = text.splitlines()
    k = rng.randrange(5)
    if k == 0:  # a value replaced by a hostile token
        n = rng.choice([i for i, ln in enumerate(lines) if "=" in ln])
        key = lines[n].split("=")[0]
        lines[n] = f"{key}= {rng.choice(TOKENS)}"
    elif k == 1:  # a line removed
        del lines[rng.randrange(len(lines))]
    elif k == 2:  # a line doubled
        n = rng.randrange(len(lines))
        lines.insert(n, lines[n])
    elif k == 3:  # a byte changed
        raw = bytearray("\n".join(lines).encode())
        raw[rng.randrange(len(raw))] = rng.randrange(256)
        return raw.decode("latin-1")
    else:  # a number scaled wildly
        n = rng.choice([i for i, ln in enumerate(lines) if "=" in ln])
        key, _, value = lines[n].partition("=")
        try:
            lines[n] = f"{key}= {float(value) * rng.choice([1e6, -1, 1e-9, 1e300]):g}"
        except ValueError:
            lines[n] = f"{key}= {rng.choice(TOKENS)}"
    return "\n".join(lines) + "\n"


def _fuzz_toml(rng, text: str, tmp_path, what: str, run, invalid_keys: tuple[str, ...]):
    """Random mutations of ``text`` through ``run(path, case)``: an MpmkitError or a result,
    both seen; then mutations of `_invalidate` on ``invalid_keys``: refused every time."""
    outcomes = []
    for case in range(N_TOML):
        path = tmp_path / f"{what}{case}.toml"
        path.write_bytes(_toml_mutation(rng, text).encode("latin-1", errors="replace"))
        try:
            with time_limit(LIMIT_S, f"{what} case {case}"):
                run(path, case)
            outcomes.append("ran")
        except MpmkitError:
            outcomes.append("refused")
    assert 0 < outcomes.count("refused") < len(outcomes), outcomes  # both happen
    for case in range(N_TOML // 4):  # surely invalid: refused, every time
        path = tmp_path / f"bad-{what}{case}.toml"
        path.write_text(_invalidate(rng, text, invalid_keys))
        with pytest.raises(MpmkitError), time_limit(LIMIT_S, f"invalid {what} case {case}"):
            run(path, case)


def test_fuzz_model_files(valid, tmp_path):
    def run(path, case):
        spec = load_model(path)
        tuning = mpmkit.MPCTuning.from_dict(spec.mpc, where=f"{path}: [mpc]")
        simulate(spec.model, "none", "dither", hours=1, seed=case, tuning=tuning)

    text = valid["model"].read_text(encoding="utf-8") + "\n[mpc]\nhorizon = 20\n"
    keys = ("gain", "time_constant", "delay", "sample_time")
    _fuzz_toml(random.Random(SEED + 2), text, tmp_path, "model", run, keys)


def test_fuzz_scenario_files(valid, tmp_path):
    model = load_model(valid["model"]).model

    def run(path, case):
        simulate(model, check_scenario_file(path, model), "dither", hours=1, seed=case)

    text = valid["scenario"].read_text(encoding="utf-8")
    keys = ("gain", "time_constant", "delay_shift")
    _fuzz_toml(random.Random(SEED + 3), text, tmp_path, "scenario", run, keys)


def _odd_path(rng: random.Random, d, n: int, suffix: str):
    """A path that is no regular file, drawn: a pipe, a device, a folder, a socket, a loop
    of 1–3 links, a broken link, a name too long for the system."""
    import os
    import socket

    kind = rng.choice(["fifo", "device", "folder", "socket", "loop", "broken", "long"])
    p = d / f"odd{n}{suffix}"
    if kind == "fifo":
        os.mkfifo(p)
    elif kind == "device":
        p = rng.choice(["/dev/null", "/dev/zero", "/dev/full", "/dev/urandom"])
    elif kind == "folder":
        p.mkdir()
    elif kind == "socket":
        s = socket.socket(socket.AF_UNIX)
        s.bind(str(p))  # closed with the process; the path stays a socket
        _SOCKETS.append(s)
    elif kind == "loop":
        links = [d / f"odd{n}-{k}{suffix}" for k in range(rng.randint(1, 3))]
        for a, b in zip(links, [*links[1:], links[0]], strict=True):
            a.symlink_to(b)
        p = links[0]
    elif kind == "broken":
        p.symlink_to(d / f"missing{n}{suffix}")
    else:
        p = d / ("x" * rng.randint(256, 5000) + suffix)
    return kind, p


_SOCKETS: list = []


def test_fuzz_input_paths_are_refused_by_every_reader(valid, tmp_path):
    """Every reader (model, scenario, excitation recipe and schedule, data as CSV and
    Parquet, campaign) refuses every kind of non-file at once, with an error of its own."""
    from mpmkit.campaign import report_file
    from mpmkit.simulation import load_excitation, load_scenario

    readers = [
        (".toml", load_model),
        (".toml", load_scenario),
        (".toml", load_excitation),
        (".csv", load_excitation),
        (".csv", read_record),
        (".parquet", read_record),
        (".parquet", report_file),
    ]
    rng = random.Random(SEED + 7)
    for n in range(60):
        suffix, read = rng.choice(readers)
        kind, p = _odd_path(rng, tmp_path, n, suffix)
        with time_limit(LIMIT_S, f"case {n}: {read.__name__} of a {kind}"):
            with pytest.raises(MpmkitError) as err:
                read(str(p))
        assert len(str(err.value)) < 600, (n, kind)  # a long name is cut, not echoed
    for s in _SOCKETS:
        s.close()


def test_fuzz_sizes_and_repeats_are_refused_before_any_work():
    """Holds, design lengths and disturbances of drawn absurd sizes, and option strings
    with a name given twice: errors, never an allocation or a silent last-wins."""
    from mpmkit.design import ClosedLoopInformation
    from mpmkit.simulation import parse_sigmas as _sigmas

    model = mpmkit.mill()
    rng = random.Random(SEED + 11)
    for n in range(40):
        exp = rng.uniform(8, 40)
        unit = rng.choice(["", "h", "d", "min", "s"])
        hold = f"{10**exp:.3g}{unit}" if unit else 10**exp
        with time_limit(LIMIT_S, f"case {n}: hold {hold}"):
            with pytest.raises(MpmkitError, match="prbs_hold="):
                mpmkit.Excitation(kind="prbs", prbs_hold=hold).hold_samples(model)
        with pytest.raises(MpmkitError, match=r"samples of .* from 100 to 20,000,000"):
            ClosedLoopInformation(model, mpmkit.load_scenario("none"), mpmkit.MPCTuning(),
                                  {"PSE": 0.001}, 10**exp * model.sample_time, 1)  # fmt: skip
        cv = rng.choice(model.output_names)
        size = 10 ** rng.uniform(2, 30) * model.outputs[model.output_index(cv)].range
        kind = rng.choice(["step", "drift"])
        d = mpmkit.Disturbance.parse(f"{cv}:{kind}@0.1={size:.3g}")
        with pytest.raises(MpmkitError, match=f"disturbance {cv}:{kind}"):
            simulate(model, duration="1h", seed=n, disturbances=[d])
        names = [rng.choice(model.output_names) for _ in range(rng.randint(2, 5))]
        names.append(rng.choice(names))  # one name at least twice
        rng.shuffle(names)
        text = ",".join(f"{c}={rng.uniform(0, 0.01):.4f}" for c in names)
        with pytest.raises(MpmkitError, match="given twice"):
            _sigmas(text, "--noise")
