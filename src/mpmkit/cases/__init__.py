"""The case studies, one folder each: the grinding mill (paper eq. 2), the nonlinear mill
(the le Roux 2013 circuit) and the Wood–Berry column.

Each folder's ``CASE`` (`Case`) brings its models, scenarios and plants; `cases` finds the
folders, so adding a plant is one new folder. The names a user types resolve here
(`model_spec`, `scenario_for`, `plant_case`).
"""

from mpmkit.cases._registry import Case, PlantCase, cases, find_model, find_plant, find_scenario
from mpmkit.cases._resolve import (
    DEFAULT_MODEL,
    campaign_model,
    default_scenario,
    identified_file,
    load_scenario,
    model_spec,
    model_tuning,
    parse_columns,
    plant_case,
    read_data,
    scenario_for,
    simulate,
    simulation_inputs,
    write_corrected_model,
)
from mpmkit.cases._text import (
    RETRY_NOTE,
    campaign_outcome,
    campaign_request,
    case_study_lines,
    diagnosis_files,
    nonlinear_study_lines,
)

__all__ = [
    "DEFAULT_MODEL",
    "RETRY_NOTE",
    "Case",
    "PlantCase",
    "campaign_model",
    "campaign_outcome",
    "campaign_request",
    "case_study_lines",
    "cases",
    "default_scenario",
    "diagnosis_files",
    "find_model",
    "find_plant",
    "find_scenario",
    "identified_file",
    "load_scenario",
    "model_spec",
    "model_tuning",
    "nonlinear_study_lines",
    "parse_columns",
    "plant_case",
    "read_data",
    "scenario_for",
    "simulate",
    "simulation_inputs",
    "write_corrected_model",
]
