"""The compiled kernel's parameter order, without compiling it (`mpmkit.plants._compiled`
loads the kernel on first use)."""

from __future__ import annotations

__all__ = ["PARAMETER_NAMES"]

#: The parameters' order in the array the kernel takes (`Mill2013Parameters` fields).
PARAMETER_NAMES = (
    "D_S", "D_B", "fines_fraction", "rock_fraction", "v_mill", "v_Pmax", "P_max", "d_Pv",
    "d_Ps", "chi_P", "phi_Pmax", "e_sv", "V_V", "phi_r", "hardness", "a_phif", "phi_b",
    "speed", "a_P", "a_su", "C1", "C2", "C3", "C4", "e_c", "svol_max", "power_factor",
)  # fmt: skip
