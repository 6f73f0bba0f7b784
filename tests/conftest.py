"""Shared fixtures: the mill model and simulated runs reused across test modules."""

import pytest

import mpmkit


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
