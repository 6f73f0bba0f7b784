"""Closed loop: mismatch scenarios, excitation signals and the simulator."""

from mpmkit.simulation._closed_loop import (
    DEFAULT_HOURS,
    DEFAULT_SAMPLES,
    check_seed,
    default_scenario,
    disturbance_streams,
    limit_notes,
    simulate,
)
from mpmkit.simulation._excitation import DEFAULT_DITHER, Disturbance, Excitation
from mpmkit.simulation._null import closed_loop_null
from mpmkit.simulation._plant_loop import PLANTS, plant_model
from mpmkit.simulation._scenario import (
    BUILTIN_SCENARIOS,
    ChannelMismatch,
    Scenario,
    channel_truth,
    check_scenario_file,
    load_scenario,
    scenario_from_meta,
)
from mpmkit.simulation._signals import (
    ExcitationRecipe,
    ExcitationSchedule,
    SetpointSignal,
    load_excitation,
    parse_frequency,
)

__all__ = [
    "BUILTIN_SCENARIOS",
    "DEFAULT_DITHER",
    "DEFAULT_HOURS",
    "DEFAULT_SAMPLES",
    "PLANTS",
    "ChannelMismatch",
    "Disturbance",
    "Excitation",
    "ExcitationRecipe",
    "ExcitationSchedule",
    "Scenario",
    "SetpointSignal",
    "channel_truth",
    "check_scenario_file",
    "check_seed",
    "closed_loop_null",
    "default_scenario",
    "disturbance_streams",
    "limit_notes",
    "load_excitation",
    "load_scenario",
    "parse_frequency",
    "plant_model",
    "scenario_from_meta",
    "simulate",
]
