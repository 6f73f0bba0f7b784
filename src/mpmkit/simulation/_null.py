"""The closed-loop null of partial correlation: the model as its own plant in the record's loop.

In closed loop the measurement noise feeds back through the MPC into the MVs, and the
partialling of `mpmkit.detection.partial_correlation` turns it into correlations a matched
plant shows too. Runs of the model as its own plant, under the record's MPC tuning, with its
set-points and white noise of the record's σ, show what that feedback alone gives.
"""

from __future__ import annotations

from collections.abc import Mapping

from mpmkit.data import Record
from mpmkit.errors import DataError
from mpmkit.simulation._closed_loop import simulate
from mpmkit.simulation._scenario import Scenario
from mpmkit.simulation._signals import ExcitationSchedule

__all__ = ["closed_loop_null"]


def closed_loop_null(
    record: Record, sigma: Mapping[str, float], runs: int, seed: int = 0
) -> list[Record]:
    """Runs of a matched plant in the loop that made ``record``.

    Each run simulates the record's model as its own plant (scenario ``none``) under the
    record's MPC tuning (`Record.tuning`), following its set-points, for as many samples,
    with white measurement noise of standard deviation ``sigma``.

    Parameters
    ----------
    record : Record
        The recorded loop: its model, set-points and tuning are used.
    sigma : mapping of str to float
        Measurement-noise standard deviation per CV name, model units (CVs not named get
        none).
    runs : int
        Number of runs.
    seed : int
        Seed of the first run; run k uses ``seed + k``.

    Returns
    -------
    list of Record
        The ``runs`` simulated records.

    Raises
    ------
    DataError
        When the record has no set-points or no tuning.

    Examples
    --------
    >>> import mpmkit
    >>> rec = mpmkit.simulate(mpmkit.models.wood_berry(), "none", "step", hours=0.5)
    >>> null = closed_loop_null(rec, {"XD": 0.03}, runs=2)
    >>> len(null), null[1].meta["seed"], null[0].n_samples == rec.n_samples
    (2, 1, True)
    """
    model = record.model
    if record.r is None or record.tuning is None:
        raise DataError("a closed-loop null needs the record's set-points and its MPC's tuning")
    sched = ExcitationSchedule(
        record.r - model.y_op,
        tuple(model.output_names),
        model.sample_time,
        model.time_unit,
        "the record's set-points",
    )
    duration = record.n_samples * model.sample_time
    noise = dict(sigma)
    return [
        simulate(model, Scenario("none"), sched, duration, seed + k, noise, tuning=record.tuning)
        for k in range(runs)
    ]
