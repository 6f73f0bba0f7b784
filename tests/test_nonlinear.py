"""The MPC on the nonlinear mill, identification from step tests, re-linearised truth.

Truths that do not come from the code under test: a linear plant's known elements (which
identification must recover from its step tests), the fused linear loop (which the external
loop must equal step by step on a linear plant), the MV limits (which the closed loop on
the ODE must respect), and physics (harder ore needs less feed to hold the fill).
"""

import re
import tomllib

import numpy as np
import pytest

from mpmkit.control import MPC, MPCTuning
from mpmkit.data import Record
from mpmkit.detection import Summary
from mpmkit.errors import DataError, ScenarioError, SettingsError
from mpmkit.identification import (
    identify,
    identify_mill_2013,
    linearised_truth,
    mill_2013_file,
)
from mpmkit.models import (
    MILL_2013_FILE,
    Element,
    TransferMatrix,
    mill,
    mill_2013,
    wood_berry,
)
from mpmkit.plants import load_physical
from mpmkit.simulation import simulate


def _linear_step_tests(true: TransferMatrix, gain: float = 1.3, pole: float = 0.7) -> Record:
    """Noise-free step tests of the linear plant ``true``, one MV a segment, recorded
    against a template whose elements are ``true``'s scaled by ``gain`` and ``pole``."""
    model = mill()
    start = model.with_G(
        TransferMatrix(
            [
                [true[i, j] and true[i, j].scaled(gain=gain, pole=pole) for j in range(3)]
                for i in range(3)
            ]
        )
    )
    plant = model.with_G(true).G.realize(model.sample_time)
    n, lead = 1080, 30
    U, Y = [], []
    for j in range(3):
        du = np.zeros((n, 3))
        du[lead:, j] = 0.01 * model.inputs[j].range
        U.append(du + model.u_op)
        Y.append(plant.simulate(du) + model.y_op)
    return Record(
        time=np.arange(3 * n) * model.sample_time,
        u=np.vstack(U),
        y=np.vstack(Y),
        r=None,
        model=start,
        segments=(0, n, 2 * n),
    )


#: Relative tolerance of an identified parameter of the mill's noise-free step tests.
#: `identify` fits with least_squares ftol = 0.004/n (src/mpmkit/detection/timedomain/,
#: `_refine`): it stops with the cost within about 0.002 σ² of its optimum, a parameter
#: within about 0.06 of its standard error; the best-determined mill parameters have
#: standard errors of 0.4 % (their 95 % intervals are ±0.8 %), so 3e-4: 1e-3 with margin.
#: A 5 % mismatch, the smallest the diagnosis's tolerances call, is 50 times this.
IDENTIFIED_REL = 1e-3
#: Absolute tolerance of an identified delay, h: a thousandth of the 10-s sample (a delay
#: can be 0, where a relative tolerance holds nothing).
IDENTIFIED_DELAY_ABS = 1e-3 * 10 / 3600
#: The model file's keys that `identify` fits; every other number (operating points from
#: the circuit's steady state, a root at xtol 1e-12 in src/mpmkit/plants/_mill2013.py;
#: limits, sample time and tuning, constants) is held to round-off, 1e-9.
_FITTED = {"gain", "time_constant", "k", "alpha"}
_DELAYS = {"delay", "theta"}


def _assert_same_toml(got, want, where: str = "") -> None:
    """Parsed TOML ``got`` is ``want``: the same keys, strings, booleans and integers;
    fitted floats within `IDENTIFIED_REL` (delays also `IDENTIFIED_DELAY_ABS`), the
    others within 1e-9."""
    assert type(got) is type(want), where
    if isinstance(want, dict):
        assert list(got) == list(want), where
        for k in want:
            _assert_same_toml(got[k], want[k], f"{where}.{k}")
    elif isinstance(want, list):
        assert len(got) == len(want), where
        for n, (a, b) in enumerate(zip(got, want, strict=True)):
            _assert_same_toml(a, b, f"{where}[{n}]")
    elif isinstance(want, float):
        key = where.rsplit(".", 1)[-1]
        if key in _DELAYS:
            tol = pytest.approx(want, rel=IDENTIFIED_REL, abs=IDENTIFIED_DELAY_ABS)
        elif key in _FITTED:
            tol = pytest.approx(want, rel=IDENTIFIED_REL, abs=0.0)
        else:
            tol = pytest.approx(want, rel=1e-9, abs=0.0)
        assert got == tol, where
    else:
        assert got == want, where


def _comment_lines(text: str) -> list[str]:
    """The file's whole-line comments (its header and section notes: no numbers in them)."""
    return [line for line in text.splitlines() if line.lstrip().startswith("#")]


def _assert_is_shipped_mill_2013(text: str) -> None:
    """``text`` is the shipped mill-2013 model file up to the identification's precision."""
    shipped = MILL_2013_FILE.read_text(encoding="utf-8")
    assert _comment_lines(text) == _comment_lines(shipped)
    _assert_same_toml(tomllib.loads(text), tomllib.loads(shipped))


def _assert_elements(got_G: TransferMatrix, true: TransferMatrix) -> None:
    # noise-free step tests of a linear plant in the fitted form: the fit is exact up to
    # the optimiser's stopping rule (xtol 1e-10 on η, the cost to ~0.002 σ² of a residual
    # that is round-off): 1e-4 holds it with orders of margin and still fails a 0.01 %
    # error; θ to 1e-4 h (0.04 of a 10-s sample), α abs 1e-9 for the integrator (α = 0)
    for i, j, e in true:
        got = got_G[i, j]
        if e is None:
            assert got is None
            continue
        assert got.k == pytest.approx(e.k, rel=1e-4), (i, j)
        assert got.alpha == pytest.approx(e.alpha, rel=1e-4, abs=1e-9), (i, j)
        assert got.theta == pytest.approx(e.theta, abs=1e-4), (i, j)


#: A known first-order-plus-delay / integrator plant (the mill's shape and magnitudes).
_TRUE = TransferMatrix(
    [
        [Element.fotd(-0.002, 0.4, 0.05), Element.fotd(-0.0036, 0.5, 0.02), None],
        [None, Element.fotd(0.0037, 0.6, 1 / 60), Element.fotd(-0.0022, 0.5)],
        [Element.fotd(-1.5, 3.4), Element.integrator(0.7, 0.1), Element.fotd(4.0, 5.7)],
    ]
)


def test_identify_recovers_a_linear_plants_elements_from_its_step_tests():
    idn = identify(_linear_step_tests(_TRUE))
    _assert_elements(idn.model.G, _TRUE)
    # an exact fit: R² 1 up to round-off and the stopping rule (a wrong form gives < 0.999)
    assert all(r["r_squared"] > 0.999999 for r in idn.rows)
    # its summary is the table type of every result: a row per channel, a note per CV row
    table = idn.summary()
    assert isinstance(table, Summary)
    assert [r[0] for r in table.rows] == [f"{c.output}/{c.input}" for c in idn.channels]
    assert [n.split(":")[0] for n in table.notes] == [f"row {r['output']}" for r in idn.rows]


def test_a_known_measurement_delay_is_taken_out_of_the_fit_and_added_back():
    # the JT analyser adds 1 min (6 samples of 10 s) to both JT elements
    d = 1 / 60

    def later(i: int, j: int) -> Element | None:
        e = _TRUE[i, j]
        return e if e is None or i != 1 else Element(e.k, e.alpha, e.theta + d)

    true = TransferMatrix([[later(i, j) for j in range(3)] for i in range(3)])
    rec = _linear_step_tests(true)
    idn = identify(rec, measurement_delays={"JT": d})
    _assert_elements(idn.model.G, true)
    jt = [c for c in idn.channels if c.output == "JT"]
    # the interval's floor is the known delay, added back as d: round-off of one addition
    assert all(c.theta_interval[0] >= d - 1e-12 for c in jt)
    with pytest.raises(DataError, match="'XX': not a CV"):
        identify(rec, measurement_delays={"XX": d})
    with pytest.raises(DataError, match="whole number of samples"):
        identify(rec, measurement_delays={"JT": d / 4})


def test_a_known_delay_is_kept_where_a_first_order_fit_would_trade_it_for_lag():
    # truth: JT answers every MV after the analyser's 1 min with a fast part (30 %, 36 s)
    # and a slow one (70 %, 0.5 h); a first-order fit alone starts earlier to catch the
    # fast rise (θ below 1 min). With the delay known, every JT θ is at least the 1 min.
    d = 1 / 60
    rec = _linear_step_tests(_TRUE)
    model = rec.model
    ts = model.sample_time
    du = rec.u - model.u_op
    jt = model.output_index("JT")
    y = np.zeros(rec.n_samples)
    for s in rec.segment_slices():
        for j, K in ((1, 0.0037), (2, -0.0022)):
            for share, tau in ((0.3, 0.01), (0.7, 0.5)):
                e = Element.fotd(share * K, tau, d).discretize(ts)
                y[s] += e.filter(du[s, j] - du[s][0, j])
    Y = rec.y.copy()
    Y[:, jt] = y + model.y_op[jt]
    second = Record(time=rec.time, u=rec.u, y=Y, r=None, model=model, segments=rec.segments)
    free = identify(second)
    known = identify(second, measurement_delays={"JT": d})
    thetas = lambda idn: [c.element.theta for c in idn.channels if c.output == "JT"]  # noqa: E731
    # the case discriminates: alone, the fit trades (by far more than 1e-6 h, 0.0004 of a
    # sample); with the delay known it is added to a fitted Δθ >= 0 (round-off of one sum)
    assert min(thetas(free)) < d - 1e-6
    assert min(thetas(known)) >= d - 1e-12


def test_the_external_loop_equals_the_fused_loop_on_a_linear_plant():
    # truth: the fused loop (itself checked against MPC.solve step by step)
    model = mill()
    tuning = MPCTuning()
    plant = model.G.realize(model.sample_time)
    rng = np.random.default_rng(3)
    n = 400
    r = rng.standard_normal((n, 3)) * [0.002, 0.002, 0.2]
    v = rng.standard_normal((n, 3)) * [0.0005, 0.0005, 0.05]
    ref = MPC(model, tuning).closed_loop(plant).run(r, v)
    x = np.zeros(plant.n_states)

    def measure(u):
        nonlocal x
        x = plant.A @ x + plant.B @ u
        return plant.C @ x

    got = MPC(model, tuning).external_loop().run_plant(r, measure, v)
    # the same QPs (same active sets) in the same process by two code paths (fused vs
    # step by step): they differ by round-off only, measured 3e-11 on moves up to 190 and
    # 6e-14 on y of O(0.3) (also under another BLAS kernel / one thread): 1e-9 and 1e-12
    assert np.allclose(got.du, ref.du, atol=1e-9)
    assert np.allclose(got.y, ref.y, atol=1e-12)


def test_mpc_on_the_nonlinear_mill_is_stable_keeps_the_mv_limits_and_tracks_a_step():
    rec = simulate(mill_2013(), plant="nonlinear-mill", excitation="step", hours=6, seed=0,
                   noise={"PSE": 0.0005, "JT": 0.0005, "SLEV": 0.05})  # fmt: skip
    m = rec.model
    lo = np.array([v.low for v in m.inputs])
    hi = np.array([v.high for v in m.inputs])
    # hard MV limits of the QP: held to daqp's primal_tol (1e-6, engineering units; was
    # 1e-9, below what the solver promises)
    assert np.all(rec.u >= lo - 1e-6) and np.all(rec.u <= hi + 1e-6)
    assert rec.meta["plant"] == "nonlinear-mill"
    # the default step moves one CV's set-point; in the last hour that CV sits on it
    last = rec.time >= rec.time[-1] - 1.0
    err = rec.y[last] - rec.r[last]
    # physical margins: 1 % of the CVs' ranges (0.25, 0.2, 8), noise σ 0.0005, 0.0005, 0.05
    assert np.all(np.abs(err.mean(axis=0)) < [0.003, 0.002, 0.1])
    moved = np.ptp(rec.r, axis=0) > 0
    assert moved.any()


def test_shipped_mill_2013_model_is_what_identification_gives_today():
    # the parsed values, not the text: the last digits are round-off of the BLAS kernel,
    # the processor and numba's compiled code (`IDENTIFIED_REL`)
    _assert_is_shipped_mill_2013(mill_2013_file(identify_mill_2013()))
    assert mill_2013().experiment.mpc["horizon"] == 120


def test_null_truth_is_the_model_and_harder_ore_needs_less_feed():
    model = mill_2013()
    null = linearised_truth(load_physical("none"), model)
    for v in null.channels.values():
        assert v["mismatch"] == "no"
        # a re-identification against the shipped file: equal up to the fit's stopping
        # rule (`IDENTIFIED_REL`; was 1e-9, and another machine's round-off gave 1.5e-6)
        assert v["ratios"]["gain"] == pytest.approx(1.0, abs=IDENTIFIED_REL)
    hard = linearised_truth(load_physical("harder-ore"), model)
    assert hard.inputs["MFO"] < model.inputs[1].op  # the mill grinds less ore per hour
    # the steady state is a root at xtol 1e-12 with residual checked below 1e-7
    # (`operating_point`): JT (O(0.3)) holds the model's value to 1e-9 with margin
    assert hard.outputs["JT"] == pytest.approx(model.outputs[1].op, abs=1e-9)


def test_physical_scenario_files_and_errors(tmp_path):
    f = tmp_path / "wear.toml"
    f.write_text('name = "wear"\n[[change]]\nparameter = "power_factor"\nfactor = 0.9\n'
                 'start = "2h"\nramp = "1d"\n')  # fmt: skip
    sc = load_physical(str(f))
    assert sc.changes[0].start == 2.0 and sc.changes[0].ramp == 24.0
    P = sc.parameters(np.array([0.0, 2.0, 14.0, 26.0, 100.0]))
    k = list(sc.circuit.params.__dataclass_fields__).index("power_factor")
    # a linear ramp of the factor: a few flops on O(1) values (round-off, 1e-12)
    assert P[:, k] == pytest.approx([1.0, 1.0, 0.95, 0.9, 0.9], rel=1e-12)
    f.write_text('[[change]]\nparameter = "speed"\nfactor = 1.1\n')
    with pytest.raises(ScenarioError, match=r"wear\.toml:2.*speed"):
        load_physical(str(f))
    with pytest.raises(SettingsError, match="MVs CFF, MFO, SFW"):
        simulate(model=wood_berry(), plant="nonlinear-mill")


def test_cli_identifies_the_mill_and_simulates_on_the_plant(tmp_path, capsys):
    from mpmkit.cli import main

    out = tmp_path / "m.toml"
    assert (
        main(
            [
                "identify",
                "--plant",
                "nonlinear-mill",
                "--out",
                str(out),
                "--report",
                str(tmp_path / "m.json"),
                "--plot",
                str(tmp_path / "m.png"),
            ]
        )
        == 0
    )
    text = capsys.readouterr().out
    # (printed R² of the rows: 0.9973–0.9994, so "0.99" reads the same on any machine)
    assert re.search(r"SLEV/MFO +integrator", text) and "R² 0.99" in text
    _assert_is_shipped_mill_2013(out.read_text(encoding="utf-8"))  # parsed, `IDENTIFIED_REL`
    data = tmp_path / "d.parquet"
    assert main(["simulate", "--plant", "nonlinear-mill", "--scenario", "liner-wear",
                 "--hours", "1", "--out", str(data)]) == 0  # fmt: skip
    assert "on the nonlinear-mill, scenario liner-wear" in capsys.readouterr().out
    assert main(["simulate", "--plant", "nonlinear-mill", "--scenario", "paper",
                 "--hours", "1", "--out", str(tmp_path / "e.csv")]) == 2  # fmt: skip
    assert "physical scenario 'paper'" in capsys.readouterr().err
    for bad, said in (
        ("PSE", "give CV=TIME"),
        ("PSE=soon", "not a number"),
        ("XX=1min", "'XX': not a CV"),
        ("JT=5s", "whole number of samples"),
    ):
        assert main(["identify", "--plant", "nonlinear-mill", "--measurement-delay", bad,
                     "--out", str(tmp_path / "x.toml")]) == 2  # fmt: skip
        assert said in capsys.readouterr().err, bad


def test_a_fitted_pole_sliding_to_zero_is_the_integrator():
    # a null run on mill-2013 (exact integrator SLEV/MFO) drove α_p to 3e-159, which the
    # element refused (magnitudes below 1e-100) and the diagnosis crashed
    from mpmkit.detection.timedomain import mode_response as response

    u = np.ones(50)
    ts = 0.1
    integ = response(2.0, 0.0, 0.0, ts, u)
    # α = 3e-159 differs from 0 by far less than round-off: the responses agree to it
    assert np.allclose(response(2.0, 2.9e-159, 0.0, ts, u), integ, rtol=1e-12, atol=0.0)
    # k·t, one sample late: a sum of 49 equal O(0.2) terms, round-off ~1e-14 relative
    assert integ[-1] == pytest.approx(2.0 * ts * 49, rel=1e-12)


def test_a_delay_profile_keeps_the_other_channels_within_their_bounds():
    # 24 h of PRBS on harder ore, seed 3: profiling one delay used to step another,
    # weakly excited channel's delay to 54.6 h (19,667 samples) and crash the diagnosis
    from mpmkit.detection import estimate_pmr
    from mpmkit.limits import MAX_DELAY_SAMPLES

    model = mill_2013()
    rec = simulate(model, "harder-ore", "prbs", duration=24.0, seed=3, plant="nonlinear-mill",
                   noise={"PSE": 5e-4, "JT": 5e-4, "SLEV": 0.05})  # fmt: skip
    res = estimate_pmr(rec)
    ts = model.sample_time
    for c in res.channels():
        theta_m = model.G[model.output_index(c["output"]), model.input_index(c["input"])].theta
        lo, hi = c["delay"]["ci"]
        # the bounds the profile is clipped to: round-off of one subtraction on O(0.1) h
        assert lo >= -theta_m - 1e-12 and hi <= MAX_DELAY_SAMPLES * ts, c


def test_identify_with_two_parts_finds_an_inverse_response_one_element_cannot_hold():
    from dataclasses import replace

    from mpmkit.models import SumElement

    # PSE/CFF jumps up at once, then falls to a negative gain (the cyclone's answer)
    inverse = SumElement([Element.fotd(0.004, 0.02, 0.02), Element.fotd(-0.006, 0.4, 0.02)])
    true = TransferMatrix([[inverse if (i, j) == (0, 0) else _TRUE[i, j] for j in range(3)]
                           for i in range(3)])  # fmt: skip
    rec = _linear_step_tests(true)
    first = rec.model.G.map(lambda i, j, e: Element.fotd(-0.002, 0.4, 0.02) if i + j == 0 else e)
    rec = replace(rec, model=rec.model.with_G(first))
    one = identify(rec)
    two = identify(rec, parts=2)
    got = two.model.G[0, 0]
    assert len(got.parts) == 2 and len(one.model.G[0, 0].parts) == 1
    # the shape: a fast positive part and a slow negative one, the total gain kept (the
    # slow part's delay can stop in a local minimum of the coordinate-wise delay grid, which
    # trades 0.02 h of its delay for some of its gain: gains and τ are held to 10 %)
    # (the total gain is well determined: 1 %; a 5 % error still fails)
    fast, slow = sorted(got.parts, key=lambda e: -e.alpha)
    assert fast.static_gain > 0 > slow.static_gain
    assert got.static_gain == pytest.approx(inverse.static_gain, rel=1e-2)
    assert fast.time_constant == pytest.approx(0.02, rel=0.1)
    assert slow.time_constant == pytest.approx(0.4, rel=0.1)
    assert fast.static_gain == pytest.approx(0.004, rel=0.1)
    # the rows whose elements fit exactly are left one element per channel
    assert all(len(e.parts) == 1 for i, j, e in two.model.G if e is not None and i > 0)
    assert two.rows[0]["residual_sigma"] < 0.02 * one.rows[0]["residual_sigma"]


def test_identify_with_two_parts_keeps_a_template_sum_as_its_shape():
    from dataclasses import replace

    from mpmkit.models import SumElement

    shape = SumElement([Element.fotd(0.004, 0.02, 0.02), Element.fotd(-0.006, 0.4, 0.02)])
    true = TransferMatrix([[shape if (i, j) == (0, 0) else _TRUE[i, j] for j in range(3)]
                           for i in range(3)])  # fmt: skip
    rec = _linear_step_tests(true)
    start = rec.model.G.map(lambda i, j, e: shape.scaled(gain=1.2) if i + j == 0 else e)
    rec = replace(rec, model=rec.model.with_G(start))
    # noise-free steps of the template's shape: exact up to the fit's stopping rule (as in
    # `_assert_elements`: 1e-4 relative, θ to 1e-4 h)
    for parts in (1, 2):
        got = identify(rec, parts=parts).model.G[0, 0]
        assert len(got.parts) == 2
        for p, q in zip(got.parts, shape.parts, strict=True):
            assert p.k == pytest.approx(q.k, rel=1e-4) and p.alpha == pytest.approx(
                q.alpha, rel=1e-4
            )
            assert p.theta == pytest.approx(q.theta, abs=1e-4)


def test_a_template_integrator_stays_one_unless_the_data_show_a_pole():
    """With noise on the step tests the fitted pole of an integrating channel is rarely
    exactly 0, and `identify` wrote the sump's integrator (SLEV/MFO) as a first-order
    element with a time constant of days, against its template's form. A pole the data
    cannot tell from 0 (its 95 % interval reaches 0) is the template's integrator; a
    leak the data do show (τ = 2 h over 3-h steps) is kept as the first-order element."""
    rng = np.random.default_rng(4)
    rec = _linear_step_tests(_TRUE)
    noise = np.array([5e-4, 5e-4, 0.05]) * rng.standard_normal(rec.y.shape)
    noisy = Record(rec.time, rec.u, rec.y + noise, None, rec.model, segments=rec.segments)
    got = identify(noisy)
    sump = next(c for c in got.channels if (c.output, c.input) == ("SLEV", "MFO"))
    assert got.model.G[2, 1].alpha == 0.0 and sump.form == "integrator"
    # noisy steps: the 95 % interval of k is about ±2.5 %; 5 % is 4σ
    assert got.model.G[2, 1].k == pytest.approx(0.7, rel=0.05)
    leaky = TransferMatrix(
        [[_TRUE[i, j] for j in range(3)] for i in range(2)]
        + [[_TRUE[2, 0], Element(0.7, 0.5, 0.1), _TRUE[2, 2]]]
    )
    rec = _linear_step_tests(leaky)
    start = rec.model.with_G(
        TransferMatrix(
            [[rec.model.G[i, j] for j in range(3)] for i in range(2)]
            + [[rec.model.G[2, 0], Element.integrator(0.9, 0.1), rec.model.G[2, 2]]]
        )
    )
    noise = np.array([5e-4, 5e-4, 0.05]) * rng.standard_normal(rec.y.shape)
    rec = Record(rec.time, rec.u, rec.y + noise, None, start, segments=rec.segments)
    sump = identify(rec).model.G[2, 1]
    # noisy steps: α of a 2-h lag over 3-h steps is known to a few %; 10 % tells it from 0
    assert sump.alpha == pytest.approx(0.5, rel=0.1)


def test_identify_gives_static_gain_intervals_that_cover_the_truth():
    """The static gain K = k/α gets its own 95 % interval (delta method from the fitted
    k and α); over noisy step tests of a known plant it holds the truth about 95 % of the
    time (54 intervals: at least 46, 4 binomial SDs below the expected 51.3)."""
    rng = np.random.default_rng(5)
    clean = _linear_step_tests(_TRUE)
    sigma = np.array([2e-4, 2e-4, 0.02])
    hits = total = 0
    for _ in range(9):
        rec = Record(time=clean.time, u=clean.u, y=clean.y + rng.normal(0, sigma, clean.y.shape),
                     r=None, model=clean.model, segments=clean.segments)  # fmt: skip
        for c in identify(rec).channels:
            e = _TRUE[clean.model.output_index(c.output), clean.model.input_names.index(c.input)]
            if e.alpha == 0:
                continue
            lo, hi = c.gain_interval
            assert lo < c.element.k / c.element.alpha < hi
            hits += lo <= e.k / e.alpha <= hi
            total += 1
    assert total == 54 and hits >= 46, (hits, total)


def test_identify_warns_that_closed_loop_data_can_bias_it():
    import warnings

    from mpmkit.data import DataWarning

    rec = simulate(mill(), "none", "step", hours=3.0, seed=1, noise={"JT": 5e-4})
    with pytest.warns(DataWarning, match="taken in closed loop"):
        identify(rec)
    # open-loop, noise-free step tests: no closed-loop warning, and no Ljung–Box one
    # (an exact fit has no noise to test)
    with warnings.catch_warnings():
        warnings.simplefilter("error", DataWarning)
        identify(_linear_step_tests(_TRUE))


def test_a_sums_static_gain_interval_is_about_the_sums_gain():
    from mpmkit.models import SumElement

    true = TransferMatrix([[_TRUE[i, j] for j in range(3)] for i in range(3)])
    rows = [[true[i, j] for j in range(3)] for i in range(3)]
    rows[2][0] = SumElement([Element.fotd(-1.0, 3.4), Element.fotd(-0.5, 0.5, 0.1)])
    clean = _linear_step_tests(TransferMatrix(rows))
    rng = np.random.default_rng(2)
    noisy = Record(time=clean.time, u=clean.u, y=clean.y + rng.normal(0, [2e-4, 2e-4, 0.02],
                   clean.y.shape), r=None, model=clean.model, segments=clean.segments)  # fmt: skip
    c = next(c for c in identify(noisy).channels if (c.output, c.input) == ("SLEV", "CFF"))
    K = c.element.static_gain
    assert len(c.element.parts) == 2 and c.gain_interval[0] < K < c.gain_interval[1]
    # (the estimate itself, −1.25 for −1.5, is off: a 3-h segment reads the slow reference
    # as integrating, which holds the fast part's pole; stop 24's "noticed")
