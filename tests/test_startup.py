"""Start-up: what ``import mpmkit`` and each command load, and the lazy names behind it.

The heavy libraries are imported by the module that uses them, when a command first reaches
it: numba only for the nonlinear plant, Matplotlib only for a figure, Dask only for a
campaign on a cluster, CVXPY only for an excitation design. Each check runs in a fresh
interpreter, so nothing an earlier test imported hides a load.
"""

import json
import subprocess
import sys

import pytest

import mpmkit

#: Never loaded by start-up or by a diagnosis of the linear model.
HEAVY = {"numba", "llvmlite", "dask", "distributed", "cvxpy", "matplotlib"}

LAZY_PACKAGES = (
    "mpmkit",
    "mpmkit.detection",
    "mpmkit.models",
    "mpmkit.monitoring",
    "mpmkit.report",
)


def _loaded(code: str, cwd=None) -> set[str]:
    """The top-level names of the packages ``code`` loaded: not the standard library, not
    what the interpreter had loaded before it, not a compiled extension's Cython runtime."""
    probe = (
        "import json, sys\nbefore = set(sys.modules)\n"
        f"{code}\n"
        "new = {m.split('.')[0] for m in set(sys.modules) - before}\n"
        "new -= set(sys.stdlib_module_names) | {'cython_runtime'}\n"
        "print(json.dumps(sorted(m for m in new if not m.startswith('_cython'))))"
    )
    run = subprocess.run(
        [sys.executable, "-c", probe], capture_output=True, text=True, timeout=300, cwd=cwd
    )
    assert run.returncode == 0, run.stderr[-3000:]
    return set(json.loads(run.stdout.strip().splitlines()[-1]))


def _modules(code: str, cwd=None, env=None) -> set[str]:
    """Every module (dotted names) ``code`` loaded, in a fresh interpreter."""
    probe = (
        "import json, sys\nbefore = set(sys.modules)\n"
        f"{code}\n"
        "print(json.dumps(sorted(set(sys.modules) - before)))"
    )
    run = subprocess.run(
        [sys.executable, "-c", probe], capture_output=True, text=True, timeout=300, cwd=cwd,
        env=env,
    )  # fmt: skip
    assert run.returncode == 0, run.stderr[-3000:]
    return set(json.loads(run.stdout.strip().splitlines()[-1]))


def _command(args: list[str]) -> str:
    """Run ``mpmkit ARGS`` in-process (its exit swallowed) inside the probe."""
    return (
        "import contextlib, io\nfrom mpmkit.cli import main\n"
        "with contextlib.redirect_stdout(io.StringIO()):\n"
        f"    try:\n        main({args!r})\n    except SystemExit:\n        pass"
    )


def test_a_bare_import_loads_nothing_but_the_package():
    assert _loaded("import mpmkit") == {"mpmkit"}


def test_help_loads_no_numerical_library():
    loaded = _loaded(_command(["--help"]))
    assert loaded == {"mpmkit"}, loaded


def test_model_show_loads_numpy_the_qp_solver_and_the_toml_writer_only():
    loaded = _loaded(_command(["model", "show", "mill"]))
    assert loaded <= {"mpmkit", "numpy", "daqp", "tomli_w"}, loaded  # no SciPy, pandas
    assert "numpy" in loaded  # the check is not vacuous: the command ran


def test_a_diagnosis_of_the_linear_model_loads_no_plotting_compiler_or_cluster(tmp_path):
    rec = mpmkit.simulate(duration="2h", seed=3, noise={"PSE": 0.0005, "JT": 0.0005})
    rec.write(tmp_path / "d.parquet")
    loaded = _loaded(_command(["diagnose", "d.parquet", "--method", "pmr"]), cwd=tmp_path)
    assert "scipy" in loaded and "pandas" in loaded  # it did diagnose
    assert not loaded & HEAVY, loaded & HEAVY


def test_the_nonlinear_plant_compiles_its_kernel_on_first_use():
    assert "numba" not in _loaded("import mpmkit.plants; mpmkit.plants.Mill2013()")
    code = "import mpmkit.plants as p; from mpmkit.plants import SURVEY3\n"
    code += "p.Mill2013().rhs(SURVEY3['states'], list(SURVEY3['inputs'].values()))"
    assert "numba" in _loaded(code)


@pytest.mark.parametrize("package", LAZY_PACKAGES)
def test_every_public_name_resolves_to_its_module_object(package):
    pkg = __import__(package, fromlist=["__all__"])
    assert pkg.__all__, package
    for name in pkg.__all__:
        value = getattr(pkg, name)
        assert value is not None, (package, name)
        assert name in dir(pkg)
    with pytest.raises(AttributeError, match="no attribute 'nonesuch'"):
        pkg.nonesuch  # noqa: B018


def test_lazy_names_are_the_defining_modules_objects():
    from mpmkit.cases import simulate  # the simulator with the case studies' defaults
    from mpmkit.detection._pmr import estimate_pmr

    assert mpmkit.simulate is simulate
    assert mpmkit.detection.estimate_pmr is estimate_pmr
    assert mpmkit.__version__ == __import__("importlib.metadata").metadata.version("mpmkit")
    from mpmkit import MPC, mill  # a from-import goes through the same path
    from mpmkit.cases.mill import mill as the_case_mill

    assert MPC is mpmkit.control.MPC and mill is the_case_mill


def test_the_packages_plain_modules_stay_attributes_and_dir_keeps_the_module():
    assert mpmkit.errors.DataError is mpmkit.DataError
    assert mpmkit.limits.MAX_SAMPLES > 0 and callable(mpmkit.files.check_input)
    assert {"__file__", "__path__", "simulate", "detection"} <= set(dir(mpmkit))
    assert {"__file__", "estimate_pmr"} <= set(dir(mpmkit.detection))


def test_the_default_diagnosis_loads_neither_scipy_stats_nor_scipy_signal(tmp_path):
    # each costs about half a second of start-up: the diagnosis takes the normal and χ²
    # functions from scipy.special and filters with LAPACK (a 24-h diagnosis ≤ 3 s)
    rec = mpmkit.simulate(duration="2h", seed=3, noise={"PSE": 0.0005, "JT": 0.0005})
    rec.write(tmp_path / "d.parquet")
    loaded = _modules(_command(["diagnose", "d.parquet"]), cwd=tmp_path)
    assert "mpmkit.relevance._impact" in loaded  # it did answer the control question
    heavy = {m for m in loaded if m.split(".")[:2] in (["scipy", "stats"], ["scipy", "signal"])}
    assert not heavy, sorted(heavy)[:5]


@pytest.mark.parametrize(
    ("env", "threads"),
    [({}, "1"), ({"OMP_NUM_THREADS": "2"}, None), ({"OPENBLAS_NUM_THREADS": "2"}, "2")],
)
def test_the_command_runs_blas_on_one_thread_unless_the_user_chose(env, threads):
    import os

    base = {
        k: v
        for k, v in os.environ.items()
        if k not in ("OPENBLAS_NUM_THREADS", "GOTO_NUM_THREADS", "OMP_NUM_THREADS")
    }
    code = _command(["--version"]) + "\nimport os; print(os.environ.get('OPENBLAS_NUM_THREADS'))"
    run = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        timeout=120,
        env={**base, **env},
    )
    assert run.returncode == 0, run.stderr[-2000:]
    assert run.stdout.strip().splitlines()[-1] == str(threads)
