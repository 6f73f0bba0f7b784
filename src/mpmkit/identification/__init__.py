"""Models from step tests: fit the paper's element form to data (`mpmkit identify`).

`identify` fits any record against a template model; `identify_mill_2013` runs the step
tests on the nonlinear 2013 circuit and identifies the MPC's model of it (``mill-2013``).
"""

from mpmkit.identification._delays import parse_measurement_delays
from mpmkit.identification._files import write_reports
from mpmkit.identification._identify import ChannelIdentification, Identification, identify
from mpmkit.identification._mill import (
    MEASUREMENT_DELAYS,
    MILL_2013_MPC,
    STEP_AMPLITUDE,
    STEP_HOURS,
    identify_mill_2013,
    mill_2013_file,
    mill_2013_template,
    step_tests,
)
from mpmkit.identification._plots import plot_identification
from mpmkit.identification._truth import LinearisedTruth, linearised_truth, operating_point

__all__ = [
    "MEASUREMENT_DELAYS",
    "MILL_2013_MPC",
    "STEP_AMPLITUDE",
    "STEP_HOURS",
    "ChannelIdentification",
    "Identification",
    "LinearisedTruth",
    "identify",
    "identify_mill_2013",
    "linearised_truth",
    "mill_2013_file",
    "mill_2013_template",
    "operating_point",
    "parse_measurement_delays",
    "plot_identification",
    "step_tests",
    "write_reports",
]
