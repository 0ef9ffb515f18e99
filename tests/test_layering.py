"""The package layers: asp_gym <- experts <- agents <- benchmarks. Imports point one way only, and the
module-level imports form no cycle. Read from the sources (nothing is imported), so a lazy import inside a
function counts for the layer rule too."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LAYERS = ("asp_gym", "experts", "agents", "benchmarks")


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _imports(path: Path, module: str, *, top_level_only: bool) -> set[str]:
    """Absolute names of the project modules that ``path`` imports (relative imports resolved)."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    nodes = tree.body if top_level_only else list(ast.walk(tree))
    if top_level_only:  # module-level code inside `if`/`try` blocks still runs on import
        nodes = [n for stmt in tree.body for n in ast.walk(stmt)
                 if not isinstance(stmt, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef))]
        nodes = [n for n in nodes if not _inside_type_checking(tree, n)]
    found: set[str] = set()
    for node in nodes:
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                name = ".".join(base + ([node.module] if node.module else []))
            else:
                name = node.module or ""
            found.add(name)
            found.update(f"{name}.{alias.name}" for alias in node.names)
    return {name for name in found if name.split(".")[0] in LAYERS}


def _inside_type_checking(tree: ast.Module, target: ast.AST) -> bool:
    for stmt in tree.body:
        if isinstance(stmt, ast.If) and "TYPE_CHECKING" in ast.unparse(stmt.test):
            if any(node is target for node in ast.walk(stmt)):
                return True
    return False


def _sources() -> dict[str, Path]:
    return {_module_name(p): p for layer in LAYERS for p in sorted((ROOT / layer).rglob("*.py"))
            if "assets" not in p.parts}


def test_no_import_points_to_a_higher_layer():
    upward = []
    for module, path in _sources().items():
        rank = LAYERS.index(module.split(".")[0])
        for name in _imports(path, module, top_level_only=False):
            if LAYERS.index(name.split(".")[0]) > rank:
                upward.append(f"{path.relative_to(ROOT)} imports {name}")
    assert not upward, "imports against the layer order (asp_gym <- experts <- agents <- benchmarks):\n" + \
        "\n".join(upward)


def test_module_level_imports_form_no_cycle():
    sources = _sources()
    graph: dict[str, set[str]] = {}
    for module, path in sources.items():
        targets = set()
        for name in _imports(path, module, top_level_only=True):
            # `from pkg import name` names a submodule or an attribute: keep what is a module
            while name and name not in sources:
                name = name.rpartition(".")[0]
            if name and name != module and not module.startswith(name + "."):
                targets.add(name)
        graph[module] = targets
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        stack.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                return stack[stack.index(nxt):] + [nxt]
            if nxt not in state and (cycle := visit(nxt)):
                return cycle
        stack.pop()
        state[node] = 2
        return None

    for module in sorted(graph):
        if module not in state and (cycle := visit(module)):
            pytest.fail("module-level import cycle: " + " -> ".join(cycle))


def test_the_checker_reads_absolute_and_relative_imports(tmp_path):
    """Known answer: an upward absolute import and a relative one, inside a function and at module level."""
    probe = tmp_path / "fake.py"
    probe.write_text("from . import grid\n\ndef f():\n    from agents.train import train_bc\n    import numpy\n")
    assert _imports(probe, "asp_gym.fake", top_level_only=False) == {
        "asp_gym", "asp_gym.grid", "agents.train", "agents.train.train_bc"}
    assert _imports(probe, "asp_gym.fake", top_level_only=True) == {"asp_gym", "asp_gym.grid"}
