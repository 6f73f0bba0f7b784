"""mpmkit.diagnose reads a data file as `mpmkit diagnose --model FILE` does, and refuses a
model whose variables are not the record's."""

import pytest

import mpmkit
from mpmkit.errors import SettingsError
from mpmkit.models import mill, model_to_toml, wood_berry


@pytest.fixture(scope="module")
def export(tmp_path_factory):
    """A historian export of the column (no metadata: no model, no tuning) and its model
    file with an [mpc] horizon of 30 samples."""
    where = tmp_path_factory.mktemp("export")
    rec = mpmkit.simulate(wood_berry(), "none", "step", hours=4, seed=2)
    data = where / "export.csv"
    rec.to_pandas().to_csv(data)
    model = where / "column.toml"
    model.write_text(model_to_toml(wood_berry(), mpc={"horizon": 30}), encoding="utf-8")
    return data, model


def test_a_model_file_gives_a_historian_export_its_tuning(export):
    data, model = export
    d = mpmkit.diagnose(data, model=str(model), method="pmr")
    assert d.record.tuning is not None and d.record.tuning.horizon == 30  # the file's [mpc]
    assert d.record.tuning_source == "model file"
    assert d.pmr.settings.tolerances.horizon_samples == 30  # the pole rule reads it


def test_a_model_of_other_variables_is_refused_by_name():
    rec = mpmkit.simulate(wood_berry(), "none", "step", hours=2, seed=1)
    with pytest.raises(SettingsError, match=r"MVs CFF, MFO, SFW; the record has R, S"):
        mpmkit.diagnose(rec, model=mill())
