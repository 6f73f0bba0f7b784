"""Closed loop: mismatch scenarios, excitation signals and the simulator."""

from mpmkit.simulation._build import (
    BUILT_IN_EXCITATIONS,
    ExcitationOptions,
    build_excitation,
    excitation_from_text,
    parse_bands,
    parse_sigmas,
    run_lines,
    short_run_notes,
)
from mpmkit.simulation._closed_loop import (
    DEFAULT_SAMPLES,
    RunOptions,
    check_seed,
    default_scenario,
    disturbance_streams,
    limit_notes,
    simulate,
)
from mpmkit.simulation._excitation import Disturbance, Excitation
from mpmkit.simulation._null import closed_loop_null
from mpmkit.simulation._plant_loop import plant_model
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
from mpmkit.simulation._steps import DEFAULT_STEP_SIZE, open_loop_steps, step_hold

__all__ = [
    "BUILTIN_SCENARIOS",
    "BUILT_IN_EXCITATIONS",
    "DEFAULT_SAMPLES",
    "DEFAULT_STEP_SIZE",
    "ChannelMismatch",
    "Disturbance",
    "Excitation",
    "ExcitationOptions",
    "ExcitationRecipe",
    "ExcitationSchedule",
    "RunOptions",
    "Scenario",
    "SetpointSignal",
    "build_excitation",
    "channel_truth",
    "check_scenario_file",
    "check_seed",
    "closed_loop_null",
    "default_scenario",
    "disturbance_streams",
    "excitation_from_text",
    "limit_notes",
    "load_excitation",
    "load_scenario",
    "open_loop_steps",
    "parse_bands",
    "parse_frequency",
    "parse_sigmas",
    "plant_model",
    "run_lines",
    "scenario_from_meta",
    "short_run_notes",
    "simulate",
    "step_hold",
]
