"""Numbers a person reads: delays in samples beside the model's unit, tiny values at the
precision of their interval (not machine precision in a unit nobody thinks in)."""

import re

import pytest

import mpmkit
from mpmkit.detection import estimate_pmr, parameter_cells
from mpmkit.report._html import _pmr_cells


@pytest.fixture(scope="module")
def paper_clean():
    """The paper's scenario without noise: matched delays are zero to round-off, PSE/CFF's
    delay is 1.07 samples longer (SPEC's truth table), the JT channels integrate."""
    return estimate_pmr(mpmkit.simulate(scenario="paper", duration="6h", seed=2))


def test_table_cells_carry_no_machine_precision(paper_clean):
    for c in paper_clean.channels():
        for text in parameter_cells(paper_clean, c):
            assert not re.search(r"\de-\d", text), (c["output"], c["input"], text)
    by = {(c["output"], c["input"]): c for c in paper_clean.channels()}
    assert parameter_cells(paper_clean, by["PSE", "MFO"])[2] == "none 0.00 [0.00, 0.00]"
    pole = parameter_cells(paper_clean, by["JT", "MFO"])[1]
    assert pole.endswith("α_p [1/h]") and pole.startswith("none 0 [0, 0]"), pole


def test_the_report_gives_a_delay_in_samples_and_seconds(paper_clean):
    by = {(c["output"], c["input"]): c for c in paper_clean.channels()}
    cells = _pmr_cells(paper_clean, by["PSE", "CFF"], ("higher", "faster", "longer"), "yes")
    delay = re.sub(r"<[^>]+>", "", cells[3])
    # 1.07 samples of 10 s: the printed samples times the sample time, to 3 digits
    assert delay == "longer 1.07 [1.07, 1.07] (10.7 s)", delay
    matched = re.sub(r"<[^>]+>", "", _pmr_cells(paper_clean, by["PSE", "MFO"], (None,) * 3,
                                                 "yes")[3])  # fmt: skip
    assert matched == "none 0.00 [0.00, 0.00]", matched  # no "(5.95e-07 s)"


def test_a_designs_bands_never_reach_above_the_nyquist_frequency():
    import math
    from types import SimpleNamespace

    from mpmkit.design._search import _candidates
    from mpmkit.simulation import parse_frequency

    for model in (mpmkit.mill(), mpmkit.models.wood_berry()):
        nyq = math.pi / model.sample_time
        cli = SimpleNamespace(model=model, n=8640)
        tops = [
            parse_frequency(s["band"][1], model.time_unit, "band")
            for family, s in _candidates(cli, ())
            if family == "multisine" and "band" in s
        ]
        assert tops and max(tops) <= nyq  # written rounded up, every run of it warned
        assert max(tops) > 0.999 * nyq  # still the whole band: 4 digits, rounded down
