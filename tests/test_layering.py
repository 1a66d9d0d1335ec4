"""The README's layering rule, enforced: each layer imports only the layers below it (module
level and inside functions alike), read from the source with ``ast``."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "tensionctl"

LAYERS: list[set[str]] = [
    # the model: elements, laws, file, physics, plant, scaling, the compiled kernels
    {"_version", "errors", "_json", "materials", "line", "linefile", "forms", "operating", "_physics", "plant",
     "scaling", "tables", "_jit", "_kernels", "_kernels_ss"},
    {"linear"},
    {"design"},
    {"analysis"},
    {"verify"},
    {"export"},
    {"report", "bench", "_corpus", "cli", "__init__", "__main__"},
]
"""Bottom to top (the README's Layout, in that order)."""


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
    wrong = [(line, t) for line, t in _imports(path, rel) if t != top and _layer(t) > mine]
    assert not wrong, f"{rel} imports a layer above its own: {wrong}"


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
