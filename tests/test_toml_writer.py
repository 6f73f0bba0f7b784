"""Every file mpmkit writes as TOML parses back with `tomllib` to the values written.

One writer (`mpmkit.models.dump_toml`, on ``tomli-w``) serves model files, corrected model
files, excitation recipes and scenarios; names and descriptions holding quotes,
backslashes, line breaks and unicode read back as given (a quote in a scenario's
description once made the file invalid TOML).
"""

import tomllib
from types import SimpleNamespace

import pytest

from mpmkit.detection import corrected_model_toml
from mpmkit.models import (
    Element,
    ExperimentDefaults,
    ProcessModel,
    SumElement,
    TransferMatrix,
    Variable,
    dump_toml,
    load_model,
    model_to_toml,
)
from mpmkit.simulation import (
    ChannelMismatch,
    ExcitationRecipe,
    Scenario,
    SetpointSignal,
    load_excitation,
    load_scenario,
)

ODD = [
    'a "quoted" name',
    "back\\slash \\n not a newline",
    "two\nlines",
    "unicode: τ, θ, m³/h, µ, ü, 中文, \u00a0",
    "tab\tand a # hash and ' apostrophe",
]


def _model(text: str) -> ProcessModel:
    sum_ = SumElement([Element(-0.05, 1.0, 0.1), Element(0.02, 0.2, 0.0)], reference=0)
    return ProcessModel(
        text.splitlines()[0][:40] or "m",
        (
            Variable("U1", text, 1.0, -2.0, 3.0, description=text),
            Variable("Uµ", "m³/h", 0.0, -1.0, 1.0),
        ),
        (Variable("Y1", "%", 0.5, 0.0, 1.0, description=text),),
        TransferMatrix([[sum_, Element.integrator(0.3, 0.05)]]),
        "min",
        0.01,
        description=text,
        experiment=ExperimentDefaults(dither={"Y1": 0.01}, step_cv="Y1", step_to=0.6),
    )


@pytest.mark.parametrize("text", ODD)
def test_a_model_file_reads_back_as_written(tmp_path, text):
    model = _model(text)
    mpc = {"horizon": 30, "q": [2.0], "soft_constraints": False}
    columns = {text: "U1", 'FIC-"1"': "Y1"}
    written = model_to_toml(model, mpc=mpc, columns=columns, forms={"Y1/U1": "gain+k"})
    doc = tomllib.loads(written)
    assert doc["description"] == text
    assert doc["input"][0]["unit"] == text
    assert doc["output"][0]["description"] == text
    assert doc["mpc"] == mpc
    assert doc["columns"] == columns
    assert [t.get("reference", False) for t in doc["element"]] == [True, False, False]
    path = tmp_path / "m.toml"
    path.write_text(written, encoding="utf-8")
    spec = load_model(path)
    assert spec.model == model
    assert spec.model.experiment == model.experiment
    assert (spec.mpc, spec.columns) == (mpc, columns)


@pytest.mark.parametrize("text", ODD)
def test_a_corrected_model_file_reads_back_as_written(tmp_path, text):
    """`corrected_model_toml` with one channel re-identified: its comments stay comments."""
    model = _model(text)
    ratio = SimpleNamespace(verdict="higher", estimate=1.5, ci=(1.2, 1.8))
    kept = SimpleNamespace(verdict="none", estimate=1.0, ci=(0.9, 1.1))
    fit = SimpleNamespace(
        mismatch="yes", gain=ratio, dynamics=kept, delay=kept, integrating=False, dtheta=0.0
    )
    result = SimpleNamespace(
        model=model,
        fits=[[fit, None]],
        estimator="time-domain",
        settings=SimpleNamespace(tolerances=SimpleNamespace(confidence=0.95)),
    )
    written = corrected_model_toml(result, columns={text: "U1"})
    assert written.count("# re-identified from data") == 1
    doc = tomllib.loads(written)
    assert (doc["description"], doc["columns"]) == (text, {text: "U1"})
    path = tmp_path / "m.toml"
    path.write_text(written, encoding="utf-8")
    back = load_model(path).model
    assert back.G[0, 0].static_gain == pytest.approx(1.5 * model.G[0, 0].static_gain)
    assert back.G[0, 1] == model.G[0, 1]


@pytest.mark.parametrize("text", ODD)
def test_a_recipe_file_reads_back_as_written(tmp_path, text):
    recipe = ExcitationRecipe(
        {
            "Y1": (
                SetpointSignal("prbs", 0.001, hold="5min"),
                SetpointSignal("multisine", 0.25, band=("1rad/h", 3.5), exclude=[(1.5, 2.0)]),
            )
        },
        name=text,
        description=text,
        design={"note": text, "noise": {"Y1": 0.5}, "hours": 24.0},
    )
    doc = tomllib.loads(recipe.to_toml())
    assert (doc["name"], doc["description"], doc["design"]["note"]) == (text, text, text)
    assert doc["signal"] == [{"cv": "Y1", **s.to_dict()} for _, _, s in recipe.components()]
    path = tmp_path / "r.toml"
    path.write_text(recipe.to_toml(), encoding="utf-8")
    back = load_excitation(path)
    assert (back.name, back.description, back.signals) == (text, text, recipe.signals)


@pytest.mark.parametrize("text", ODD)
def test_a_scenario_file_reads_back_as_written(tmp_path, text):
    scenario = Scenario("x", (), 'a "q"')
    assert tomllib.loads(scenario.to_toml()) == {"name": "x", "description": 'a "q"'}
    scenario = Scenario(
        text, (ChannelMismatch("Y1", "U1", gain=1.3, start="2h"), ChannelMismatch("Y1", "Uµ"))
    )
    doc = tomllib.loads(scenario.to_toml())
    assert doc["name"] == text
    assert doc["channel"] == scenario.to_dict()["channels"]
    path = tmp_path / "s.toml"
    path.write_text(scenario.to_toml(), encoding="utf-8")
    assert load_scenario(path) == scenario


def test_the_writer_keeps_comments_as_comments_and_every_value():
    doc = {
        "name": ODD[0],
        "list": [1, 2.5, "x"],
        "table": {"inner": {"a": ODD[2]}, "b": True},
        "array": [{"k": ODD[1]}, {"k": ODD[3]}],
        "nested": [{"t": {"x": 1}}],
    }
    text = dump_toml(doc, ["header", "with\na line break", ODD[3]])
    assert tomllib.loads(text) == doc
    assert text.startswith("# header\n# with\n# a line break\n# unicode")
