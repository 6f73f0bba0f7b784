"""The compiled kernel's parameter order, and the kernel itself loaded on first use.

`mpmkit.plants._kernel` imports numba and compiles (or loads from its cache) the circuit's
equations, which costs seconds; only a run on the nonlinear plant needs it, so the plant's
modules reach it through `kernel` rather than at import.
"""

from __future__ import annotations

from types import ModuleType

__all__ = ["PARAMETER_NAMES", "kernel"]

#: The parameters' order in the array the kernel takes (`Mill2013Parameters` fields).
PARAMETER_NAMES = (
    "D_S", "D_B", "fines_fraction", "rock_fraction", "v_mill", "v_Pmax", "P_max", "d_Pv",
    "d_Ps", "chi_P", "phi_Pmax", "e_sv", "V_V", "phi_r", "hardness", "a_phif", "phi_b",
    "speed", "a_P", "a_su", "C1", "C2", "C3", "C4", "e_c", "svol_max", "power_factor",
)  # fmt: skip


def kernel() -> ModuleType:
    """The compiled kernel module (`mpmkit.plants._kernel`), imported on first call.

    Returns
    -------
    module
        ``flows``, ``measure``, ``rhs`` and ``rk4`` of le Roux et al. (2013), eqs. 1–26.
    """
    from mpmkit.plants import _kernel

    return _kernel
