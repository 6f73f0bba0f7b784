"""The package's house rules: no private module reached across packages, no backend forced.

A private module is shared with its own package's sub-packages (``mpmkit._lazy`` serves
``mpmkit.detection``), never with a sibling (``mpmkit.report`` may not reach
``mpmkit.detection._plots``)."""

import ast
import subprocess
import sys
from pathlib import Path

import mpmkit

SRC = Path(mpmkit.__file__).parent


def _private_target(module: list[str]) -> tuple[str, ...] | None:
    """The package whose private part ``module`` names (``mpmkit.detection._plots`` →
    ``("mpmkit", "detection")``), or None for a public path."""
    for k in range(1, len(module)):
        if module[k].startswith("_") and not module[k].startswith("__"):
            return tuple(module[:k])
    return None


def _imports(tree: ast.AST):
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            base = node.module.split(".")
            yield node.lineno, base
            for alias in node.names:
                yield node.lineno, [*base, alias.name]
        elif isinstance(node, ast.Import):
            for alias in node.names:
                yield node.lineno, alias.name.split(".")


def test_no_module_imports_another_packages_private_module():
    found = []
    for path in sorted(SRC.rglob("*.py")):
        package = ("mpmkit", *path.relative_to(SRC).parent.parts)
        for line, module in _imports(ast.parse(path.read_text(encoding="utf-8"))):
            if module[0] != "mpmkit":
                continue
            owner = _private_target(module)
            if owner is not None and package[: len(owner)] != owner:
                found.append(f"{path.relative_to(SRC)}:{line} imports {'.'.join(module)}")
    assert not found, found


def test_checker_sees_a_private_import_across_packages():
    # the rule above is not vacuous: it names the owner of a private path
    assert _private_target(["mpmkit", "detection", "_plots", "plot_pmr"]) == (
        "mpmkit",
        "detection",
    )
    assert _private_target(["mpmkit", "detection", "plot_pmr"]) is None
    assert _private_target(["mpmkit", "_lazy", "attach"]) == ("mpmkit",)


def test_importing_the_package_forces_no_matplotlib_backend():
    code = (
        "import matplotlib; matplotlib.use('svg'); "
        "import mpmkit, mpmkit.detection, mpmkit.report, mpmkit.campaign; "
        "from mpmkit.detection import plot_pcc, plot_pmr; "
        "print(matplotlib.get_backend())"
    )
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr[-2000:]
    assert run.stdout.strip() == "svg"
