"""The code that runs inside the FMUs fixes its order of operations on every interpreter.

The native FMUs are bit-identical to the pythonfmu ones because both do the same operations
in the same order. Python's ``sum()`` adds floats with compensation from Python 3.12 (and
``math.fsum``, ``statistics`` and numpy have their own orders), so the modules of fmus/ use
explicit left-to-right loops instead (docs/model.md#integration-across-a-communication-step).
``make test-interpreters`` runs this file on each Python 3.10-3.13 the machine has.
"""

from __future__ import annotations

import ast
from pathlib import Path

import flexlink_dynamics as dyn
import pytest

FMU_SOURCES = Path(__file__).resolve().parents[2] / "fmus"

#: Calls whose float result depends on the interpreter or differs from a left-to-right loop.
REDUCTIONS = {"sum", "fsum", "sumprod", "hypot", "dist", "prod", "fmean"}
#: Modules with reductions of their own order.
FORBIDDEN_IMPORTS = {"statistics", "numpy", "decimal", "fractions"}


def _called_name(node: ast.Call) -> str | None:
    function = node.func
    if isinstance(function, ast.Name):
        return function.id
    return function.attr if isinstance(function, ast.Attribute) else None


def _reductions(path: Path) -> list[str]:
    """'file:line name' of every reduction call or forbidden import in one module."""
    found = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Call) and _called_name(node) in REDUCTIONS:
            found.append(f"{path.name}:{node.lineno} {_called_name(node)}()")
        names = [a.name for a in node.names] if isinstance(node, ast.Import) else \
            [node.module or ""] if isinstance(node, ast.ImportFrom) else []
        found += [f"{path.name}:{node.lineno} import {n}" for n in names
                  if n.split(".")[0] in FORBIDDEN_IMPORTS]
    return found


@pytest.mark.parametrize("path", sorted(FMU_SOURCES.glob("*/*.py")), ids=lambda p: p.name)
def test_fmu_modules_use_no_reduction_of_their_own_order(path: Path) -> None:
    assert _reductions(path) == []


def test_the_check_finds_each_kind(tmp_path: Path) -> None:
    """The check above can fail: a module with a sum(), a math.fsum() and a statistics import."""
    module = tmp_path / "model.py"
    module.write_text("import math\nimport statistics\n"
                      "def energy(v):\n    return sum(x * x for x in v) + math.fsum(v)\n")
    assert _reductions(module) == ["model.py:2 import statistics", "model.py:4 sum()",
                                   "model.py:4 fsum()"]


def test_dot_adds_left_to_right_on_this_interpreter() -> None:
    """1e16 + 1 rounds to 1e16, so left to right gives 0.0 where compensated summation (the
    sum() of Python 3.12 and later) and the exact sum give 1.0."""
    terms = [1e16, 1.0, -1e16]
    assert dyn.dot([1.0, 1.0, 1.0], terms) == 0.0
    assert dyn.dot(terms, [1.0, 1.0, 1.0]) == (1e16 + 1.0) - 1e16
