"""The case study end to end: report files, one source of truth, a real headless browser."""

import json
import shutil
import subprocess

import numpy as np
import pytest

from mpmkit.cli import main
from mpmkit.report import reproduce

CHROMIUM_FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--hide-scrollbars",
]


@pytest.fixture(scope="module")
def case(tmp_path_factory):
    return reproduce(tmp_path_factory.mktemp("results"), seed=7)


def test_reproduce_writes_report_figures_tables_and_data(case):
    names = {p.name for p in case.files.values()}
    assert {"report.html", "results.json", "diagnosis.csv", "table3.csv"} <= names
    assert {"step.parquet", "dither.parquet", "fig4_pmr_magnitude.png"} <= names
    html = case.report.read_text()
    assert html.count("data:image/png;base64,") == 5
    assert "http://" not in html and "https://" not in html  # self-contained
    for text in ("Table 3", "Table 4", "Settings", "0.940", "1.143"):
        assert text in html
    doc = json.loads(case.files["results"].read_text())
    assert doc["settings"]["seed_dither"] == 7 and doc["settings"]["sample_time_s"] == 10


def test_table4_truth_is_the_analytic_ratio(case):
    t = case.table4["M(0)"]
    np.testing.assert_allclose(t["truth"][0], [1.31 / 1.18, 1.14, 1.31 / 1.19])
    np.testing.assert_allclose(t["truth"][1], [0.35, 0.89, 0.84])
    np.testing.assert_allclose(t["ours"], t["truth"], rtol=0.02)
    # longer PSE/CFF delay: ΔP falls with ω at high frequency by about Δθ = 0.00297 h
    assert case.table4["dP slope"]["truth"][0][0] == pytest.approx(-0.00297, rel=0.1)
    assert case.table4["dP slope"]["ours"][0][0] == pytest.approx(-0.00297, rel=0.1)


def test_report_verdicts_equal_those_of_diagnose_on_the_same_files(case, tmp_path):
    doc = json.loads(case.files["results"].read_text())
    for method, data in (("pmr", "dither data"), ("pcc", "step data")):
        out = tmp_path / f"{method}.json"
        assert (
            main(["diagnose", str(case.files[data]), "--method", method, "--json", str(out)]) == 0
        )
        cli = json.loads(out.read_text())["channels"]
        rep = doc[method]["channels"]
        key = ("mismatch", "gain", "dynamics", "delay") if method == "pmr" else ("mismatch",)
        for a, b in zip(cli, rep, strict=True):
            for k in key:
                va = a[k]["verdict"] if isinstance(a[k], dict) else a[k]
                vb = b[k]["verdict"] if isinstance(b[k], dict) else b[k]
                assert va == vb, (a["output"], a["input"], k)


def _chromium() -> str:
    """The headless browser; `make test` runs ``tools/ensure-browser`` first, which installs
    Debian's chromium where it can. This test installs nothing itself."""
    found = shutil.which("chromium") or shutil.which("chromium-browser")
    if not found:
        pytest.fail(
            "no headless browser: run tools/ensure-browser (as root it installs Debian's "
            "chromium) or install Debian's package 'chromium'"
        )
    return found


def test_report_renders_in_a_headless_browser(case, tmp_path):
    from PIL import Image

    browser = _chromium()
    url = case.report.resolve().as_uri()
    profile = tmp_path / "profile"
    shot = tmp_path / "shot.png"
    common = [browser, *CHROMIUM_FLAGS, f"--user-data-dir={profile}", "--enable-logging=stderr"]
    dom = subprocess.run(
        [*common, "--virtual-time-budget=5000", "--dump-dom", url],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert dom.returncode == 0, dom.stderr[-2000:]
    assert 'data-images-loaded="5/5"' in dom.stdout  # every embedded figure decoded
    console = [ln for ln in dom.stderr.splitlines() if ":CONSOLE" in ln]
    assert not console, console
    run = subprocess.run(
        [*common, "--window-size=1280,2400", f"--screenshot={shot}", url],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert run.returncode == 0 and shot.exists(), run.stderr[-2000:]
    img = np.asarray(Image.open(shot).convert("L"), dtype=float)
    assert img.shape == (2400, 1280)
    dark = np.mean(img < 200)  # text, table lines and plotted curves
    assert 0.02 < dark < 0.6, dark
    # the figures are there: many distinct grey levels below the first screen
    assert len(np.unique(img[1200:].astype(int))) > 50
