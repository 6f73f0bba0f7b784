"""The house's shape as a test: the layer order, no import circle, files and functions small.

Layers run from the base up; a module may import from its own package and from any lower
layer, never from a sibling of its own layer or from above. Every import counts, including
one inside a function: a lazy import hides a circle from Python, not from the design (an
``if TYPE_CHECKING:`` import, which never runs, is for type checkers and does not). The
``mpmkit`` facade (``mpmkit/__init__.py``) sits on top and is for users: inside the package
a module imports from the sub-package that defines a name.
"""

import ast
from pathlib import Path

import pytest

import mpmkit

SRC = Path(mpmkit.__file__).parent

LAYERS: list[set[str]] = [
    {"_lazy", "_json", "_summary"},
    {"errors"},
    {"limits"},
    {"files"},
    {"models"},
    {"plants", "control"},
    {"data"},
    {"_tolerances"},
    {"verdicts", "_bands"},
    {"detection", "simulation"},
    {"relevance"},
    {"identification", "design", "monitoring"},
    {"campaign", "diagnosis"},
    {"cases"},
    {"report"},
    {"audit"},
    {"_cli_relevance", "_cli_outputs"},
    {"_cli_args"},
    {"cli"},
    {"__main__", ""},  # "" is the facade, mpmkit/__init__.py: for users, not for modules
]
LAYER_OF = {name: k for k, layer in enumerate(LAYERS) for name in layer}

MAX_FILE_LINES = 600
MAX_FUNCTION_LINES = 60
MAX_PARAMETERS = 8


def _modules() -> dict[str, Path]:
    out = {}
    for path in SRC.rglob("*.py"):
        parts = list(path.relative_to(SRC.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


MODULES = _modules()


def _component(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ""


def _targets(module: str, path: Path) -> set[str]:
    """The package's modules that ``module`` imports, anywhere in it (lazy ones too); a
    package's ``__init__`` also reaches the modules its lazy table names."""
    package = module if path.name == "__init__.py" else module.rsplit(".", 1)[0]
    tree = ast.parse(path.read_text(encoding="utf-8"))
    for node in ast.walk(tree):  # `if TYPE_CHECKING:` imports are for type checkers only
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            node.body = []
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                source = ".".join([*base, *([node.module] if node.module else [])])
            else:
                source = node.module or ""
            if source.split(".")[0] != "mpmkit":
                continue
            for alias in node.names:
                full = f"{source}.{alias.name}"
                found.add(full if full in MODULES else source)
        elif isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.split(".")[0] == "mpmkit"}
        elif (
            path.name == "__init__.py"
            and isinstance(node, ast.Constant)
            and isinstance(node.value, str)
            and node.value.startswith(".")
            and f"{module}{node.value}" in MODULES
        ):
            found.add(f"{module}{node.value}")  # "._pmr" in an attach() table
    found.discard(module)
    return {t for t in found if t in MODULES}


def _graph() -> dict[str, set[str]]:
    graph = {m: _targets(m, p) for m, p in MODULES.items()}
    for m in MODULES:  # a package's attributes reach its sub-packages
        parent = m.rsplit(".", 1)[0]
        if parent in MODULES and parent != m and MODULES[m].name == "__init__.py":
            graph[parent].add(m)
    return graph


def _circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_every_component_has_a_layer():
    missing = sorted({_component(m) for m in MODULES} - set(LAYER_OF))
    assert not missing, f"give these a layer in LAYERS: {missing}"


def test_imports_follow_the_layer_order():
    wrong = []
    for module, targets in _graph().items():
        here = _component(module)
        for target in targets:
            there = _component(target)
            if there == here or here not in LAYER_OF or there not in LAYER_OF:
                continue
            if LAYER_OF[there] >= LAYER_OF[here]:
                wrong.append(f"{module} -> {target}")
    assert not wrong, "\n".join(sorted(wrong))


def test_no_import_circle():
    circles = _circles(_graph())
    assert not circles, circles


def test_the_circle_finder_sees_a_circle():
    # not vacuous: a two-module circle and a three-module one are found, a chain is not
    assert _circles({"a": {"b"}, "b": {"a"}, "c": {"a"}}) == [["a", "b"]]
    assert _circles({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == [["a", "b", "c"]]
    assert _circles({"a": {"b"}, "b": {"c"}, "c": set()}) == []


def _functions():
    for path in sorted(SRC.rglob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                yield path.relative_to(SRC), node


def _parameters(node: ast.FunctionDef | ast.AsyncFunctionDef) -> int:
    a = node.args
    names = [*a.posonlyargs, *a.args, *a.kwonlyargs]
    n = len(names) + (a.vararg is not None) + (a.kwarg is not None)
    return n - bool(names and names[0].arg in ("self", "cls"))


def _code_lines(node: ast.FunctionDef | ast.AsyncFunctionDef) -> int:
    """Lines from the ``def`` to the end, without the docstring (which numpydoc makes long
    by design: Parameters, Returns, Examples)."""
    body = node.body
    has_doc = isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant)
    doc = body[0].end_lineno - body[0].lineno + 1 if has_doc and len(body) > 1 else 0
    return node.end_lineno - node.lineno + 1 - doc


def test_no_file_is_long():
    long = [
        f"{p.relative_to(SRC)}: {n} lines"
        for p in sorted(SRC.rglob("*.py"))
        if (n := len(p.read_text(encoding="utf-8").splitlines())) > MAX_FILE_LINES
    ]
    assert not long, "\n".join(long)


@pytest.mark.parametrize(
    ("what", "measure", "limit"),
    [
        ("lines", _code_lines, MAX_FUNCTION_LINES),
        ("parameters", _parameters, MAX_PARAMETERS),
    ],
)
def test_no_function_is_long_or_takes_many_parameters(what, measure, limit):
    over = [
        f"{p}:{f.lineno} {f.name}: {n} {what}"
        for p, f in _functions()
        if (n := measure(f)) > limit
    ]
    assert not over, "\n".join(over)
