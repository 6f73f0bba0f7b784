"""``mpmkit audit site.toml``: every controller of a site diagnosed on the local pool or a
Dask cluster started here on loopback, resumable, one ranked dashboard with drill-down."""

import json
import re
import sqlite3

import pytest

from mpmkit.audit import load_site, run_audit
from mpmkit.cli import main
from mpmkit.errors import SettingsError
from mpmkit.models import wood_berry
from mpmkit.simulation import simulate

NOISE = {"XD": 0.01, "XB": 0.01}


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    """Three columns (matched, drifted, drifted in a database) and one without data."""
    folder = tmp_path_factory.mktemp("site")
    wb = wood_berry()
    simulate(wb, "none", "dither", hours=12, seed=1, noise=NOISE).write(folder / "ok.parquet")
    simulate(wb, "wood-berry-drift", "dither", hours=12, seed=2, noise=NOISE).write(
        folder / "drift.parquet"
    )
    rec = simulate(wb, "wood-berry-drift", "dither", hours=12, seed=3, noise=NOISE)
    with sqlite3.connect(folder / "plant.db") as con:
        rec.to_pandas().to_sql("col3", con, index=False)
    (folder / "site.toml").write_text(
        '[audit]\nname = "Test works"\nlast = "12h"\n\n'
        '[[controller]]\nname = "col-ok"\nmodel = "wood-berry"\ndata = "ok.parquet"\n\n'
        '[[controller]]\nname = "col-drift"\nmodel = "wood-berry"\ndata = "drift.parquet"\n\n'
        '[[controller]]\nname = "col-db"\nmodel = "wood-berry"\nsource = "sqlite:///plant.db"\n'
        'table = "col3"\n\n'
        '[[controller]]\nname = "col-lost"\nmodel = "wood-berry"\ndata = "gone.parquet"\n',
        encoding="utf-8",
    )
    return folder


@pytest.fixture(scope="module")
def audited(site):
    out = site / "audit"
    code = main(["audit", str(site / "site.toml"), "--out", str(out), "--workers", "1"])
    return code, out


def _rows(out):
    return {p.stem: json.loads(p.read_text(encoding="utf-8")) for p in (out / "results").iterdir()}


def test_the_dashboard_ranks_what_costs_most_and_links_each_report(audited):
    code, out = audited
    assert code == 1  # one controller failed; the others are done
    rows = _rows(out)
    assert "gone.parquet: no such file" in rows["col-lost"]["error"]
    ok, drift = rows["col-ok"], rows["col-drift"]
    # truth: a matched plant costs its MPC nothing; the drift (XD/R gain ×1.3, XB/R delay
    # +2 min, XB/S τ ×1.4) costs it more than that
    assert ok["interval"][0] <= 0.0 <= ok["interval"][1]
    assert drift["interval"][0] > ok["interval"][1]
    page = (out / "dashboard.html").read_text(encoding="utf-8")
    order = re.findall(r"<tr><td><a href='reports/([\w-]+)\.html'>", page.split("Sub-models")[0])
    costs = {n: rows[n]["cost_increase"] for n in order}
    assert list(costs.values()) == sorted(costs.values(), reverse=True)  # most costly first
    assert page.index("col-lost") > page.index("col-ok")  # the failure last
    for name in order:  # drill-down: every link has its report, with the same answer
        report = (out / "reports" / f"{name}.html").read_text(encoding="utf-8")
        for ch in rows[name]["channels"]:
            assert f"<td>{ch['channel']}</td><td>{ch['relevance']}</td>" in report
    sub = page.split("Sub-models")[1]
    assert sub.count("<tr><td><a href=") == 3 * 4  # every channel of the three, ranked


def test_a_rerun_reads_back_what_did_not_change(audited, site, capsys):
    _, out = audited
    before = _rows(out)
    (site / "ok.parquet").touch()  # its data changed (a new modification time)
    result = run_audit(site / "site.toml", out, workers=1)
    assert result.ran == 2 and result.reused == 2  # col-ok again, col-lost retried
    after = _rows(out)
    assert after["col-drift"] == before["col-drift"]
    assert after["col-ok"]["cost_increase"] == pytest.approx(before["col-ok"]["cost_increase"])


def test_a_pool_and_a_dask_cluster_give_the_same_answers(audited, site, tmp_path):
    from distributed import Client, LocalCluster

    _, out = audited
    want = _rows(out)
    pool = run_audit(site / "site.toml", tmp_path / "pool", workers=2)
    with LocalCluster(n_workers=2, threads_per_worker=1, host="127.0.0.1",
                      dashboard_address=None) as cluster, Client(cluster) as client:  # fmt: skip
        dask = run_audit(site / "site.toml", tmp_path / "dask", scheduler=client)
    for result in (pool, dask):
        got = {r["controller"]: r for r in result.rows}
        for name in ("col-ok", "col-drift", "col-db"):
            assert got[name]["cost_increase"] == pytest.approx(
                want[name]["cost_increase"], rel=1e-9, abs=1e-12
            )  # the same fits, wherever they ran
            assert got[name]["channels"] == want[name]["channels"]


@pytest.mark.parametrize(
    "text, message",
    [
        ('[[controller]]\nname = "a"\nmodel = "mill"\n', "give data .* or source"),
        ('[[controller]]\nname = "a b"\nmodel = "mill"\ndata = "x.csv"\n', "name 'a b'"),
        ('[[controller]]\nname = "a"\nmodel = "mill"\ndata = "x"\ncolour = 1\n', "colour"),
        ("[audit]\nlast = 3\n", "no \\[\\[controller\\]\\] entries"),
        ('[[controller]]\nname = "a"\nmodel = "mill"\ndata = "x"\n' * 2, "given twice: a"),
        ('[audit]\ntolerance = "loose"\n[[controller]]\nname = "a"\nmodel = "m"\ndata = "x"\n',
         "tolerance 'loose'"),
    ],
)  # fmt: skip
def test_a_bad_site_file_is_one_message_naming_it(tmp_path, text, message):
    f = tmp_path / "site.toml"
    f.write_text(text, encoding="utf-8")
    with pytest.raises(SettingsError, match=message) as err:
        load_site(f)
    assert "site.toml" in str(err.value)
