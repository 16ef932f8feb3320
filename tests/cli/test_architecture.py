"""The house keeps its shape (docs/architecture.md): packages import one way, no module imports
another in a cycle, and a project import inside a function is only a marked, deferred one."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[2] / "orchestrator" / "flexcosim"

#: The rooms from the ground up (docs/architecture.md#the-rooms): a room imports only rooms
#: below it. "base" is the package's own small modules, "api" the library, "cli" the command
#: line written on it, "top" the package's ``__init__`` and ``__main__``.
LAYERS = ("base", "system", "master", "analysis", "packaging", "runs", "studies", "figures", "paper",
          "api", "cli", "top")
BASE_MODULES = ("files", "messages", "cache", "models", "c_toolchain", "fmi_versions")
TOP_MODULES = ("__init__", "__main__")
#: How a deferred project import inside a function is marked, on the line above its block.
DEFERRED = "# deferred:"


def _modules() -> dict[str, Path]:
    names = {}
    for path in PACKAGE.rglob("*.py"):
        parts = list(path.relative_to(PACKAGE).with_suffix("").parts)
        if parts[-1] == "__init__" and len(parts) > 1:
            parts = parts[:-1]
        names[".".join(["flexcosim", *parts])] = path
    return names


MODULES = _modules()


def _room(module: str) -> str:
    parts = module.split(".")
    if len(parts) == 2:
        return "top" if parts[1] in TOP_MODULES else "base" if parts[1] in BASE_MODULES else parts[1]
    return parts[1]


def _imports(tree: ast.AST) -> list[tuple[ast.AST, str]]:
    """(node, imported module) of every import of a project module under ``tree``."""
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("flexcosim"):
            for alias in node.names:
                full = f"{node.module}.{alias.name}"
                found.append((node, full if full in MODULES else node.module))
        elif isinstance(node, ast.Import):
            found += [(node, a.name) for a in node.names if a.name.startswith("flexcosim")]
    return found


def _type_only(tree: ast.Module) -> set[ast.AST]:
    """Imports under ``if TYPE_CHECKING:``, which never run."""
    return {n for block in tree.body if isinstance(block, ast.If)
            and getattr(block.test, "id", "") == "TYPE_CHECKING" for n in ast.walk(block)}


def _graph(type_only: bool = False) -> dict[str, set[str]]:
    """Module -> the project modules it imports (``type_only``: those under TYPE_CHECKING too)."""
    graph = {}
    for module, path in MODULES.items():
        tree = ast.parse(path.read_text())
        skip = set() if type_only else _type_only(tree)
        graph[module] = {target for node, target in _imports(tree)
                         if node not in skip and target in MODULES and target != module}
    return graph


def _wrong_way(graph: dict[str, set[str]]) -> list[str]:
    return [f"{module} imports {target}" for module, targets in sorted(graph.items())
            for target in sorted(targets) if LAYERS.index(_room(target)) > LAYERS.index(_room(module))]


def _cycle(graph: dict[str, set[str]]) -> list[str]:
    """One import cycle of ``graph`` (its modules in order), or []."""
    state: dict[str, str] = {}

    def visit(module: str, path: list[str]) -> list[str]:
        state[module] = "open"
        for target in sorted(graph.get(module, ())):
            if state.get(target) == "open":
                return [*path[path.index(target):], module, target] if target in path else [module, target]
            found = visit(target, [*path, module]) if target not in state else []
            if found:
                return found
        state[module] = "done"
        return []

    for module in sorted(graph):
        found = visit(module, []) if module not in state else []
        if found:
            return found
    return []


def test_rooms_import_only_the_rooms_below_them() -> None:
    assert not _wrong_way(_graph(type_only=True))


def test_no_module_imports_itself_through_others() -> None:
    """Not even through an import for type checking only: the types then live below both."""
    assert not _cycle(_graph(type_only=True))


def _import_runs(function: ast.AST) -> list[list[ast.stmt]]:
    """Runs of consecutive import statements in the statement lists under ``function``."""
    runs = []
    for node in ast.walk(function):
        for field in ("body", "orelse", "finalbody", "handlers"):
            statements = getattr(node, field, None)
            if not isinstance(statements, list):
                continue
            run: list[ast.stmt] = []
            for statement in [*statements, None]:
                if isinstance(statement, (ast.Import, ast.ImportFrom)):
                    run.append(statement)
                    continue
                if run:
                    runs.append(run)
                run = []
    return runs


@pytest.mark.parametrize("module", sorted(MODULES))
def test_imports_inside_functions_are_marked_deferred(module: str) -> None:
    source = MODULES[module].read_text()
    lines, tree = source.splitlines(), ast.parse(source)
    unmarked = []
    for function in ast.walk(tree):
        if not isinstance(function, (ast.FunctionDef, ast.AsyncFunctionDef)):
            continue
        for run in _import_runs(function):
            project = [target for statement in run for _, target in _imports(statement)]
            if project and not lines[run[0].lineno - 2].strip().startswith(DEFERRED):
                unmarked.append(f"line {run[0].lineno}: {lines[run[0].lineno - 1].strip()}")
    assert not unmarked, sorted(set(unmarked))


def test_the_checks_see_a_cycle_and_a_wrong_way_import() -> None:
    """The checks above on made-up graphs, so that they cannot pass by seeing nothing."""
    assert len(_graph()) == len(MODULES) > 40
    assert _graph(type_only=True)["flexcosim.api.running"] > _graph()["flexcosim.api.running"]
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b"}, "b": set()}) == []
    assert _wrong_way({"flexcosim.master.execution": {"flexcosim.cli.main"}}) == [
        "flexcosim.master.execution imports flexcosim.cli.main"]
    assert _room("flexcosim.files") == "base" and _room("flexcosim.api") == "api"
    assert _room("flexcosim.api.running") == "api" and _room("flexcosim.__main__") == "top"
    tree = ast.parse("from flexcosim.master.execution import Master\nimport flexcosim.system.ssp\n")
    assert [t for _, t in _imports(tree)] == ["flexcosim.master.execution", "flexcosim.system.ssp"]
