"""The le Roux et al. (2013) grinding circuit as an ODE: states, flows, outputs, steady state.

Time in hours, volumes in m³, power in kW, solids in m³ of ore (tonnes / D_S).

States (8): mill water X_mw, solids X_ms, fines X_mf, rocks X_mr, balls X_mb; sump water
X_sw, solids X_ss, fines X_sf. Inputs: mill inlet water MIW (m³/h), ore feed MFS (t/h), ball
feed MFB (t/h), sump water SFW (m³/h), cyclone feed CFF (m³/h). Speed α_speed, ore
hardness φ_f (kWh/t of fines), feed rock fraction α_r and a liner-wear factor on the power
that breaks ore are parameters of the circuit (constant, or changed by the caller).

Mill (le Roux 2013, eqs. 1–15). Rheology φ = √max(0, 1 − (1/ε_sv − 1) X_ms/X_mw); fill
J_T = LOAD/v_mill with LOAD = X_mw + X_ms + X_mr + X_mb; power
P = P_max α_speed^α_P (1 − δ_Pv Z_x² − 2 χ_P δ_Pv δ_Ps Z_x Z_r − δ_Ps Z_r²) with
Z_x = LOAD/(v_Pmax v_mill) − 1, Z_r = φ/φ_Pmax − 1; rock consumption
RC = P φ X_mr / (D_S φ_r (X_mr + X_ms)), ball consumption
BC = P φ X_mb / (φ_b (D_S (X_mr + X_ms) + D_B X_mb)), fines production
FP = P / (D_S φ_f (1 + α_φf (J_T − v_Pmax))); discharge Q = V_V φ X_mw/(X_mw + X_ms) of
each of water, solids and fines. Sump: perfectly mixed, outflow CFF split by composition.
Cyclone (eqs. 20–26): coarse underflow V_ccu, underflow fraction F_u, split k, and the
particle size estimate PSE = (V_sfo − V_cfu)/(V_sso − V_csu), a fraction.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from functools import cached_property

import numpy as np
from scipy import optimize

from mpmkit.errors import ModelError, SettingsError
from mpmkit.plants._compiled import kernel
from mpmkit.plants._layout import PARAMETER_NAMES

__all__ = [
    "MILL2013_INPUTS",
    "MILL2013_STATES",
    "SURVEY3",
    "Mill2013",
    "Mill2013Parameters",
    "SteadyState",
]

MILL2013_STATES = ("X_mw", "X_ms", "X_mf", "X_mr", "X_mb", "X_sw", "X_ss", "X_sf")
MILL2013_INPUTS = ("MIW", "MFS", "MFB", "SFW", "CFF")

#: Survey 3 of le Roux et al. (2013): inputs (MIW m³/h, MFS t/h, MFB t/h, SFW m³/h,
#: CFF m³/h) and the surveyed states (m³).
SURVEY3 = {
    "inputs": {"MIW": 4.64, "MFS": 65.2, "MFB": 5.69, "SFW": 140.5, "CFF": 374.0},
    "states": (4.85, 4.90, 1.09, 1.82, 8.51, 4.11, 1.88, 0.42),
    "svol": 5.99,
}


@dataclass(frozen=True)
class Mill2013Parameters:
    """Parameters of the 2013 circuit (le Roux et al. 2013, Table 2), with the notes' names.

    ``power_factor`` scales the power that breaks ore (rocks, balls, fines): liner wear
    lowers it; 1 is a new liner. ``hardness`` is φ_f and ``rock_fraction`` α_r.

    Examples
    --------
    >>> p = Mill2013Parameters()
    >>> p.hardness, p.rock_fraction, p.power_factor
    (29.6, 0.465, 1.0)
    """

    D_S: float = 3.2  # ore density, t/m³
    D_B: float = 7.85  # ball density, t/m³
    fines_fraction: float = 0.055  # α_f, fines in the feed
    rock_fraction: float = 0.465  # α_r, rocks in the feed
    v_mill: float = 59.12  # mill volume, m³
    v_Pmax: float = 0.34  # fill fraction at maximum power
    P_max: float = 1662.0  # kW
    d_Pv: float = 0.5
    d_Ps: float = 0.5
    chi_P: float = 0.0
    phi_Pmax: float = 0.57  # rheology at maximum power
    e_sv: float = 0.6  # maximum solids fraction of the slurry
    V_V: float = 84.0  # discharge rate, 1/h
    phi_r: float = 6.03  # rock abrasion, kWh/t
    hardness: float = 29.6  # φ_f, power per tonne of fines produced, kWh/t
    a_phif: float = 0.01  # fines production's sensitivity to the fill
    phi_b: float = 90.0  # steel abrasion, kWh/t
    speed: float = 0.712  # α_speed, fraction of critical
    a_P: float = 1.0
    a_su: float = 0.87
    C1: float = 0.6
    C2: float = 0.7
    C3: float = 4.0
    C4: float = 4.0
    e_c: float = 129.0  # m³/h
    svol_max: float = 2 * 5.99  # sump volume, m³
    power_factor: float = 1.0  # liner wear: share of the power that breaks ore

    def __post_init__(self) -> None:
        for name, value in self.__dict__.items():
            if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0):
                raise ModelError(f"mill 2013 parameter {name}={value!r} must be finite, >= 0")
        if not 0 < self.rock_fraction < 1 or not 0 < self.fines_fraction < 1:
            raise ModelError("rock_fraction and fines_fraction must lie in (0, 1)")

    def vector(self) -> np.ndarray:
        """The parameters in the compiled kernel's order (`_layout.PARAMETER_NAMES`)."""
        return np.array([getattr(self, n) for n in PARAMETER_NAMES], dtype=float)


def _arr(v, n: int) -> np.ndarray:
    a = np.asarray(v, dtype=float)
    if a.shape != (n,):
        raise SettingsError(f"expected {n} values, got shape {a.shape}")
    return a


@dataclass(frozen=True)
class SteadyState:
    """A steady state: states (m³), inputs and the outputs of `Mill2013.outputs`.

    Examples
    --------
    >>> import numpy as np
    >>> s = SteadyState(np.zeros(8), {"CFF": 370.12, "MFO": 65.2, "SFW": 140.5})
    >>> s.inputs["MFO"], s.outputs
    (65.2, {})
    """

    states: np.ndarray
    inputs: dict[str, float]
    outputs: dict[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class Mill2013:
    """The circuit: ``rhs(x, u)`` is dx/dt (m³/h) for states ``x`` and inputs ``u``
    (`MILL2013_INPUTS` order), ``outputs(x, u)`` the measured quantities.

    Examples
    --------
    >>> harder = Mill2013().with_params(hardness=34.04)
    >>> harder.params.hardness, Mill2013().params.hardness
    (34.04, 29.6)
    """

    params: Mill2013Parameters = field(default_factory=Mill2013Parameters)

    def with_params(self, **changes: float) -> Mill2013:
        """The circuit with some parameters changed (a harder ore, worn liners)."""
        return replace(self, params=replace(self.params, **changes))

    @cached_property
    def vector(self) -> np.ndarray:
        """The parameters as the compiled kernel takes them (`Mill2013Parameters.vector`)."""
        return self.params.vector()

    def rhs(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """dx/dt, m³/h (mass balances of the mill and the sump, eqs. 1–5 and 16–18)."""
        return kernel().rhs(_arr(x, 8), _arr(u, 5), self.vector)

    def rk4(self, x: np.ndarray, u: np.ndarray, h: float, substeps: int = 2) -> np.ndarray:
        """The state after ``h`` hours with ``u`` held (zero-order hold), by ``substeps``
        classical Runge–Kutta steps.

        Why an explicit method: at Survey 3 the Jacobian's eigenvalues run from about 0
        (the sump, an integrator with CFF held) to −77 1/h (mill discharge and sump
        mixing), so at the 10-s control interval |λ|·h ≤ 0.21, far inside RK4's
        stability limit of about 2.8; the circuit is stiff only for steps over ~2 min."""
        return kernel().rk4(_arr(x, 8), _arr(u, 5), self.vector, float(h), substeps)

    def outputs(self, x: np.ndarray, u: np.ndarray) -> dict[str, float]:
        """PSE (fraction of fines in the cyclone overflow's solids), JT (fill fraction),
        SVOL (sump volume, m³), P (mill power, kW) and CFD (cyclone feed density, t/m³)."""
        m = kernel().measure(_arr(x, 8), _arr(u, 5), self.vector)
        return dict(zip(("PSE", "JT", "SVOL", "P", "CFD"), map(float, m), strict=True))

    def steady_state(
        self, inputs: dict[str, float], svol: float | None = None, start=None
    ) -> SteadyState:
        """The steady state at ``inputs``; with ``svol`` the sump volume is held there and
        CFF is solved for (the sump integrates any imbalance, so it needs a level loop).

        Raises `SettingsError` naming the inputs when no steady state is found."""
        names = [n for n in MILL2013_INPUTS if n not in inputs]
        if names and (svol is None or names != ["CFF"]):
            raise SettingsError(f"steady_state needs the inputs {', '.join(names)}")
        x0 = np.asarray(SURVEY3["states"] if start is None else start, dtype=float)
        u = np.array([inputs.get(n, SURVEY3["inputs"][n]) for n in MILL2013_INPUTS])

        if svol is None:

            def f(z):
                return self.rhs(z, u)

            z0 = x0
        else:

            def f(z):
                return np.r_[self.rhs(z[:8], np.r_[u[:4], z[8]]), z[5] + z[6] - svol]

            z0 = np.r_[x0, u[4]]
        for method in ("hybr", "lm"):  # Powell's hybrid first; Levenberg–Marquardt if stuck
            sol = optimize.root(f, z0, method=method, options={"xtol": 1e-12})
            if sol.success and np.max(np.abs(f(sol.x))) <= 1e-6:
                break
        if not sol.success or np.max(np.abs(f(sol.x))) > 1e-6:
            raise SettingsError(
                f"no steady state of the 2013 mill found at {inputs} ({sol.message.strip()}); "
                "at a fixed ore feed a harder ore or worn liners can overload the mill (the "
                "fill rises past maximum power): lower MFS, or hold the fill with a loop"
            )
        x = sol.x[:8]
        if svol is not None:
            u = np.r_[u[:4], sol.x[8]]
        ins = dict(zip(MILL2013_INPUTS, map(float, u), strict=True))
        return SteadyState(states=x, inputs=ins, outputs=self.outputs(x, u))
