"""The case study and its report: figures, tables and the self-contained HTML page."""

from mpmkit.detection import plot_pcc, plot_pmr
from mpmkit.report._case_study import CaseStudy, reproduce, table4
from mpmkit.report._diagnosis import Diagnosis, diagnose_record
from mpmkit.report._nonlinear import NonlinearRun, NonlinearStudy, nonlinear_study
from mpmkit.report._trajectories import plot_trajectories

__all__ = [
    "CaseStudy",
    "Diagnosis",
    "NonlinearRun",
    "NonlinearStudy",
    "diagnose_record",
    "nonlinear_study",
    "plot_pcc",
    "plot_pmr",
    "plot_trajectories",
    "reproduce",
    "table4",
]
