"""An excitation designed or given, beside the paper dither (`design_against_paper`), and
the shipped designed excitation of the mill case study."""

from __future__ import annotations

from dataclasses import dataclass
from importlib.resources import files
from pathlib import Path

from mpmkit.design._predict import ClosedLoopInformation, Prediction, paper_dither
from mpmkit.design._search import design_excitation
from mpmkit.errors import SettingsError
from mpmkit.simulation import ExcitationRecipe, load_excitation

__all__ = [
    "MILL_DESIGN_FILE",
    "DesignFiles",
    "DesignOutcome",
    "design_against_paper",
    "mill_design",
    "quiet_cvs_note",
    "write_design",
]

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


@dataclass(frozen=True)
class DesignOutcome:
    """An excitation beside the paper dither: the recipe (designed or given), both
    predictions, the bands the design could not reach, and notes for the user.

    Examples
    --------
    >>> DesignOutcome(None, None, None).notes
    ()
    """

    recipe: ExcitationRecipe | None
    paper: Prediction | None
    other: Prediction | None
    unreachable: object = None
    notes: tuple[str, ...] = ()

    def as_text(self, model, recipe: bool = True) -> str:
        """Both predictions side by side (`comparison_text`) and, with ``recipe``, the
        recipe's TOML after a blank line.

        Returns
        -------
        str
            The text, ending with a newline.

        Examples
        --------
        >>> DesignOutcome.as_text.__name__  # a prediction takes a closed loop
        'as_text'
        """
        from mpmkit.design._text import comparison_text

        text = comparison_text(model, self.paper, self.other, self.unreachable) + "\n"
        return text + ("\n" + self.recipe.to_toml() if recipe else "")


def quiet_cvs_note(model, noise: dict[str, float]) -> list[str]:
    """A warning naming the CVs without a noise σ (their rows are left out of a prediction).

    Returns
    -------
    list of str
        One line, or none when every CV has its σ.

    Examples
    --------
    >>> from types import SimpleNamespace as NS
    >>> quiet_cvs_note(NS(outputs=[NS(name="Y")]), {"Y": 0.1})
    []
    """
    quiet = [v.name for v in model.outputs if not noise.get(v.name)]
    if not quiet:
        return []
    return [
        f"no --noise σ for {', '.join(quiet)}: a noise-free CV would decide its rows "
        "at once, so they are left out of the prediction; give their σ"
    ]


def design_against_paper(
    cli: ClosedLoopInformation,
    hours: float,
    excitation: str | None = None,
    *,
    cv_budget: float = 1.0,
    move_budget: float = 1.0,
    exclude: tuple = (),
    progress=None,
) -> DesignOutcome:
    """Predict the paper dither and either the excitation file given or one designed within
    the budgets (`design_excitation`), for ``hours`` of the closed loop ``cli``.

    Returns
    -------
    DesignOutcome
        Both predictions, the recipe, and a note when the design decides fewer verdicts
        than the paper dither.

    Examples
    --------
    >>> design_against_paper.__name__  # a closed loop to design on takes seconds
    'design_against_paper'
    """
    paper = cli.predict(paper_dither(cli.model, cli.noise), hours)
    if excitation:
        recipe = load_excitation(excitation)
        if not isinstance(recipe, ExcitationRecipe):
            raise SettingsError(
                f"--excitation {excitation!r}: a prediction needs a .toml recipe (the "
                "schedule's realisation is one draw of it)"
            )
        return DesignOutcome(recipe, paper, cli.predict(recipe, hours))
    d = design_excitation(
        cli, hours, cv_budget=cv_budget, move_budget=move_budget, exclude=exclude,
        progress=progress,
    )  # fmt: skip
    notes = ()
    if d.prediction.decidable < paper.decidable:
        notes = (
            f"the designed excitation decides fewer verdicts ({d.prediction.decidable}) "
            f"than the baseline dither ({paper.decidable}) in {hours:g} h: "
            "within these budgets the baseline is the better test; widen "
            "--cv-budget/--move-budget or test longer",
        )
    return DesignOutcome(d.recipe, paper, d.prediction, d.unreachable, notes)


@dataclass(frozen=True)
class DesignFiles:
    """Where `write_design` writes: the recipe (``.toml``), its realised set-point offsets
    (``.csv``), both predictions as JSON (``"-"``: standard output) and the figure; None
    for those not asked; ``force`` overwrites.

    Examples
    --------
    >>> DesignFiles(out="x.toml").schedule is None
    True
    """

    out: str | None = None
    schedule: str | None = None
    json: str | None = None
    plot: str | None = None
    force: bool = False


def write_design(
    outcome: DesignOutcome, model, files: DesignFiles, n: int, seed: int, say=print
) -> None:
    """Write what ``files`` asks of a design: the recipe, its schedule of ``n`` samples
    drawn with ``seed``, the predictions and the figure, saying each with ``say``.

    Returns
    -------
    None

    Examples
    --------
    >>> write_design(DesignOutcome(None, None, None), None, DesignFiles(), 10, 0)
    """
    import json
    import sys

    from mpmkit.files import write_atomic, write_text_atomic

    if files.out:
        write_text_atomic(files.out, outcome.recipe.to_toml(), force=files.force)
        say(f"recipe: {files.out}")
    if files.schedule:
        schedule = outcome.recipe.schedule(model, n, seed)
        schedule.write_csv(files.schedule, force=files.force)
        say(f"set-point offsets: {files.schedule}")
    if files.json:
        doc = {"paper_dither": outcome.paper.to_dict(), "excitation": outcome.other.to_dict()}
        text = json.dumps(doc, indent=2, default=float)
        if files.json == "-":
            sys.stdout.write(text + "\n")
        else:
            write_text_atomic(files.json, text, files.force)
            say(f"predictions: {files.json}")
    if files.plot:
        from mpmkit.design._plots import plot_prediction

        fig = plot_prediction(model, outcome.paper, outcome.other)
        fmt = Path(files.plot).suffix.lstrip(".").lower()
        write_atomic(files.plot, lambda tmp: fig.savefig(tmp, dpi=110, format=fmt), files.force)
        say(f"figure: {files.plot}")
