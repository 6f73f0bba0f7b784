"""The grinding mill case study (paper eq. 2, §6, eq. 18): the model, the ``paper``
mismatch scenario, its dither, run lengths and step experiment (carried by the model,
`ProcessModel.experiment`), the realistic measurement noise and the eq. 18 uncertainty a
campaign draws from."""

from __future__ import annotations

from mpmkit.cases._registry import Case

__all__ = ["CASE", "DEFAULT_HOURS", "DITHER", "NOISE", "mill", "paper"]

#: Realistic measurement-noise σ per CV, model units (the paper case study's).
NOISE = {"PSE": 0.0005, "JT": 0.0005, "SLEV": 0.05}


def __getattr__(name: str) -> object:
    """``DITHER`` (the dither σ per CV, `mpmkit.models.MILL_DITHER`) and ``DEFAULT_HOURS``
    (the default run length per excitation in hours: `DEFAULT_SAMPLES` at 10 s), computed
    on first use so that finding the cases loads no simulation."""
    if name == "DITHER":
        from mpmkit.models import MILL_DITHER

        return MILL_DITHER
    if name == "DEFAULT_HOURS":
        from mpmkit.models import MILL_SAMPLE_TIME
        from mpmkit.simulation import DEFAULT_SAMPLES

        return {k: v * MILL_SAMPLE_TIME for k, v in DEFAULT_SAMPLES.items()}
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def mill():
    """The grinding mill circuit model of paper eq. 2 (`mpmkit.models.mill`).

    Returns
    -------
    ProcessModel
        Rows PSE, JT, SLEV; columns CFF, MFO, SFW; time in hours, sample time 10 s.

    Examples
    --------
    >>> mill().output_names
    ['PSE', 'JT', 'SLEV']
    """
    from mpmkit.models import mill as model

    return model()


def paper():
    """The paper's mismatch, eq. 18: rows PSE and JT of k and α changed, θ₁₁ × 1.27.

    Returns
    -------
    Scenario
        The ``paper`` scenario.

    Examples
    --------
    >>> len(paper().channels)
    6
    """
    from mpmkit.models import PAPER_DESCRIPTION, PAPER_MISMATCH
    from mpmkit.simulation import ChannelMismatch, Scenario

    channels = tuple(
        ChannelMismatch(out, inp, **mult) for (out, inp), mult in PAPER_MISMATCH.items()
    )
    return Scenario("paper", channels, PAPER_DESCRIPTION)


def _paper_if_it_fits(model) -> str | None:
    """``paper`` for a model with the mill's channels (a user's file of the mill)."""
    from mpmkit.models import PAPER_MISMATCH

    fits = all(o in model.output_names and i in model.input_names for o, i in PAPER_MISMATCH)
    return "paper" if fits else None


CASE = Case(
    name="mill",
    description="run-of-mine ore grinding mill circuit, paper eq. 2",
    models={"mill": mill},
    scenarios={"paper": paper},
    own_draw=("mill",),
    default_for=_paper_if_it_fits,
)
