"""The cross-parameter rules of the models as C, translated from their one Python expression.

Every ``CrossRule`` of the pure modules carries its condition as an expression in a small
subset of Python (fmus/common/flexcosim_parameters.py); the Python FMUs evaluate it, and the
native build translates it here into the body of ``generated_cross_rule_holds`` in
model_config.h, which the C model files call. A rule outside the subset stops the build with
its text, so no rule can exist in one build only. Same operations in the same order as
Python's evaluation (a chained comparison evaluates its middle operand twice in C, with the
same result), so the two builds agree bit for bit (docs/hosting.md#native-fmus).
"""

from __future__ import annotations

import ast
import math
from collections.abc import Mapping, Sequence
from typing import Any

_COMPARE = {ast.Lt: "<", ast.LtE: "<=", ast.Gt: ">", ast.GtE: ">=", ast.Eq: "==", ast.NotEq: "!="}
_ARITHMETIC = {ast.Add: "+", ast.Sub: "-", ast.Mult: "*", ast.Div: "/"}
_FUNCTIONS = {"abs": "fabs", "max": "rule_max", "sqrt": "sqrt"}


class RuleTranslationError(ValueError):
    """An expression outside the subset the C translation knows."""


def c_number(value: float) -> str:
    """An exact C double literal."""
    if value == math.inf:
        return "INFINITY"
    if value == -math.inf:
        return "-INFINITY"
    return float(value).hex()


class _Translator:
    def __init__(self, names: Sequence[str], constants: Mapping[str, Any], expression: str):
        self.names, self.constants, self.expression = set(names), constants, expression

    def fail(self, node: ast.AST, what: str) -> RuleTranslationError:
        return RuleTranslationError(f"rule '{self.expression}': {what} "
                                    f"({ast.unparse(node)}) has no C translation")

    def truth(self, node: ast.AST) -> str:
        """node in a Boolean context: as Python's truth of a number."""
        if isinstance(node, (ast.Compare, ast.BoolOp)) or (
                isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.Not)):
            return self.value(node)
        return f"({self.value(node)} != 0.0)"

    def value(self, node: ast.AST) -> str:
        method = getattr(self, f"_{type(node).__name__}", None)
        if method is None:
            raise self.fail(node, type(node).__name__)
        return method(node)

    def _BoolOp(self, node: ast.BoolOp) -> str:
        joint = " && " if isinstance(node.op, ast.And) else " || "
        return "(" + joint.join(self.truth(v) for v in node.values) + ")"

    def _UnaryOp(self, node: ast.UnaryOp) -> str:
        if isinstance(node.op, ast.Not):
            return f"(!{self.truth(node.operand)})"
        if isinstance(node.op, ast.USub):
            return f"(-{self.value(node.operand)})"
        raise self.fail(node, "this unary operator")

    def _Compare(self, node: ast.Compare) -> str:
        parts, left = [], node.left
        for op, right in zip(node.ops, node.comparators):
            if isinstance(op, (ast.In, ast.NotIn)):
                items = self.items(right)
                member = " || ".join(f"{self.value(left)} == {c_number(x)}" for x in items)
                member = f"({member or '0'})"
                parts.append(member if isinstance(op, ast.In) else f"(!{member})")
            elif type(op) in _COMPARE:
                parts.append(f"{self.value(left)} {_COMPARE[type(op)]} {self.value(right)}")
            else:
                raise self.fail(node, "this comparison")
            left = right
        return "(" + " && ".join(parts) + ")"

    def items(self, node: ast.AST) -> tuple[float, ...]:
        if isinstance(node, ast.Name) and isinstance(self.constants.get(node.id), tuple):
            return tuple(float(x) for x in self.constants[node.id])
        if isinstance(node, ast.Tuple):
            return tuple(float(ast.literal_eval(e)) for e in node.elts)
        raise self.fail(node, "membership in something other than a tuple")

    def _BinOp(self, node: ast.BinOp) -> str:
        left, right = self.value(node.left), self.value(node.right)
        if isinstance(node.op, ast.Pow):
            return f"pow({left}, (double)({right}))"
        if type(node.op) not in _ARITHMETIC:
            raise self.fail(node, "this operator")
        return f"({left} {_ARITHMETIC[type(node.op)]} {right})"

    def _Call(self, node: ast.Call) -> str:
        if not isinstance(node.func, ast.Name) or node.keywords:
            raise self.fail(node, "this call")
        args = [self.value(a) for a in node.args]
        if node.func.id == "int" and len(args) == 1:
            return f"((int)({args[0]}))"
        if node.func.id in _FUNCTIONS and len(args) == (2 if node.func.id == "max" else 1):
            return f"{_FUNCTIONS[node.func.id]}({', '.join(args)})"
        raise self.fail(node, f"the function {node.func.id}")

    def _Subscript(self, node: ast.Subscript) -> str:
        if not (isinstance(node.value, ast.Name)
                and isinstance(self.constants.get(node.value.id), tuple)):
            raise self.fail(node, "indexing something other than a tuple constant")
        table = ", ".join(c_number(x) for x in self.constants[node.value.id])
        return f"((const double[]){{{table}}})[(int)({self.value(node.slice)})]"

    def _Name(self, node: ast.Name) -> str:
        if node.id in self.names:
            return f"numbers[VR_{node.id}]"
        value = self.constants.get(node.id)
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return c_number(value)
        raise self.fail(node, f"the name {node.id}")

    def _Constant(self, node: ast.Constant) -> str:
        if isinstance(node.value, (int, float)) and not isinstance(node.value, bool):
            return c_number(node.value)
        raise self.fail(node, "this constant")


def c_condition(names: Sequence[str], expression: str, constants: Mapping[str, Any]) -> str:
    """The rule's condition as a C expression on ``numbers[VR_<name>]`` (true when it holds)."""
    tree = ast.parse(expression, mode="eval")
    return _Translator(names, constants, expression).truth(tree.body)


def cross_rule_function(rules: Sequence[Any]) -> list[str]:
    """model_config.h lines of ``generated_cross_rule_holds(first_vr, numbers)``: 1 or 0 for
    the rule reported on first_vr, -1 when there is none (the glue's model_cross_rule_holds)."""
    lines = ["#include <math.h>", "",
             "static inline double rule_max(double a, double b) { return b > a ? b : a; }", "",
             "static inline int generated_cross_rule_holds(int first_vr, const double *numbers) {",
             "    (void)first_vr;", "    (void)numbers;"]
    for rule in rules:
        condition = c_condition(rule.names, rule.expression, rule.constants)
        comment = rule.expression.replace("*/", "* /")
        lines += [f"    if (first_vr == VR_{rule.names[0]}) /* {comment} */",
                  f"        return {condition};"]
    lines += ["    return -1;", "}", ""]
    return lines
