"""The grinding mill case study, all of it in one place (paper eq. 2, Table 1, §6, eq. 18).

- `mill`: the run-of-mine ore grinding mill circuit model (paper eq. 2), carrying its
  experiment defaults (`MILL_EXPERIMENT`: the dither σ per CV and the JT step to 0.50);
- `PAPER_MISMATCH`: the paper's mismatch scenario (eq. 18 values; built as the ``paper``
  scenario by `mpmkit.simulation`);
- `UNCERTAINTY`: the relative standard deviations of eq. 18a–c that campaigns draw from.

Generic code never looks at a model's name: what is the mill's lives here and travels with
the model (`ProcessModel.experiment`) or is passed by the mill's own callers.
"""

from __future__ import annotations

from mpmkit.models._element import Element
from mpmkit.models._matrix import TransferMatrix
from mpmkit.models._process import ExperimentDefaults, ProcessModel, Variable

__all__ = [
    "MILL_DITHER",
    "MILL_EXPERIMENT",
    "MILL_SAMPLE_TIME",
    "PAPER_DESCRIPTION",
    "PAPER_MISMATCH",
    "UNCERTAINTY",
    "mill",
]

#: Sample time of the case study: 10 s, in hours (the paper does not give one; 10 s is assumed).
MILL_SAMPLE_TIME = 10.0 / 3600.0

#: Pole of the near-integrating rows 2 and 3 (paper eq. 2c), 1/h.
NEAR_INTEGRATOR = 1e-6

#: Dither standard deviations per CV of the mill, model units: "signal power 0.01" in
#: display units (%, %, m³) read as σ = 0.1 %, 0.1 %, 0.1 m³ (an assumed reading).
MILL_DITHER = {"PSE": 0.001, "JT": 0.001, "SLEV": 0.1}

#: The mill's experiments: that dither, the JT set-point step to 0.50 (paper §6.1) and the
#: paper's mismatch scenario.
MILL_EXPERIMENT = ExperimentDefaults(
    dither=MILL_DITHER, step_cv="JT", step_to=0.50, scenario="paper"
)

#: Paper eq. 18 scenario: (output, input) → multipliers of k, α, θ. Rows PSE and
#: JT of k and α changed, θ of PSE/CFF × 1.27, row SLEV exact.
PAPER_MISMATCH: dict[tuple[str, str], dict[str, float]] = {
    (out, inp): {
        "gain": gain,
        "pole": pole,
        "delay": 1.27 if (out, inp) == ("PSE", "CFF") else 1.0,
    }
    for out, gains, poles in (
        ("PSE", (1.31, 1.14, 1.31), (1.18, 1.0, 1.19)),
        ("JT", (0.35, 0.89, 0.84), (0.60, 1.0, 0.40)),
    )
    for inp, gain, pole in zip(("CFF", "MFO", "SFW"), gains, poles, strict=True)
}
PAPER_DESCRIPTION = "paper eq. 18: rows PSE and JT of k and alpha changed, theta_11 x 1.27"

#: Relative standard deviations (paper eq. 18a–c): (output, input) → {parameter: σ}.
UNCERTAINTY: dict[tuple[str, str], dict[str, float]] = {
    ("PSE", "CFF"): {"gain": 0.31, "tau": 0.18, "delay": 0.27},
    ("PSE", "MFO"): {"gain": 0.14},
    ("PSE", "SFW"): {"gain": 0.31, "tau": 0.19},
    ("JT", "CFF"): {"gain": 0.65, "tau": 0.40},
    ("JT", "MFO"): {"gain": 0.11},
    ("JT", "SFW"): {"gain": 0.16, "tau": 0.60},
}

_K1 = (-2.4e-4, -5.99e-4, 1.45e-3)
_ALPHA1 = (0.5882, 1.353, 2.216)
_THETA1 = (0.011, 0.0639, 0.011)
_K2 = (7.15e-4, 7.22e-3, -1.39e-3)
_K3 = (-0.60, 0.0097, 0.774)


def mill() -> ProcessModel:
    """The grinding mill circuit model of paper eq. 2, time in hours, sample time 10 s.

    Rows (CVs) PSE, JT, SLEV; columns (MVs) CFF, MFO, SFW. PSE and JT are fractions.

    Returns
    -------
    ProcessModel
        The 3 × 3 model with its experiment defaults (`MILL_EXPERIMENT`).

    Examples
    --------
    >>> model = mill()
    >>> model.output_names, model.input_names, model.time_unit
    (['PSE', 'JT', 'SLEV'], ['CFF', 'MFO', 'SFW'], 'h')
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
        experiment=MILL_EXPERIMENT,
    )
