"""The run-of-mine ore grinding mill circuit (paper eq. 2, Table 1; SPEC §2)."""

from __future__ import annotations

from mpmkit.models._element import Element
from mpmkit.models._matrix import TransferMatrix
from mpmkit.models._process import ProcessModel, Variable

__all__ = ["MILL_SAMPLE_TIME", "mill"]

#: Sample time of the case study: 10 s, in hours (SPEC §2, an assumption of the project).
MILL_SAMPLE_TIME = 10.0 / 3600.0

#: Pole of the near-integrating rows 2 and 3 (paper eq. 2c), 1/h.
NEAR_INTEGRATOR = 1e-6

_K1 = (-2.4e-4, -5.99e-4, 1.45e-3)
_ALPHA1 = (0.5882, 1.353, 2.216)
_THETA1 = (0.011, 0.0639, 0.011)
_K2 = (7.15e-4, 7.22e-3, -1.39e-3)
_K3 = (-0.60, 0.0097, 0.774)


def mill() -> ProcessModel:
    """The grinding mill circuit model of paper eq. 2, time in hours, sample time 10 s.

    Rows (CVs) PSE, JT, SLEV; columns (MVs) CFF, MFO, SFW. PSE and JT are fractions.
    """
    G = TransferMatrix(
        [
            [Element(k, a, t) for k, a, t in zip(_K1, _ALPHA1, _THETA1, strict=True)],
            [Element(k, NEAR_INTEGRATOR) for k in _K2],
            [Element(k, NEAR_INTEGRATOR) for k in _K3],
        ]
    )
    inputs = (
        Variable("CFF", "m³/h", 400.0, 0.0, 800.0, "cyclone feed flow"),
        Variable("MFO", "t/h", 100.0, 0.0, 200.0, "mill feed ore"),
        Variable("SFW", "m³/h", 267.0, 0.0, 400.0, "sump feed water"),
    )
    outputs = (
        Variable("PSE", "fraction", 0.80, 0.60, 0.90, "product particle size, fraction < 75 µm"),
        Variable("JT", "fraction", 0.45, 0.30, 0.50, "total mill charge, fraction of volume"),
        Variable("SLEV", "m³", 5.0, 2.0, 9.5, "sump level"),
    )
    return ProcessModel(
        name="mill",
        inputs=inputs,
        outputs=outputs,
        G=G,
        time_unit="h",
        sample_time=MILL_SAMPLE_TIME,
        description="run-of-mine ore grinding mill circuit, paper eq. 2",
    )
