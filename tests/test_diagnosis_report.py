"""``mpmkit diagnose DATA --html``: one self-contained page of the user's own diagnosis,
its answer the same as the JSON's, opened in a real headless browser."""

import html
import json
import re

import pytest

from _browser import dump_dom
from mpmkit.cli import main
from mpmkit.models import wood_berry
from mpmkit.simulation import simulate


@pytest.fixture(scope="module")
def drift(tmp_path_factory):
    """Wood–Berry after its drift (XD/R gain ×1.3, XB/R delay +2 min, XB/S τ ×1.4),
    24 h of the default dither, noise σ 0.01 mol % on both CVs."""
    folder = tmp_path_factory.mktemp("drift")
    rec = simulate(wood_berry(), "wood-berry-drift", "dither", hours=24, seed=11,
                   noise={"XD": 0.01, "XB": 0.01})  # fmt: skip
    rec.write(folder / "wb.parquet")
    return folder


@pytest.fixture(scope="module")
def report(drift):
    page, doc = drift / "report.html", drift / "d.json"
    args = ["diagnose", str(drift / "wb.parquet"), "--method", "both", "--html", str(page)]
    assert main([*args, "--json", str(doc)]) == 0
    return page.read_text(encoding="utf-8"), json.loads(doc.read_text(encoding="utf-8"))


def _cells(page: str, channel: str) -> list[list[str]]:
    """Every table row of the page that starts with ``channel``, as cell texts."""
    rows = re.findall(r"<tr>(.*?)</tr>", page)
    cells = [[html.unescape(c) for c in re.findall(r"<td[^>]*>(.*?)</td>", r)] for r in rows]
    return [c for c in cells if c and c[0] == channel]


def test_the_page_holds_the_json_answer_and_is_self_contained(report):
    page, doc = report
    assert page.startswith("<!DOCTYPE html>")
    assert "http://" not in page and "https://" not in page  # nothing fetched
    # the cost ranking, |Π| and ΔP, the partial correlations, the record
    assert page.count("data:image/png;base64,") == 5
    for c in doc["pmr"]["channels"]:
        name = f"{c['output']}/{c['input']}"
        words = [(r[1], r[2:5]) for r in _cells(page, name) if len(r) >= 5]
        # the strict table's row: mismatch word, then gain / dynamics / delay cells
        want = c["mismatch"], [c[k]["verdict"] for k in ("gain", "dynamics", "delay")]
        assert any(w == want[0] and [x.split()[0] for x in v] == want[1] for w, v in words)
        assert any(r[1] == c["control"]["verdict"] for r in _cells(page, name))
    for w in doc["warnings"]:
        assert html.escape(w) in page
    settings = json.loads(html.unescape(re.search(r"<pre>(.*?)</pre>", page, re.S)[1]))
    assert settings["method"] == "both" and settings["tolerance"] == "control"
    assert settings["performance_loss"] == pytest.approx(0.1)  # the default threshold
    assert settings["samples"] == 1440 and settings["sample_time"] == "1 min"


def test_the_delay_the_drift_made_is_on_the_page(report):
    # truth from the scenario's definition: XB/R's delay is 2 min (2 samples) longer
    page, _ = report
    (row,) = [r for r in _cells(page, "XB/R") if len(r) == 5 and r[4].startswith("longer")]
    value, low, high = map(float, re.findall(r"-?\d+\.\d+", row[4]))
    assert low <= 2.0 <= high and abs(value - 2.0) < 0.2


def test_the_page_renders_in_a_headless_browser(report, drift, tmp_path):
    dom, console = dump_dom(drift / "report.html", tmp_path / "profile")
    assert 'data-images-loaded="5/5"' in dom  # every figure decoded
    assert not console, console
    assert "Row tests of the time-domain fit" in dom


def test_the_strict_question_has_no_cost_figure(drift, tmp_path):
    page = tmp_path / "strict.html"
    args = ["diagnose", str(drift / "wb.parquet"), "--tolerance", "strict"]
    assert main([*args, "--html", str(page)]) == 0
    text = page.read_text(encoding="utf-8")
    assert text.count("data:image/png;base64,") == 3  # |Π|, ΔP, the record
    assert "Control relevance" not in text


def test_a_bad_html_path_is_refused_before_any_work(drift, capsys):
    data = str(drift / "wb.parquet")
    assert main(["diagnose", data, "--html", str(drift / "report.txt")]) == 2
    err = capsys.readouterr().err
    assert "--html" in err and ".html" in err
    (drift / "exists.html").write_text("keep", encoding="utf-8")
    assert main(["diagnose", data, "--html", str(drift / "exists.html")]) == 2
    assert "--force" in capsys.readouterr().err
    assert (drift / "exists.html").read_text(encoding="utf-8") == "keep"
