"""Lazy attributes of a package (PEP 562): a name is imported from its module on first use.

``import mpmkit`` then costs almost nothing, and ``mpmkit --help`` loads neither SciPy's
signal and statistics modules, pandas, numba, Dask, CVXPY nor Matplotlib: each is imported
by the module that uses it, when a command first reaches that module.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping


def attach(
    package: str, names: Mapping[str, tuple[str, ...]], subpackages: tuple[str, ...] = ()
) -> tuple[Callable[[str], object], Callable[[], list[str]], list[str]]:
    """The ``__getattr__``, ``__dir__`` and ``__all__`` of a package whose public names are
    imported on first use.

    Parameters
    ----------
    package : str
        The package's ``__name__``.
    names : mapping of str to tuple of str
        Module, relative to ``package`` (``"._pmr"``) or absolute, → the public names it
        defines.
    subpackages : tuple of str
        Sub-packages reachable as attributes (``mpmkit.detection``) without an import.

    Returns
    -------
    tuple
        ``(__getattr__, __dir__, __all__)`` to assign in the package's ``__init__``.

    Examples
    --------
    >>> getattr_, dir_, all_ = attach("json", {".decoder": ("JSONDecodeError",)})
    >>> getattr_("JSONDecodeError").__name__
    'JSONDecodeError'
    """
    where = {name: module for module, group in names.items() for name in group}
    public = sorted(where)

    def __getattr__(name: str) -> object:
        if name in subpackages:
            return importlib.import_module(f"{package}.{name}")
        module = where.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(module, package), name)
        setattr(importlib.import_module(package), name, value)  # found directly next time
        return value

    def __dir__() -> list[str]:
        here = vars(importlib.import_module(package))  # __file__, __path__, loaded modules
        return sorted({*here, *public, *subpackages})

    return __getattr__, __dir__, public
