"""Figures and reports built from the results of the detection methods."""

from mpmkit.detection._plots import plot_pmr

__all__ = ["plot_pmr"]
