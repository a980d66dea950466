"""One-way layering: the env layer never names the algorithms layer, and no package has an import cycle.

The import graph is built from the source (every ``import`` and ``from ... import`` statement,
at module level, inside functions and under ``TYPE_CHECKING`` alike, plus
``importlib.import_module("constant")`` calls), so a cycle hidden in a function body counts.
Importing ``a.b.c`` also runs the ``__init__`` of ``a.b`` and ``a`` unless the importer lives in
them, so those packages are edges too.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
ENV_LAYER = "dmloco_gym"
ALGORITHMS_LAYER = "dmloco_algos"
PACKAGES = (ENV_LAYER, ALGORITHMS_LAYER)


def _module_files(package: str) -> dict[str, Path]:
    """Dotted module name -> source file, for every module of ``package`` (packages by their ``__init__``)."""
    modules = {}
    for path in sorted((ROOT / package).rglob("*.py")):
        parts = path.relative_to(ROOT).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        modules[".".join(parts)] = path
    return modules


MODULES: dict[str, Path] = {name: path for package in PACKAGES for name, path in _module_files(package).items()}


def _is_package(module: str) -> bool:
    return MODULES[module].name == "__init__.py"


def _ancestors(module: str) -> list[str]:
    parts = module.split(".")
    return [".".join(parts[:i]) for i in range(1, len(parts))]


def _known(name: str) -> str | None:
    """The deepest module of ours that ``name`` (dotted) refers to, or ``None``."""
    parts = name.split(".")
    for i in range(len(parts), 0, -1):
        candidate = ".".join(parts[:i])
        if candidate in MODULES:
            return candidate
    return None


def _imported_names(module: str) -> list[str]:
    """Every dotted name ``module`` imports, wherever the statement is."""
    tree = ast.parse(MODULES[module].read_text(), filename=str(MODULES[module]))
    here = module if _is_package(module) else module.rpartition(".")[0]
    names = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names += [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = here.split(".")[: len(here.split(".")) - node.level + 1]
                base = ".".join(anchor + ([base] if base else []))
            names += [f"{base}.{alias.name}" for alias in node.names]
        elif isinstance(node, ast.Call) and _is_import_module(node.func):
            if node.args and isinstance(node.args[0], ast.Constant) and isinstance(node.args[0].value, str):
                names.append(node.args[0].value)
    return names


def _is_import_module(func: ast.expr) -> bool:
    return (isinstance(func, ast.Name) and func.id == "import_module") or (
        isinstance(func, ast.Attribute) and func.attr == "import_module"
    )


def import_graph() -> dict[str, set[str]]:
    """Module -> the modules of ours that importing it runs (targets and their not-yet-imported packages)."""
    graph: dict[str, set[str]] = {}
    for module in MODULES:
        mine = set(_ancestors(module))
        edges = set()
        for name in _imported_names(module):
            target = _known(name)
            if target is None or target == module:
                continue
            edges.add(target)
            edges.update(a for a in _ancestors(target) if a not in mine and a != module)
        graph[module] = edges
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(node: str) -> None:
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for other in sorted(graph.get(node, ())):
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
    return found


def _describe(found: list[list[str]], graph: dict[str, set[str]]) -> str:
    lines = []
    for component in found:
        members = set(component)
        edges = [f"{a} -> {b}" for a in component for b in sorted(graph[a] & members)]
        lines.append("cycle among " + ", ".join(component) + ":\n    " + "\n    ".join(edges))
    return "\n".join(lines)


def test_env_layer_never_names_the_algorithms_layer():
    offenders = [
        str(path.relative_to(ROOT))
        for path in sorted((ROOT / ENV_LAYER).rglob("*"))
        if path.is_file() and "__pycache__" not in path.parts and ALGORITHMS_LAYER.encode() in path.read_bytes()
    ]
    assert not offenders, f"{ALGORITHMS_LAYER!r} is named in the env layer: {offenders}"


def test_importing_the_env_layer_loads_nothing_of_the_algorithms_layer():
    modules = sorted(name for name in MODULES if name.split(".")[0] == ENV_LAYER)
    script = "\n".join(
        [
            "import importlib, sys",
            f"for name in {modules!r}:",
            "    importlib.import_module(name)",
            f"print(sorted(m for m in sys.modules if m.split('.')[0] == {ALGORITHMS_LAYER!r}))",
        ]
    )
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip().splitlines()[-1] == "[]", f"the env layer imported: {result.stdout}"


def test_the_graph_sees_function_level_and_relative_imports(tmp_path):
    graph = import_graph()
    assert "dmloco_gym.envs.core" in graph["dmloco_gym.envs.aliengo_env"]
    assert "dmloco_gym.rendering" in graph["dmloco_gym.envs.vector"]  # imported inside render()
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert cycles({"a": {"b"}, "b": set()}) == []


@pytest.mark.parametrize("package", [ENV_LAYER, None], ids=[ENV_LAYER, "both-packages"])
def test_no_import_cycles(package):
    graph = import_graph()
    if package is not None:
        graph = {
            module: {t for t in targets if t.split(".")[0] == package}
            for module, targets in graph.items()
            if module.split(".")[0] == package
        }
    found = cycles(graph)
    assert not found, _describe(found, graph)


def test_the_env_layer_imports_nothing_above_it():
    graph = import_graph()
    upward = {
        module: sorted(t for t in targets if t.split(".")[0] == ALGORITHMS_LAYER)
        for module, targets in graph.items()
        if module.split(".")[0] == ENV_LAYER
    }
    assert not any(upward.values()), {module: targets for module, targets in upward.items() if targets}
