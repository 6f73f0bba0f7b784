"""Every public function and class is documented: a numpydoc docstring with Examples, and
for a function a Returns (or Yields) section.

Public means the names a package lists in ``__all__`` (for the lazy packages, their tables
in ``__init__``) and the ``mpmkit`` facade. Each package is one test, so a failure names
the package and lists every name that lacks a section.
"""

import importlib
import importlib.util
import inspect
import re
from pathlib import Path

import pytest

PACKAGES = [
    "mpmkit",
    "mpmkit.errors",
    "mpmkit.limits",
    "mpmkit.files",
    "mpmkit.models",
    "mpmkit.plants",
    "mpmkit.control",
    "mpmkit.data",
    "mpmkit.verdicts",
    "mpmkit.detection",
    "mpmkit.simulation",
    "mpmkit.relevance",
    "mpmkit.identification",
    "mpmkit.design",
    "mpmkit.monitoring",
    "mpmkit.campaign",
    "mpmkit.diagnosis",
    "mpmkit.cases",
    "mpmkit.report",
]
PRESENT = [name for name in PACKAGES if importlib.util.find_spec(name) is not None]


def _has_section(doc: str, title: str) -> bool:
    """A numpydoc section: its title on a line of its own, underlined by dashes."""
    return re.search(rf"^\s*{title}\s*\n\s*-{{3,}}\s*$", doc, flags=re.MULTILINE) is not None


def _missing(obj: object) -> list[str]:
    doc = inspect.getdoc(obj) or ""
    if not doc.strip():
        return ["a docstring"]
    lacks = []
    if not inspect.isclass(obj) and not any(_has_section(doc, t) for t in ("Returns", "Yields")):
        lacks.append("Returns")
    if not _has_section(doc, "Examples"):
        lacks.append("Examples")
    return lacks


def _public(package: str) -> list[tuple[str, object]]:
    module = importlib.import_module(package)
    names = [n for n in getattr(module, "__all__", []) if not n.startswith("_")]
    out = []
    for name in names:
        obj = getattr(module, name)
        if inspect.isclass(obj) or inspect.isfunction(obj) or inspect.isbuiltin(obj):
            out.append((name, obj))
    return out


def test_the_packages_are_checked():
    assert {"mpmkit", "mpmkit.models", "mpmkit.detection"} <= set(PRESENT)


@pytest.mark.parametrize("package", PRESENT)
def test_every_public_name_has_returns_and_examples(package):
    lacking = {
        f"{package}.{name}": lacks for name, obj in _public(package) if (lacks := _missing(obj))
    }
    listed = "\n".join(f"  {name}: no {', no '.join(lacks)}" for name, lacks in lacking.items())
    assert not lacking, f"{len(lacking)} public names lack a docstring section:\n{listed}"


ROOT = Path(__file__).parents[1]


def test_the_api_reference_documents_every_package():
    api = (ROOT / "docs" / "api.rst").read_text(encoding="utf-8")
    missing = [p for p in PRESENT if f".. automodule:: {p}\n" not in api]
    assert not missing, f"add to docs/api.rst: {missing}"


def test_the_readme_is_short_and_cites_only_what_the_repository_holds():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    assert len(readme.splitlines()) <= 200
    pages = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
    citing = [p.name for p in pages if "SPEC §" in p.read_text(encoding="utf-8")]
    assert not citing, f"'SPEC §' cites a document the repository does not hold: {citing}"
    for link in re.findall(r"\]\((docs/[^)#]+)", readme):
        assert (ROOT / link).is_file(), f"README links to a missing page: {link}"


def test_the_readme_python_example_runs(capsys):
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    block = re.search(r"## In Python\n+```python\n(.*?)```", readme, flags=re.DOTALL)
    assert block is not None, "the README's Python example is under '## In Python'"
    exec(compile(block.group(1), "README.md", "exec"), {})
    out = capsys.readouterr().out
    assert "PSE/CFF" in out and "mismatch" in out
