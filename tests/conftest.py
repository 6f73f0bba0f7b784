"""Shared fixtures: the mill model and simulated runs reused across test modules."""

import pytest

import mpmkit


@pytest.fixture(scope="session", autouse=True)
def _tolerance_cache(tmp_path_factory):
    """The control-relevant tolerance tables of the run cached in a folder of its own, not
    in the user's ~/.cache (subprocesses inherit it)."""
    import os

    old = os.environ.get("MPMKIT_CACHE_DIR")
    os.environ["MPMKIT_CACHE_DIR"] = str(tmp_path_factory.mktemp("mpmkit-cache"))
    yield
    if old is None:
        os.environ.pop("MPMKIT_CACHE_DIR", None)
    else:
        os.environ["MPMKIT_CACHE_DIR"] = old


@pytest.fixture(scope="session")
def mill():
    return mpmkit.mill()


@pytest.fixture(scope="session")
def paper_step(mill):
    return mpmkit.simulate(mill, "paper", "step", seed=1)


@pytest.fixture(scope="session")
def none_step(mill):
    return mpmkit.simulate(mill, "none", "step", seed=1)


@pytest.fixture(scope="session")
def paper_dither(mill):
    """The acceptance check's run: paper scenario, default dither and length, seed 7."""
    return mpmkit.simulate(mill, "paper", "dither", seed=7)
