"""The README's layering rule, enforced: each layer imports only the layers below it (module
level and inside functions alike), read from the source with ``ast``."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "tensionctl"

LAYERS: list[set[str]] = [
    # the model: elements, laws, file, physics, plant, scaling, the compiled kernels
    {"_version", "errors", "_json", "materials", "equations", "line", "linefile", "forms", "operating", "_physics",
     "plant", "scaling", "tables", "_jit", "_kernels", "_kernels_ss", "_kernel_types", "signals", "layout", "progress",
     "_kernels_batch", "_batch_types", "carriage", "_blas", "_kernels_post", "eccentric"},
    {"linear"},
    {"design"},
    {"analysis", "verify"},  # side by side: neither imports the other (test_siblings_do_not_import_each_other)
    {"export"},
    {"studies"},  # check, tune, robustness, sweep, report, bench: above verify and analysis
    {"report", "bench", "cli", "__init__", "__main__"},  # report.py, bench.py: forwarding shims to studies
]
"""Bottom to top (the README's Layout, in that order).  Within a set, modules may import each other,
except the packages of :data:`SIBLINGS`."""

SIBLINGS: set[str] = {"analysis", "verify"}
"""Packages of one layer that import nothing of each other: the studies that needed both moved
above them (issue 13), and what is left of verify (scenarios, the simulator, results, requirements,
envelope) and of analysis (loops, margins, figures) do not meet."""

SHIMS: dict[str, str] = {
    "verify/check.py": "studies",
    "verify/sweep.py": "studies",
    "verify/tune.py": "studies",
    "verify/robustness.py": "studies",
}
"""The one exemption from the rule: deprecated module paths that forward, for one release, to the
module that moved up to ``studies`` (each a module-level ``__getattr__`` that imports its new home
when a name is looked up, so that nothing of ``studies`` loads with ``verify``).  A shim may hold
no other import of tensionctl (:func:`test_shims_only_forward`)."""


def _layer(top: str) -> int:
    for k, names in enumerate(LAYERS):
        if top in names:
            return k
    raise KeyError(top)


def _modules():
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE)
        yield path, rel.parts[0].removesuffix(".py"), rel


def _imports(path: Path, rel: Path):
    """``(line, top-level tensionctl module)`` of every import in ``path``."""
    pkg = list(rel.parts[:-1])
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg[: len(pkg) - (node.level - 1)] if node.level > 1 else pkg
                target = base + (node.module.split(".") if node.module else [])
                if not target:  # "from . import x" at the package root
                    target = [node.names[0].name]
            elif node.module and node.module.split(".")[0] == "tensionctl":
                target = node.module.split(".")[1:] or [node.names[0].name]
            else:
                continue
            yield node.lineno, target[0]
        elif isinstance(node, ast.Import):
            for a in node.names:
                parts = a.name.split(".")
                if parts[0] == "tensionctl" and len(parts) > 1:
                    yield node.lineno, parts[1]


def test_every_module_has_a_layer():
    for _, top, rel in _modules():
        _layer(top)  # raises KeyError naming the module


@pytest.mark.parametrize("path,top,rel", list(_modules()), ids=lambda v: str(v) if isinstance(v, Path) else None)
def test_imports_go_down_the_layers(path, top, rel):
    mine = _layer(top)
    allowed = SHIMS.get(rel.as_posix())
    wrong = [(line, t) for line, t in _imports(path, rel) if t != top and _layer(t) > mine and t != allowed]
    assert not wrong, f"{rel} imports a layer above its own: {wrong}"


@pytest.mark.parametrize("path,top,rel", [m for m in _modules() if m[1] in SIBLINGS],
                         ids=lambda v: str(v) if isinstance(v, Path) else None)
def test_siblings_do_not_import_each_other(path, top, rel):
    allowed = SHIMS.get(rel.as_posix())
    wrong = [(line, t) for line, t in _imports(path, rel) if t in SIBLINGS - {top} and t != allowed]
    assert not wrong, f"{rel} imports its sibling layer: {wrong}"


def _function_of(tree: ast.AST, node: ast.AST) -> str | None:
    for fn in ast.walk(tree):
        if isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)) and node in ast.walk(fn):
            return fn.name
    return None


@pytest.mark.parametrize("rel", sorted(SHIMS))
def test_shims_only_forward(rel):
    """An exempted shim imports its new home inside ``__getattr__`` and nothing else of tensionctl,
    and the module it forwards to exists (so the exemption cannot hide a real upward import)."""
    path = PACKAGE / rel
    tree = ast.parse(path.read_text(encoding="utf-8"))
    mods = [n for n in ast.walk(tree) if isinstance(n, (ast.Import, ast.ImportFrom))
            and not (isinstance(n, ast.ImportFrom) and n.module == "__future__")
            and not (isinstance(n, ast.Import) and all(a.name in ("warnings",) for a in n.names))
            and not (isinstance(n, ast.ImportFrom) and n.level == 0 and n.module == "typing")]
    assert len(mods) == 1, f"{rel}: a shim holds exactly one tensionctl import, found {len(mods)}"
    (node,) = mods
    assert isinstance(node, ast.ImportFrom) and node.level == 2 and node.module == SHIMS[rel], \
        f"{rel}:{node.lineno}: a shim imports from ..{SHIMS[rel]} only"
    assert _function_of(tree, node) == "__getattr__", f"{rel}:{node.lineno}: the forwarding import is not lazy"
    (name,) = [a.name for a in node.names]
    assert name == Path(rel).stem and (PACKAGE / SHIMS[rel] / f"{name}.py").exists(), \
        f"{rel} forwards to {SHIMS[rel]}.{name}, which does not exist"


def _analysis_graph() -> dict[str, set[str]]:
    """Which modules of ``analysis`` import which (module level, in functions and under
    ``TYPE_CHECKING`` alike)."""
    graph: dict[str, set[str]] = {}
    for path in sorted((PACKAGE / "analysis").glob("*.py")):
        me = path.stem
        graph[me] = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom) and node.level == 1:
                if node.module:
                    graph[me].add(node.module.split(".")[0])
                else:
                    graph[me].update(a.name for a in node.names)
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and (node.module or "").startswith(
                    "tensionctl.analysis."):
                graph[me].add(node.module.split(".")[2])
    for deps in graph.values():
        deps.discard("__init__")
    return graph


def test_analysis_modules_import_no_cycle():
    """The loop model sits below loops and sensitivity: no module of ``analysis`` reaches itself
    through the imports of its siblings (``__init__`` aside, which only gathers names)."""
    graph = {k: v for k, v in _analysis_graph().items() if k != "__init__"}
    for start in graph:
        seen, todo = set(), list(graph[start])
        while todo:
            m = todo.pop()
            assert m != start, f"analysis/{start}.py reaches itself through the imports of its siblings"
            if m not in seen and m in graph:
                seen.add(m)
                todo += graph[m]


@pytest.mark.parametrize("path,top,rel", list(_modules()), ids=lambda v: str(v) if isinstance(v, Path) else None)
def test_relative_imports_name_existing_modules(path, top, rel):
    """A module moved between layers keeps no import of a sibling it left behind (even one
    inside a function, which only fails when that function runs)."""
    pkg = list(rel.parts[:-1])
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom) and node.level and node.module:
            base = pkg[: len(pkg) - (node.level - 1)] if node.level > 1 else pkg
            target = PACKAGE.joinpath(*base, *node.module.split("."))
            assert target.with_suffix(".py").exists() or (target / "__init__.py").exists(), \
                f"{rel}:{node.lineno} imports {'.' * node.level}{node.module}, which does not exist"
