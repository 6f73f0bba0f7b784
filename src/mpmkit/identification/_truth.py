"""The truth of a physical scenario: the circuit re-linearised where the MPC takes it.

After a physical change (harder ore, worn liners) the MPC holds its CVs at their
set-points with other MVs, so the plant the data show is the circuit linearised at that
new operating point. It is found as the MPC would leave it (the steady state with PSE, JT
and the sump volume at the model's operating point, the MVs free), step-tested there
exactly as the model was (`step_tests`, `identify` from the same starting values) and set
against the controller's model channel by channel: gain, time-constant and delay ratios,
and the Table 2 words they imply under the diagnosis's tolerances.

The nominal circuit's truth is the model itself (ratios 1 up to rounding), so on a null run
every `yes` is a false alarm; a drifting scenario's truth is taken at its end.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import optimize

from mpmkit.errors import SettingsError
from mpmkit.identification._identify import identify
from mpmkit.identification._mill import MEASUREMENT_DELAYS, mill_2013_template, step_tests
from mpmkit.models import ProcessModel
from mpmkit.plants import Mill2013, MillPlant, PhysicalScenario
from mpmkit.simulation import channel_truth

__all__ = ["LinearisedTruth", "linearised_truth", "operating_point"]


@dataclass(frozen=True)
class LinearisedTruth:
    """The circuit's steady state under the MPC after a scenario, its identified linear
    model there, and per channel the words and ratios against the controller's model.

    Examples
    --------
    >>> from mpmkit.models import mill_2013
    >>> from mpmkit.plants import load_physical
    >>> truth = linearised_truth(load_physical("harder-ore"), mill_2013())  # doctest: +SKIP
    >>> sorted(truth.channels)[0]  # doctest: +SKIP
    ('JT', 'CFF')
    """

    scenario: str
    inputs: dict[str, float]
    outputs: dict[str, float]
    plant: ProcessModel
    channels: dict[tuple[str, str], dict]

    def words(self) -> dict[tuple[str, str], dict]:
        """The truth as `score_verdicts` takes it (the words only)."""
        return {k: {p: v[p] for p in ("mismatch", "gain", "dynamics", "delay")} for k, v in
                self.channels.items()}  # fmt: skip

    def to_dict(self) -> dict:
        return {
            "scenario": self.scenario,
            "operating_point": {"inputs": self.inputs, "outputs": self.outputs},
            "channels": [{"output": o, "input": i, **v} for (o, i), v in self.channels.items()],
        }


def operating_point(circuit: Mill2013, targets: np.ndarray, plant: MillPlant | None = None):
    """(states, MVs CFF/MFO/SFW) of the circuit's steady state with (PSE, JT, SVOL) at
    ``targets``: where an MPC with integral action takes it. `SettingsError` if none.

    Returns
    -------
    tuple of ndarray
        The steady state's states and its MVs (CFF, MFO, SFW).

    Examples
    --------
    >>> import numpy as np
    >>> from mpmkit.plants import Mill2013
    >>> states, mvs = operating_point(Mill2013(), np.array([0.8, 0.34, 6.0]))  # doctest: +SKIP
    """
    plant = plant or MillPlant()

    def f(z):
        x, m = z[:8], z[8:]
        u = plant.full_inputs(m)
        o = circuit.outputs(x, u)
        return np.r_[circuit.rhs(x, u), o["PSE"] - targets[0], o["JT"] - targets[1],
                     o["SVOL"] - targets[2]]  # fmt: skip

    sol = optimize.root(
        f, np.r_[plant.state, plant.inputs], method="hybr", options={"xtol": 1e-12}
    )
    if not sol.success or np.max(np.abs(f(sol.x))) > 1e-7:
        raise SettingsError(
            f"no steady state of the changed circuit holds PSE, JT, SVOL at {targets}: "
            f"{sol.message.strip()}"
        )
    return sol.x[:8], sol.x[8:]


def linearised_truth(
    physical: PhysicalScenario, model: ProcessModel, tolerances=None
) -> LinearisedTruth:
    """The re-linearised truth of ``physical`` against the controller's ``model``.

    Returns
    -------
    LinearisedTruth
        The steady state, the identified plant model there and per channel the words
        and ratios against ``model``.

    Examples
    --------
    Step tests of the circuit at its new steady state (seconds):

    >>> from mpmkit.models import mill_2013
    >>> from mpmkit.plants import load_physical
    >>> truth = linearised_truth(load_physical("none"), mill_2013())  # doctest: +SKIP
    >>> truth.plant.name  # doctest: +SKIP
    'mill-2013'
    """
    from mpmkit.detection import Tolerances

    tolerances = tolerances or Tolerances()
    circuit = physical.final()
    nominal = MillPlant()  # the start of the search, and the circuit's input map
    state, mvs = operating_point(circuit, model.y_op, nominal)
    # a sum of elements of the controller's model is fitted as its shape (ρ, α_p, Δθ), so
    # the truth is in the ratios the diagnosis estimates; one element is fitted freely
    start = mill_2013_template()
    template = start.with_G(
        start.G.map(
            lambda i, j, e: (
                model.G[i, j] if model.G[i, j] is not None and len(model.G[i, j].parts) > 1 else e
            )
        )
    )
    rec = step_tests(circuit, template=template, state=state, inputs=mvs)
    plant = identify(rec, measurement_delays=MEASUREMENT_DELAYS).model
    out = circuit.outputs(state, nominal.full_inputs(mvs))
    bounds = {v.name: (v.low, v.high) for v in model.inputs}
    for name, value in zip(model.input_names, mvs, strict=True):
        lo, hi = bounds[name]
        if not lo <= value <= hi:
            raise SettingsError(
                f"scenario {physical.name}: holding the CVs needs {name} = {value:.4g}, "
                f"outside its limits [{lo:g}, {hi:g}]; the MPC cannot hold them"
            )
    return LinearisedTruth(
        scenario=physical.name,
        inputs=dict(zip(model.input_names, map(float, mvs), strict=True)),
        outputs={"PSE": out["PSE"], "JT": out["JT"], "SLEV": out["SVOL"], "P": out["P"]},
        plant=plant,
        channels=channel_truth(model, plant, tolerances),
    )
