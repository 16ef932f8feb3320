"""Parameter declarations of the flexcosim FMUs and the one validator (standard library only).

Each FMU's pure module declares its parameters once, as ``Parameter`` and ``CrossRule``
values; the FMU's variable table, its checks at initialisation and the modelDescription's
types, min/max and enumerations derive from them (docs/hosting.md). Shipped inside every FMU
as a top-level module; it knows nothing of FMI.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Iterable, Mapping
from typing import Any

INF = math.inf

#: The parameter types: FMI 2.0 type names (an Enumeration is set and read as an Integer).
TYPES = ("Real", "Integer", "Enumeration", "Boolean")


def format_number(value: object) -> str:
    """A number as a user writes it: 2 for 2.0, 0.1 for 0.1, inf for infinity."""
    if isinstance(value, bool):
        return str(int(value))
    if isinstance(value, float):
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        if value.is_integer() and abs(value) < 1e15:
            return str(int(value))
        return repr(value)
    return str(value)


class Parameter:
    """One parameter: name, type, unit, default, allowed range and meaning.

    The range is [minimum, maximum] with open or closed ends; Integer values must be
    integral (``odd``: and odd); an Enumeration takes the values 1..len(items), each item a
    (name, description) pair; a Boolean takes 0/1 or False/True. ``rule`` is the sentence an
    error gives (default: the interval).
    """

    __slots__ = ("default", "description", "items", "max_open", "maximum", "min_open", "minimum",
                 "name", "odd", "rule", "type", "unit")

    def __init__(self, name: str, default: float, unit: str, description: str, *,
                 type: str = "Real", minimum: float = -INF, maximum: float = INF,
                 min_open: bool = False, max_open: bool = False, odd: bool = False,
                 items: tuple[tuple[str, str], ...] = (), rule: str = "") -> None:
        if type not in TYPES:
            raise ValueError(f"parameter {name}: type {type!r} is not one of {TYPES}")
        if type == "Enumeration":
            minimum, maximum = 1, len(items)
        elif type == "Boolean":
            minimum, maximum = 0, 1
        self.name = name
        self.type = type
        self.default = default
        self.unit = unit
        self.description = description
        self.minimum = minimum
        self.maximum = maximum
        self.min_open = min_open
        self.max_open = max_open
        self.odd = odd
        self.items = items
        self.rule = rule

    @property
    def integral(self) -> bool:
        """True for Integer, Enumeration and Boolean parameters."""
        return self.type != "Real"

    @property
    def range_text(self) -> str:
        """The allowed range as text, e.g. "(0, inf)", "1..5" or "0 or 1"."""
        if self.type == "Boolean":
            return "0 or 1"
        if self.integral and math.isfinite(self.minimum) and math.isfinite(self.maximum):
            return f"{format_number(self.minimum)}..{format_number(self.maximum)}"
        lo = "(" if self.min_open or not math.isfinite(self.minimum) else "["
        hi = ")" if self.max_open or not math.isfinite(self.maximum) else "]"
        return f"{lo}{format_number(self.minimum)}, {format_number(self.maximum)}{hi}"

    def allowed(self) -> str:
        """What the parameter must be, in words (the rule, else the range)."""
        if self.rule:
            return self.rule
        if self.type == "Enumeration":
            names = ", ".join(f"{i} ({name})" for i, (name, _) in enumerate(self.items, 1))
            return f"{self.name} must be one of {names}"
        if self.integral:
            return f"{self.name} must be an integer in {self.range_text}"
        if math.isinf(self.minimum) and math.isinf(self.maximum):
            return f"{self.name} must be finite"
        return f"{self.name} must be in {self.range_text}"

    def problem(self, value: object) -> str | None:
        """The message for a bad value, or None if ``value`` is allowed."""
        x = _as_number(value)
        if x is None:
            return f"parameter {self.name} = {value!r} is not a number: {self.allowed()}"
        if not math.isfinite(x):
            return f"parameter {self.name} = {format_number(x)} is not finite: {self.allowed()}"
        bad = x < self.minimum or x > self.maximum
        bad = bad or (self.min_open and x == self.minimum) or (self.max_open and x == self.maximum)
        bad = bad or (self.integral and not x.is_integer())
        bad = bad or (self.odd and x.is_integer() and int(x) % 2 == 0)
        if bad:
            return f"parameter {self.name} = {format_number(x)} is out of range: {self.allowed()}"
        return None


class CrossRule:
    """A condition on several parameters, reported on the first name of ``names``.

    ``expression`` is the condition written once, in the small subset of Python that
    ``rule_functions`` and the native build's C translation (flexcosim/packaging/c_rules.py) both
    read: the parameters by name, the numbers and tuples of ``constants``, arithmetic,
    comparisons, ``and``/``or``/``not``, ``in`` a tuple, a tuple indexed by ``int(...)``, and
    ``abs``, ``max``, ``sqrt``, ``int``. ``check`` is derived from it, so the Python and the
    C builds of an FMU test the same condition (tests/test_native_fmus.py holds them equal).
    """

    __slots__ = ("check", "constants", "expression", "names", "text")

    def __init__(self, names: tuple[str, ...], expression: str, text: str,
                 constants: Mapping[str, Any] | None = None) -> None:
        self.names = names
        self.expression = expression
        self.constants = dict(constants or {})
        self.text = text
        code = compile(expression, f"<rule on {names[0]}>", "eval")
        scope = {"__builtins__": {}, **rule_functions(), **self.constants}

        def check(*numbers: float) -> bool:
            return bool(eval(code, scope, dict(zip(names, numbers))))  # the declaration's text

        self.check: Callable[..., bool] = check

    def problem(self, numbers: Mapping[str, float]) -> str | None:
        """The message if the rule fails for valid individual values, else None."""
        if any(name not in numbers for name in self.names):
            return None  # an individual problem is reported already
        if self.check(*(numbers[name] for name in self.names)):
            return None
        first, *others = self.names
        context = ", ".join(f"{name} = {format_number(numbers[name])}" for name in others)
        return (f"parameter {first} = {format_number(numbers[first])} is out of range: "
                f"{self.text} ({context})")


def rule_functions() -> dict[str, Callable[..., float]]:
    """The functions a rule's expression may call (each has a C twin in c_rules)."""
    return {"abs": abs, "max": max, "sqrt": math.sqrt, "int": int}


def enumeration(name: str, default: int, what: str,
                items: tuple[tuple[str, str], ...]) -> Parameter:
    """An Enumeration parameter (values 1..len(items)); the description lists the items."""
    listing = ", ".join(f"{i} = {text}" for i, (_, text) in enumerate(items, 1))
    return Parameter(name, default, "1", f"{what}: {listing}", type="Enumeration", items=items)


def positive(name: str, default: float, unit: str, description: str) -> Parameter:
    """A Real parameter that must be > 0."""
    return Parameter(name, default, unit, description, minimum=0.0, min_open=True,
                     rule=f"{name} must be > 0")


def nonnegative(name: str, default: float, unit: str, description: str) -> Parameter:
    """A Real parameter that must be >= 0."""
    return Parameter(name, default, unit, description, minimum=0.0, rule=f"{name} must be >= 0")


def _as_number(value: object) -> float | None:
    """value as a float, or None if it is not a real number (bools count as 0/1)."""
    try:
        return float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return None


def defaults(parameters: Iterable[Parameter]) -> dict[str, Any]:
    """name -> default value."""
    return {p.name: p.default for p in parameters}


def validate(parameters: tuple[Parameter, ...], values: Mapping[str, Any],
             rules: tuple[CrossRule, ...] = (), owner: str = "") -> list[str]:
    """One message per bad parameter, naming it, its value and what is allowed.

    Missing names take their defaults; a name not declared is an error (a misspelt gain would
    otherwise be ignored silently). An empty list means valid.
    """
    declared = {p.name: p for p in parameters}
    problems = [f"unknown parameter {name} = {format_number(value)}: not a {owner} parameter"
                for name, value in values.items() if name not in declared]
    numbers: dict[str, float] = {}
    for parameter in parameters:
        value = values.get(parameter.name, parameter.default)
        problem = parameter.problem(value)
        if problem:
            problems.append(problem)
        else:
            numbers[parameter.name] = float(value)
    problems.extend(p for p in (rule.problem(numbers) for rule in rules) if p)
    return problems


def checked_values(parameters: tuple[Parameter, ...], values: Mapping[str, Any],
                   rules: tuple[CrossRule, ...] = (), owner: str = "") -> dict[str, Any]:
    """The defaults updated with ``values``; ValueError listing every problem if invalid."""
    problems = validate(parameters, values, rules, owner)
    if problems:
        raise ValueError("; ".join(problems))
    return {**defaults(parameters), **values}


def parse_start(text: str, fmi_type: str) -> Any:
    """A start attribute of modelDescription.xml as the value of a variable of ``fmi_type``."""
    if fmi_type == "Real":
        return float(text)
    if fmi_type == "Boolean":
        return text in ("true", "1")
    return int(text)


def start_text(value: Any, fmi_type: str) -> str:
    """The start attribute that ``parse_start`` reads back as exactly ``value``."""
    if fmi_type == "Real":
        return repr(float(value))
    if fmi_type == "Boolean":
        return "true" if value else "false"
    return str(int(value))


#: The file of a pythonfmu FMU's resources/ folder holding its parameters' start values: the
#: start attributes of its modelDescription.xml, written by the build (every host extracts
#: resources/, not every one modelDescription.xml: docs/hosting.md#parameters-the-archives-carry).
START_VALUES_FILE = "start_values.json"


def start_values_text(starts: Mapping[str, str]) -> str:
    """START_VALUES_FILE's text: each parameter's start attribute, by name."""
    return json.dumps(dict(starts), indent=1, sort_keys=True) + "\n"


def read_start_values(text: str, kinds: Mapping[str, str]) -> dict[str, Any]:
    """The start values in START_VALUES_FILE's ``text`` of the parameters ``kinds`` (name ->
    FMI type); ValueError saying what is wrong (not JSON, a parameter missing or unknown, a
    start that is not a value of its type)."""
    try:
        starts = json.loads(text)
    except ValueError as error:
        raise ValueError(f"not JSON ({error})") from None
    if not isinstance(starts, dict):
        raise ValueError("not an object of start values by parameter name")
    missing = [name for name in kinds if name not in starts]
    unknown = [name for name in starts if name not in kinds]
    problems = [f"no start for {', '.join(missing)}"] if missing else []
    problems += [f"not parameters: {', '.join(unknown)}"] if unknown else []
    values = {}
    for name, kind in kinds.items():
        start = starts.get(name)
        value = _start_value(start, kind)
        if value is None and name in starts:
            problems.append(f"start of {name} is {start!r}, not a {kind} value")
        values[name] = value
    if problems:
        raise ValueError("; ".join(problems))
    return values


def _start_value(start: object, kind: str) -> Any:
    """``parse_start`` of ``start`` if it is the text of a ``kind`` value, else None."""
    if not isinstance(start, str) or (kind == "Boolean" and start not in ("true", "false", "1", "0")):
        return None
    try:
        return parse_start(start, kind)
    except ValueError:
        return None
