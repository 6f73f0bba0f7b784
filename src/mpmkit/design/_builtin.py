"""The shipped designed excitation of the mill case study."""

from __future__ import annotations

from importlib.resources import files

from mpmkit.simulation import ExcitationRecipe, load_excitation

__all__ = ["MILL_DESIGN_FILE", "mill_design"]

#: Written by ``mpmkit design --noise PSE=0.0005,JT=0.0005,SLEV=0.05 --hours 24 --out …``
#: (default budgets, plant hypothesis none, seed 0); `tests/test_design.py` checks it
#: stays within the budgets.
MILL_DESIGN_FILE = "mill-24h.toml"


def mill_design() -> ExcitationRecipe:
    """The designed set-point excitation for 24 h of the mill at realistic noise.

    Returns
    -------
    ExcitationRecipe
        The shipped recipe (``design/data/mill-24h.toml``), two signals per CV.

    Examples
    --------
    >>> recipe = mill_design()
    >>> recipe.name, sorted(recipe.signals)
    ('designed excitation', ['JT', 'PSE', 'SLEV'])
    """
    path = files("mpmkit.design").joinpath("data", MILL_DESIGN_FILE)
    recipe = load_excitation(str(path))
    assert isinstance(recipe, ExcitationRecipe)
    return recipe
