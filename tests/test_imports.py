"""The package's imports flow one way: no circle between subpackages, the data layer
never reaches into the simulation, and the real-time assistance never loads torch.

Imports are read from the source (``ast``), so those under ``if TYPE_CHECKING:`` and
inside functions count as much as module-level ones.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

import teleguide

ROOT = Path(teleguide.__file__).parent


def _module_name(path: Path) -> str:
    parts = ["teleguide", *path.relative_to(ROOT).with_suffix("").parts]
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports_of(path: Path) -> set[str]:
    """Every module ``path`` imports, absolute, wherever the import statement is."""
    name = _module_name(path)
    # Relative imports start from the module's package (an __init__ is its own).
    package = (name if path.name == "__init__.py" else name.rpartition(".")[0]).split(".")
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - node.level + 1]
                module = ".".join([*base, node.module] if node.module else base)
            else:
                module = node.module or ""
            found.add(module)
            # ``from teleguide.data import schema`` imports the submodule too.
            found.update(f"{module}.{alias.name}" for alias in node.names)
    return found


def unit(module: str) -> str | None:
    """The subpackage (or top-level module) of ``teleguide`` a module belongs to."""
    parts = module.split(".")
    return parts[1] if parts[0] == "teleguide" and len(parts) > 1 else None


def subpackage_graph() -> dict[str, set[str]]:
    """Subpackage -> the other subpackages it imports."""
    graph: dict[str, set[str]] = {}
    for path in ROOT.rglob("*.py"):
        source = unit(_module_name(path))
        if source is None:
            continue
        targets = {u for m in imports_of(path) if (u := unit(m)) is not None} - {source}
        real = {t for t in targets if (ROOT / t).is_dir() or (ROOT / f"{t}.py").is_file()}
        graph.setdefault(source, set()).update(real)
    return graph


def circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one node (Tarjan), sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(node: str) -> None:
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for other in graph.get(node, ()):
            if other not in index:
                visit(other)
                low[node] = min(low[node], low[other])
            elif other in on_stack:
                low[node] = min(low[node], index[other])
        if low[node] == index[node]:
            component = []
            while True:
                member = stack.pop()
                on_stack.discard(member)
                component.append(member)
                if member == node:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for node in sorted(graph):
        if node not in index:
            visit(node)
    return sorted(found)


def test_the_circle_finder_finds_circles():
    assert circles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert circles({"a": {"b"}, "b": set(), "c": {"b"}}) == []


def test_the_import_reader_sees_type_checking_and_relative_imports(tmp_path, monkeypatch):
    package = tmp_path / "teleguide" / "data"
    package.mkdir(parents=True)
    module = package / "thing.py"
    module.write_text(
        "from typing import TYPE_CHECKING\n"
        "from . import schema\n"
        "if TYPE_CHECKING:\n"
        "    from teleguide.sim.rollout import Episode\n"
    )
    monkeypatch.setattr(sys.modules[__name__], "ROOT", tmp_path / "teleguide")
    found = imports_of(module)
    assert "teleguide.sim.rollout" in found and "teleguide.data.schema" in found


def test_no_circle_between_subpackages():
    assert circles(subpackage_graph()) == []


@pytest.mark.parametrize("low", ["data", "arms", "errors", "robot", "assist"])
def test_lower_layers_never_import_the_simulation(low):
    assert "sim" not in subpackage_graph().get(low, set())


def test_assistance_never_imports_torch_even_transitively():
    code = (
        "import sys, teleguide.assist.guidance, teleguide.assist.model, teleguide.learn.export\n"
        "sys.exit(1 if 'torch' in sys.modules else 0)\n"
    )
    assert subprocess.run([sys.executable, "-c", code], timeout=120).returncode == 0
    for path in (ROOT / "assist").rglob("*.py"):
        assert not any(m == "torch" or m.startswith("torch.") for m in imports_of(path)), path
