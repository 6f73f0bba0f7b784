"""Records and files: historian columns, metadata that makes diagnose need no flags."""

import numpy as np
import pytest

import mpmkit
from mpmkit.data import read_record
from mpmkit.errors import DataError


@pytest.fixture(scope="module")
def short_run():
    return mpmkit.simulate(scenario="paper", hours=1, seed=5, noise={"PSE": 5e-4})


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_file_round_trip_keeps_data_and_metadata(tmp_path, short_run, suffix):
    path = short_run.write(tmp_path / f"run{suffix}")
    back = read_record(path)
    assert list(back.to_pandas().columns) == [
        "time",
        "CFF",
        "MFO",
        "SFW",
        "PSE",
        "JT",
        "SLEV",
        "PSE_SP",
        "JT_SP",
        "SLEV_SP",
    ]
    # parquet keeps float64 exactly; CSV text with the writer's digits: 1e-9 relative
    tol = 1e-9 if suffix == ".csv" else 0
    np.testing.assert_allclose(back.u, short_run.u, rtol=tol)
    np.testing.assert_allclose(back.y, short_run.y, rtol=tol)
    np.testing.assert_allclose(back.time, short_run.time, rtol=tol, atol=1e-12)
    assert back.model == short_run.model
    for key in ("seed", "scenario", "excitation", "sample_time", "noise"):
        assert back.meta[key] == short_run.meta[key]


def test_engineering_units_are_operating_point_plus_deviation(short_run):
    # physical margins: near the operating point (50 of ranges of 200–800), not in deviation
    # units (which would be near 0)
    assert short_run.u[0] == pytest.approx(short_run.model.u_op, abs=50)
    assert short_run.to_pandas()["JT_SP"].iloc[0] == pytest.approx(0.45, abs=0.01)


def test_missing_and_empty_files_are_named(tmp_path):
    with pytest.raises(DataError, match="no such file"):
        read_record(tmp_path / "nope.csv")
    (tmp_path / "e.csv").write_text("")
    with pytest.raises(DataError, match="empty"):
        read_record(tmp_path / "e.csv")


def test_missing_column_and_bad_value_are_named(tmp_path, short_run):
    df = short_run.to_pandas()
    model = short_run.model
    df.drop(columns="SFW").to_csv(tmp_path / "a.csv", index=False)
    with pytest.raises(DataError, match=r"missing column.*SFW"):
        read_record(tmp_path / "a.csv", model=model)
    df = df.astype({"JT": object})
    df.loc[3, "JT"] = "bad"
    df.to_csv(tmp_path / "b.csv", index=False)
    with pytest.raises(DataError, match=r"column 'JT', line 5.*'bad'"):
        read_record(tmp_path / "b.csv", model=model)
    df.to_csv(tmp_path / "c.csv", index=False)
    with pytest.raises(DataError, match="no model metadata"):
        read_record(tmp_path / "c.csv")


def test_a_records_summary_is_the_one_summary_type(short_run):
    from mpmkit.detection import Summary

    s = short_run.summary()
    assert isinstance(s, Summary) and s.header[0] == "variable"
    assert [r[0] for r in s.rows] == [*short_run.model.input_names, *short_run.model.output_names]
    assert float(s.rows[0][2]) == pytest.approx(short_run.u[:, 0].min(), rel=1e-4)
    assert str(s) == s.as_text() and "<table" in short_run._repr_html_()
    assert s.to_pandas().shape == (len(s.rows), 6)


def test_a_files_tuning_is_the_records_typed_tuning(tmp_path, short_run):
    back = read_record(short_run.write(tmp_path / "t.csv"))
    assert back.tuning == short_run.tuning and back.tuning_source == "record"
    assert "tuning" not in back.meta
