"""Excitation design: what an excitation will decide before it runs, and a better one.

Model → controller → closed loop → detection → **design** → report: the prediction runs the
closed loop (`mpmkit.simulation`) and asks detection's Cramér–Rao bound what the data would
decide.
"""

from mpmkit.design._builtin import (
    DesignFiles,
    DesignOutcome,
    design_against_paper,
    mill_design,
    quiet_cvs_note,
    write_design,
)
from mpmkit.design._plots import plot_prediction
from mpmkit.design._predict import (
    Basis,
    ClosedLoopInformation,
    ExcitationCost,
    Prediction,
    paper_dither,
    predict,
)
from mpmkit.design._search import Design, design_excitation
from mpmkit.design._text import comparison_text

__all__ = [
    "Basis",
    "ClosedLoopInformation",
    "Design",
    "DesignFiles",
    "DesignOutcome",
    "ExcitationCost",
    "Prediction",
    "comparison_text",
    "design_against_paper",
    "design_excitation",
    "mill_design",
    "paper_dither",
    "plot_prediction",
    "predict",
    "quiet_cvs_note",
    "write_design",
]
