"""The compiled kernel, loaded on first use.

`mpmkit.plants._kernel` imports numba and compiles (or loads from its cache) the circuit's
equations, which costs seconds; only a run on the nonlinear plant needs it, so the plant's
modules reach it through `kernel` rather than at import.
"""

from __future__ import annotations

from types import ModuleType

__all__ = ["kernel"]


def kernel() -> ModuleType:
    """The compiled kernel module (`mpmkit.plants._kernel`), imported on first call.

    Returns
    -------
    module
        ``flows``, ``measure``, ``rhs`` and ``rk4`` of le Roux et al. (2013), eqs. 1–26.
    """
    from mpmkit.plants import _kernel

    return _kernel
