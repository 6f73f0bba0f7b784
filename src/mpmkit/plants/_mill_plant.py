"""The 2013 circuit as the plant the mill MPC drives: its MVs in, its CVs out, sampled.

The MPC's MVs are CFF (cyclone feed, m³/h), MFO (ore feed, t/h) and SFW (sump water,
m³/h); the mill inlet water is ratioed to the ore feed (MIW = 0.0712 m³/t × MFO, the
Survey 3 ratio) and the ball feed is held. Its CVs are PSE (fraction), JT (fraction) and
SLEV (the sump volume SVOL, m³). The PSE and JT analysers report one minute late (the
notes' measurement delays); SVOL is measured at once.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from mpmkit.errors import SettingsError
from mpmkit.plants._compiled import kernel
from mpmkit.plants._mill2013 import SURVEY3, Mill2013

__all__ = ["MILL_PLANT_INPUTS", "MILL_PLANT_OUTPUTS", "MIW_PER_MFO", "MillPlant"]

MILL_PLANT_INPUTS = ("CFF", "MFO", "SFW")
MILL_PLANT_OUTPUTS = ("PSE", "JT", "SLEV")
#: Mill inlet water per tonne of ore, m³/t (Survey 3: 4.64 / 65.2).
MIW_PER_MFO = SURVEY3["inputs"]["MIW"] / SURVEY3["inputs"]["MFS"]
_CV = np.arange(len(MILL_PLANT_OUTPUTS))


@dataclass
class MillPlant:
    """The circuit sampled every ``sample_time`` hours (default 10 s) with its inputs held.

    Parameters
    ----------
    circuit : Mill2013
        The ODE (with its ore hardness, rock fraction and liner wear).
    sample_time : float
        Control interval, h.
    delays : dict
        Measurement delay per CV, h (default: PSE and JT 1 min).
    ball_feed : float
        MFB, t/h, held.
    state : array, optional
        Initial state (default: the Survey 3 steady state with the sump at 5.99 m³).
    inputs : array, optional
        The inputs (CFF, MFO, SFW) at the initial state, which fill the measurement delay
        lines (default: those of the Survey 3 steady state, CFF 370.12 m³/h).

    Examples
    --------
    >>> MILL_PLANT_INPUTS, MILL_PLANT_OUTPUTS
    (('CFF', 'MFO', 'SFW'), ('PSE', 'JT', 'SLEV'))
    >>> plant = MillPlant()  # doctest: +SKIP
    >>> plant.inputs.round(2)  # doctest: +SKIP
    array([370.12,  65.2 , 140.5 ])
    """

    circuit: Mill2013 = field(default_factory=Mill2013)
    sample_time: float = 10.0 / 3600.0
    delays: dict[str, float] = field(default_factory=lambda: {"PSE": 1 / 60, "JT": 1 / 60})
    ball_feed: float = SURVEY3["inputs"]["MFB"]
    state: np.ndarray | None = None
    inputs: np.ndarray | None = None

    def __post_init__(self) -> None:
        if not (math.isfinite(self.sample_time) and 0 < self.sample_time <= 2 / 60):
            raise SettingsError(
                f"sample_time={self.sample_time!r} h must be in (0, 2 min]: beyond, the "
                "explicit integration is no longer safely stable",
                parameter="sample_time",
            )
        for cv, d in self.delays.items():
            if cv not in MILL_PLANT_OUTPUTS or not (math.isfinite(d) and d >= 0):
                raise SettingsError(f"delay {cv}={d!r}: a CV of {MILL_PLANT_OUTPUTS}, >= 0 h")
        if self.state is None:
            inputs = {k: v for k, v in SURVEY3["inputs"].items() if k != "CFF"}
            ss = self.circuit.steady_state(inputs, svol=SURVEY3["svol"])
            self.state = ss.states
            if self.inputs is None:
                self.inputs = np.array([ss.inputs["CFF"], ss.inputs["MFS"], ss.inputs["SFW"]])
        if self.inputs is None:
            raise SettingsError("a MillPlant given a state needs its inputs (CFF, MFO, SFW)")
        self.state = np.array(self.state, dtype=float)
        self.inputs = np.array(self.inputs, dtype=float)
        self._p = self.circuit.vector
        # the compiled functions looked up once: `step` runs every sample
        self._rk4, self._measure = kernel().rk4, kernel().measure
        y0 = self.true_outputs(self.inputs)
        # one ring buffer per CV: the value measured now was true `lag` samples ago
        self._lag = np.array(
            [round(self.delays.get(cv, 0.0) / self.sample_time) for cv in MILL_PLANT_OUTPUTS]
        )
        self._ring = np.tile(y0, (int(self._lag.max()) + 1, 1))
        self._k = 0

    def full_inputs(self, u: np.ndarray) -> np.ndarray:
        """The circuit's inputs (MIW, MFS, MFB, SFW, CFF) for the MPC's MVs (CFF, MFO, SFW):
        MIW ratioed to the ore feed, the ball feed held."""
        return np.array([MIW_PER_MFO * u[1], u[1], self.ball_feed, u[2], u[0]])

    def true_outputs(self, u: np.ndarray) -> np.ndarray:
        """PSE, JT, SLEV now, without the measurement delays."""
        m = self._measure(self.state, self.full_inputs(np.asarray(u, dtype=float)), self._p)
        return np.array(m[:3])

    def set_parameters(self, vector: np.ndarray) -> None:
        """Change the circuit's parameters from now on (`Mill2013Parameters.vector` order):
        the ore, the feed size or the liners as a scenario moves them."""
        self._p = np.asarray(vector, dtype=float)

    def step(self, u: np.ndarray) -> np.ndarray:
        """Hold ``u`` (CFF, MFO, SFW) for one sample; return the measured CVs at its end."""
        u = np.asarray(u, dtype=float)
        if u.shape != (3,) or not np.all(np.isfinite(u)) or np.any(u < 0):
            raise SettingsError(f"mill plant inputs {u!r} must be 3 finite values >= 0")
        full = self.full_inputs(u)
        self.state = self._rk4(self.state, full, self._p, self.sample_time, 2)
        ring, n = self._ring, self._ring.shape[0]
        self._k += 1
        ring[self._k % n] = self._measure(self.state, full, self._p)[:3]
        return ring[(self._k - self._lag) % n, _CV]

    def run(self, U: np.ndarray) -> np.ndarray:
        """Measured CVs (n, 3) for an input sequence U (n, 3), one sample each."""
        return np.array([self.step(u) for u in np.asarray(U, dtype=float)])
