"""The nonlinear mill's LTI model: step tests on the 2013 circuit and their identification.

`mill_2013_template` is the starting point: the Survey 3 operating point, the variables'
limits and, as starting values, the elements of the paper's mill model (eq. 2). The step
tests are one small step per MV from the steady state (each its own segment of the record,
so the sump's integration in one test does not move the operating point of the next), and
`identify` fits every element in the paper's form. `mpmkit identify --plant nonlinear-mill`
runs both; the built-in model ``mill-2013`` is that result.
"""

from __future__ import annotations

from importlib.metadata import version

import numpy as np

from mpmkit.data import Record
from mpmkit.identification._identify import Identification, identify
from mpmkit.models import MILL_DITHER, ExperimentDefaults, ProcessModel, Variable, mill
from mpmkit.plants import MILL_PLANT_INPUTS, MILL_PLANT_OUTPUTS, Mill2013, MillPlant

__all__ = [
    "MEASUREMENT_DELAYS",
    "STEP_AMPLITUDE",
    "STEP_HOURS",
    "identify_mill_2013",
    "mill_2013_template",
    "step_tests",
]

#: Step size of each MV's test, as a share of its operating point (small: the model is a
#: linearisation, and larger steps bend the responses).
STEP_AMPLITUDE = 0.005
#: Length of each step test, h, and the rest before the step, h.
STEP_HOURS = 3.0
STEP_LEAD = 5.0 / 60.0

#: The circuit's analyser dead times, h (PSE and JT, 1 min; the sump level has none):
#: known from the instruments, so taken out of the fit (`identify`).
MEASUREMENT_DELAYS = dict(MillPlant().delays)

#: The MPC tuning the nonlinear circuit needs: a 20-min horizon and strong move weights.
#: The paper's (20 samples, r = 0.1) drives the circuit unstable: the cyclone answers a
#: CFF move at once (PSE jumps the wrong way first), which the first-order model lacks,
#: and fast moves feed that back (PSE σ 0.12 with the paper's tuning, 0.003 with this).
MILL_2013_MPC = {"horizon": 120, "control_horizon": 10, "r": [30.0, 30.0, 30.0]}

#: The set-point step of the model's experiments: JT from Survey 3 (0.337) to 0.35.
STEP_JT = 0.35

#: Limits of the MPC's variables around Survey 3 (low, high, unit, description).
_LIMITS = {
    "CFF": (250.0, 500.0, "m³/h", "cyclone feed flow"),
    "MFO": (30.0, 100.0, "t/h", "mill feed ore (MIW ratioed to it)"),
    "SFW": (60.0, 220.0, "m³/h", "sump feed water"),
    "PSE": (0.55, 0.80, "fraction", "product particle size, fraction < 75 µm"),
    "JT": (0.25, 0.45, "fraction", "total mill charge, fraction of volume"),
    "SLEV": (2.0, 10.0, "m³", "sump volume"),
}


def mill_2013_template(plant: MillPlant | None = None) -> ProcessModel:
    """The MPC's variables at the plant's steady state, with the paper model's elements as
    the identification's starting values.

    Returns
    -------
    ProcessModel
        The template: variables CFF, MFO, SFW → PSE, JT, SLEV at the steady state, the
        paper's elements.

    Examples
    --------
    >>> template = mill_2013_template()  # doctest: +SKIP
    >>> template.input_names  # doctest: +SKIP
    ['CFF', 'MFO', 'SFW']
    """
    plant = plant or MillPlant()
    y0 = plant.true_outputs(plant.inputs)
    ops = dict(zip(MILL_PLANT_INPUTS + MILL_PLANT_OUTPUTS, [*plant.inputs, *y0], strict=True))

    def var(name: str) -> Variable:
        lo, hi, unit, text = _LIMITS[name]
        return Variable(name, unit, float(ops[name]), lo, hi, text)

    paper = mill()
    return ProcessModel(
        name="mill-2013",
        inputs=tuple(var(n) for n in MILL_PLANT_INPUTS),
        outputs=tuple(var(n) for n in MILL_PLANT_OUTPUTS),
        G=paper.G,
        time_unit="h",
        sample_time=plant.sample_time,
        description="le Roux (2013) grinding circuit at Survey 3, identified from step tests",
        experiment=ExperimentDefaults(
            dither=dict(MILL_DITHER),
            step_cv="JT",
            step_to=STEP_JT,
            scenario="none",
            mpc=dict(MILL_2013_MPC),
        ),
    )


def step_tests(
    circuit: Mill2013 | None = None,
    amplitude: float = STEP_AMPLITUDE,
    hours: float = STEP_HOURS,
    template: ProcessModel | None = None,
    state: np.ndarray | None = None,
    inputs: np.ndarray | None = None,
) -> Record:
    """One step test per MV on the circuit from a steady state (default Survey 3; else
    ``state`` with its MVs ``inputs``), noise-free: ``amplitude`` × the MV's value there,
    held ``hours``; a segment each.

    Returns
    -------
    Record
        Three segments, one per MV step, in the template's variables (CFF, MFO, SFW →
        PSE, JT, SLEV).

    Examples
    --------
    The circuit is integrated in compiled code (seconds on first use):

    >>> record = step_tests(hours=1.0)  # doctest: +SKIP
    >>> record.segments  # doctest: +SKIP
    (0, 390, 780)
    """
    circuit = circuit or Mill2013()
    template = template or mill_2013_template(MillPlant(circuit, state=state, inputs=inputs))
    ts = template.sample_time
    lead, n = round(STEP_LEAD / ts), round(hours / ts)
    U, Y = [], []
    for j in range(len(MILL_PLANT_INPUTS)):
        plant = MillPlant(circuit, state=state, inputs=inputs)
        u = np.tile(plant.inputs, (lead + n, 1))
        u[lead:, j] += amplitude * plant.inputs[j]
        U.append(u)
        # `MillPlant.step` returns the CVs at the end of the sample it holds u for: the
        # record's y_n is measured before u_n acts (as in the closed loop, `run_plant`)
        y = plant.run(u)
        Y.append(np.vstack([y[:1], y[:-1]]))
    size = lead + n
    return Record(
        time=np.arange(size * len(U)) * ts,
        u=np.vstack(U),
        y=np.vstack(Y),
        r=None,
        model=template,
        meta={
            "generator": f"mpmkit {version('mpmkit')} identify --plant nonlinear-mill",
            "experiment": "step tests",
            "amplitude": amplitude,
            "hours": hours,
            "lead_hours": STEP_LEAD,
        },
        segments=tuple(range(0, size * len(U), size)),
    )


def identify_mill_2013(
    amplitude: float = STEP_AMPLITUDE, hours: float = STEP_HOURS
) -> Identification:
    """The ``mill-2013`` model: `identify` on `step_tests` of the nominal circuit.

    Returns
    -------
    Identification
        The identified ``mill-2013`` model and its fit.

    Examples
    --------
    >>> idn = identify_mill_2013()  # doctest: +SKIP
    >>> idn.model.output_names  # doctest: +SKIP
    ['PSE', 'JT', 'SLEV']
    """
    return identify(
        step_tests(amplitude=amplitude, hours=hours), measurement_delays=MEASUREMENT_DELAYS
    )


def mill_2013_file(idn: Identification) -> str:
    """The model file of the built-in ``mill-2013``: the identified model in gain / time
    constant / delay form, with its MPC tuning and how it was made.

    Returns
    -------
    str
        The TOML text of ``models/data/mill-2013.toml``.

    Examples
    --------
    >>> text = mill_2013_file(identify_mill_2013())  # doctest: +SKIP
    >>> 'name = "mill-2013"' in text  # doctest: +SKIP
    True
    """
    from mpmkit.models import model_to_toml

    m = idn.model
    forms = {f"{m.outputs[i].name}/{m.inputs[j].name}": "gain" for i, j, e in m.G if e is not None}
    meta = idn.record.meta
    head = (
        "# Made by `mpmkit identify --plant nonlinear-mill`: one step per MV of "
        f"{100 * meta['amplitude']:g} % for {meta['hours']:g} h\n"
        "# on the le Roux (2013) circuit at Survey 3. Regenerate with that command.\n"
    )
    return head + model_to_toml(m, mpc=dict(MILL_2013_MPC), forms=forms)
