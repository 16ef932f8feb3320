"""The system model: components (FMU instances), connections and parameter values.

One in-memory description of a co-simulation system, whatever it came from: an SSP 1.0 file
(flexcosim.system.ssp reads and writes it) or Python code (this module's ``System`` API, for users
who do not write XML). The master algorithms take a ``System`` and nothing else. The check of
a system against its FMUs (``check_system``) is here too, shared by the SSP reader and the
master (docs/cosimulation.md).

Example::

    system = System("example1")
    system.add_component("reference", "build/fmus/ReferenceGenerator.fmu")
    system.add_component("controller", "build/fmus/NesoAtsmcController.fmu", step_multiple=5)
    system.add_component("plant", "build/fmus/FlexibleLinkPlant.fmu", {"m_tip": 0.05})
    system.connect("reference.r", "controller.r")
    system.connect("plant.theta", "controller.y")
    system.connect("controller.u", "plant.tau")
    system.step_size, system.stop_time = 1e-3, 20.0
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

ParameterValue = float | int | bool | str


class SystemDefinitionError(ValueError):
    """A system that cannot run: the message names the component, variable or file."""


@dataclass
class Component:
    """One FMU instance in the system.

    ``step_multiple``: the component is stepped every ``step_multiple`` base steps (multi-rate;
    e.g. 5 for a controller sampled at 5 ms over a 1 ms base step). ``implementation``: an
    in-process component (a Python object with ``do_step(t, h)``) that runs in place of the
    FMU, whose variables are then ``interface`` (the replaced FMU's connectors the object has;
    ``fmu`` stays the replaced FMU: docs/cosimulation.md#bring-your-own-controller).
    """

    name: str
    fmu: Path
    parameters: dict[str, ParameterValue] = field(default_factory=dict)
    step_multiple: int = 1
    implementation: object | None = None
    interface: dict[str, ModelVariable] | None = None


@dataclass(frozen=True)
class Connection:
    """A signal from an output of one component to an input of another."""

    start_component: str
    start_variable: str
    end_component: str
    end_variable: str

    def __str__(self) -> str:
        return (f"{self.start_component}.{self.start_variable} -> "
                f"{self.end_component}.{self.end_variable}")


def parse_value(text: str) -> ParameterValue:
    """A parameter value written on a command line: int, float, true/false, or the string
    (digits grouped with underscores stay a string: ``float('0_1')`` would read 1.0)."""
    for convert in (int, float) if "_" not in text else ():
        try:
            return convert(text)
        except ValueError:
            pass
    if text.lower() in ("true", "false"):
        return text.lower() == "true"
    return text


def split_reference(reference: str) -> tuple[str, str]:
    """'plant.theta' -> ('plant', 'theta'); the variable part may itself contain dots."""
    component, sep, variable = reference.partition(".")
    if not sep or not component or not variable:
        raise SystemDefinitionError(f"'{reference}' is not of the form component.variable")
    return component, variable


@dataclass(frozen=True)
class PowerBondPort:
    """One side of a power bond: a component's effort (a torque) and flow (a velocity)
    variables, whose product is the power that side sees."""

    component: str
    effort: str
    flow: str


@dataclass(frozen=True)
class PowerBond:
    """Two ports that exchange one power (libcosim's ecco controls the step on the residual
    of the two sides' powers; docs/cosimulation.md#power-bonds)."""

    name: str
    ports: tuple[PowerBondPort, PowerBondPort]


@dataclass
class System:
    """Components, connections and the default experiment of a co-simulation system."""

    name: str = "system"
    components: dict[str, Component] = field(default_factory=dict)
    connections: list[Connection] = field(default_factory=list)
    start_time: float = 0.0
    stop_time: float | None = None
    step_size: float | None = None
    source: Path | None = None  # the .ssp/.ssd it was read from, for messages
    power_bonds: list[PowerBond] = field(default_factory=list)  # for libcosim's ecco

    def add_component(self, name: str, fmu: str | Path,
                      parameters: dict[str, ParameterValue] | None = None,
                      step_multiple: int = 1) -> Component:
        """Add an FMU instance called ``name``; returns it."""
        if name in self.components:
            raise SystemDefinitionError(f"component '{name}' is defined twice")
        if not isinstance(step_multiple, int) or step_multiple < 1:
            raise SystemDefinitionError(f"component '{name}': step_multiple must be an integer >= 1")
        component = Component(name, Path(fmu), dict(parameters or {}), step_multiple)
        self.components[name] = component
        return component

    def connect(self, start: str, end: str) -> Connection:
        """Connect output ``start`` ('component.variable') to input ``end``."""
        start_component, start_variable = split_reference(start)
        end_component, end_variable = split_reference(end)
        for component in (start_component, end_component):
            if component not in self.components:
                raise SystemDefinitionError(f"connection {start} -> {end}: unknown component '{component}'")
        connection = Connection(start_component, start_variable, end_component, end_variable)
        self.connections.append(connection)
        return connection

    def set_parameter(self, reference: str, value: ParameterValue) -> None:
        """Set a start value, e.g. ``set_parameter('plant.m_tip', 0.05)``."""
        component, variable = split_reference(reference)
        if component not in self.components:
            raise SystemDefinitionError(f"parameter {reference}: unknown component '{component}'")
        self.components[component].parameters[variable] = value


def integer_multiple(value: float, base: float, what: str) -> int:
    """``value / base`` as an integer >= 1 if it is one within 1e-9 (relative), else an error.

    ``what`` names the quantity in the one-line message, e.g. "--output-interval 0.0015".
    """
    ratio = value / base
    multiple = round(ratio) if math.isfinite(ratio) else 0
    if multiple < 1 or abs(ratio - multiple) > 1e-9 * max(1.0, ratio):
        raise SystemDefinitionError(f"{what} is not an integer multiple (>= 1) of {base:g} s")
    return multiple


class ModelVariable(Protocol):
    """What the system check needs of an FMU variable (FMPy's ScalarVariable has it)."""

    name: str
    type: str          # Real, Integer, Enumeration, Boolean, String
    causality: str
    variability: str


#: the causalities a parameter value may be set on
SETTABLE_CAUSALITIES = ("parameter", "input")

#: where a problem is: ("connection", index in system.connections) or ("parameter", component,
#: variable); a caller that knows file and line turns it into its own error
ProblemKey = tuple[str, int] | tuple[str, str, str]


def _default_error(key: ProblemKey, message: str) -> Exception:
    return SystemDefinitionError(message)


#: The range of an fmi2Integer (a C int).
FMI_INTEGER_MIN, FMI_INTEGER_MAX = -(2 ** 31), 2 ** 31 - 1


def coerce_value(value: ParameterValue, variable: ModelVariable) -> ParameterValue:
    """``value`` converted to the FMU variable's type, or ValueError if it does not fit.

    An int is accepted for a Real when a double holds it; a float for an Integer only when
    integral, and an Integer only within fmi2Integer's range. bool is kept apart from numbers:
    True for a Real is almost surely a mistake. An Enumeration takes its integer or an item
    name (set through fmi2SetInteger, FMI 2.0).
    """
    if variable.type == "Enumeration" and isinstance(value, str):
        return _enumeration_value(value, variable)
    kind = "Integer" if variable.type == "Enumeration" else variable.type
    if kind == "Real" and isinstance(value, int | float) and not isinstance(value, bool):
        if isinstance(value, int) and abs(value) > 2.0 ** 1023:
            raise ValueError(f"is Real in the FMU, and {value} is beyond a double")
        return float(value)
    if kind == "Integer" and not isinstance(value, bool):
        if isinstance(value, float) and value.is_integer():
            value = int(value)
        if isinstance(value, int):
            if not FMI_INTEGER_MIN <= value <= FMI_INTEGER_MAX:
                raise ValueError(f"is {variable.type} in the FMU, and {value:.6g} does not fit an "
                                 f"fmi2Integer ({FMI_INTEGER_MIN} to {FMI_INTEGER_MAX})")
            return value
    if kind == "Boolean" and isinstance(value, bool):
        return value
    if kind == "String" and isinstance(value, str):
        return value
    raise ValueError(f"is {variable.type} in the FMU, but the value {value!r} is "
                     f"{value_type_name(value)}")


def enumeration_items(variable: object) -> tuple[tuple[str, int], ...]:
    """(name, value) of an Enumeration's items: ``variable.items`` if it has them, else from
    FMPy's ``declaredType``; empty for other types."""
    items = getattr(variable, "items", None)
    if items is not None:
        return tuple(items)
    declared = getattr(variable, "declaredType", None)
    return tuple((item.name, int(item.value)) for item in getattr(declared, "items", None) or ())


def _enumeration_value(text: str, variable: ModelVariable) -> int:
    """An enumeration item given by name (or by its integer value written as text)."""
    items = dict(enumeration_items(variable))
    if text.strip() in items:
        return items[text.strip()]
    if text.strip().lstrip("+-").isdigit():
        return int(text)
    allowed = ", ".join(f"{name} ({value})" for name, value in items.items()) or "none declared"
    raise ValueError(f"is an Enumeration in the FMU, and {text!r} is not one of its items: "
                     f"{allowed}")


def declared_range(variable: object) -> tuple[float, float]:
    """The [min, max] an FMU declares for a variable (FMPy keeps them as text, FmuVariable as
    numbers); -inf and inf where it declares none."""
    low, high = getattr(variable, "min", None), getattr(variable, "max", None)
    return (-math.inf if low is None else float(low), math.inf if high is None else float(high))


def range_text(low: float, high: float) -> str:
    """A declared range in words: '1 to 3', '> 0' (min 5e-324, the smallest double, is how
    an open bound at zero is declared), '>= 0', '<= 1', 'any value'."""
    low_text = "> 0" if low == 5e-324 else f">= {low:g}"
    if math.isinf(low) and math.isinf(high):
        return "any value"
    if math.isinf(high):
        return low_text
    if math.isinf(low):
        return f"<= {high:g}"
    return f"{low_text} and <= {high:g}" if low == 5e-324 else f"{low:g} to {high:g}"


def out_of_range(value: ParameterValue, variable: ModelVariable) -> str | None:
    """None when ``value`` lies within the variable's declared [min, max] (or is not a
    number), else the reason in words, naming the variable, the value and the range."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        return None
    low, high = declared_range(variable)
    if low <= value <= high:
        return None
    return (f"{variable.name} = {value!r} is outside the range its FMU declares "
            f"({range_text(low, high)})")


def value_type_name(value: object) -> str:
    """The FMI type a Python value is written as (bool before int: True is not 1 here)."""
    for kind, name in ((bool, "Boolean"), (int, "Integer"), (float, "Real"), (str, "String")):
        if isinstance(value, kind):
            return name
    return type(value).__name__


def check_connections(system: System, variables: Mapping[str, Mapping[str, ModelVariable]],
                      error: Callable[[ProblemKey, str], Exception] = _default_error) -> None:
    """Every connection joins an existing output to an existing input of the same type, and
    no input is driven twice. ``variables[component][name]``: the FMU's variables."""
    driven: dict[tuple[str, str], Connection] = {}
    for index, connection in enumerate(system.connections):
        key: ProblemKey = ("connection", index)
        ends = (("start", "output", connection.start_component, connection.start_variable),
                ("end", "input", connection.end_component, connection.end_variable))
        found = []
        for side, wanted, component, name in ends:
            variable = variables[component].get(name)
            if variable is None:
                raise error(key, f"connection {connection}: {system.components[component].fmu.name} "
                                 f"('{component}') has no variable '{name}'")
            if variable.causality != wanted:
                raise error(key, f"connection {connection}: '{component}.{name}' has causality "
                                 f"'{variable.causality}', a connection {side} must be an {wanted}")
            found.append(variable)
        if found[0].type != found[1].type:
            raise error(key, f"connection {connection}: connects a {found[0].type} to a {found[1].type}")
        target = (connection.end_component, connection.end_variable)
        if target in driven:
            raise error(key, f"connection {connection}: input '{target[0]}.{target[1]}' is already "
                             f"driven by {driven[target]}")
        driven[target] = connection


def checked_parameters(system: System, variables: Mapping[str, Mapping[str, ModelVariable]],
                       error: Callable[[ProblemKey, str], Exception] = _default_error
                       ) -> dict[str, dict[str, ParameterValue]]:
    """Every parameter value names a settable variable (causality parameter or input, not
    constant; initial="exact" alone does not make a variable settable) and fits its type.

    Returns the values converted to the variables' types, per component; ``system`` is not
    changed.
    """
    converted: dict[str, dict[str, ParameterValue]] = {}
    for name, component in system.components.items():
        converted[name] = {}
        for variable_name, value in component.parameters.items():
            key: ProblemKey = ("parameter", name, variable_name)
            what = f"parameter '{name}.{variable_name}'"
            variable = variables[name].get(variable_name)
            if variable is None:
                raise error(key, f"{what}: {component.fmu.name} has no variable '{variable_name}'")
            if variable.causality not in SETTABLE_CAUSALITIES or variable.variability == "constant":
                raise error(key, f"{what}: the FMU variable has causality '{variable.causality}' "
                                 f"and variability '{variable.variability}', it cannot be set "
                                 "(parameters and inputs can)")
            try:
                converted[name][variable_name] = coerce_value(value, variable)
            except ValueError as mismatch:
                raise error(key, f"{what} {mismatch}") from None
    return converted


def check_system(system: System, variables: Mapping[str, Mapping[str, ModelVariable]],
                 error: Callable[[ProblemKey, str], Exception] = _default_error
                 ) -> dict[str, dict[str, ParameterValue]]:
    """The check of a system against its FMUs shared by the SSP reader and the master:
    connections (``check_connections``) then parameters (``checked_parameters``, whose
    converted values it returns). ``error(key, message)`` makes the exception to raise
    (default: SystemDefinitionError(message)); the reader uses it to add file and line."""
    check_connections(system, variables, error)
    return checked_parameters(system, variables, error)


# -- bring your own component (docs/cosimulation.md#bring-your-own-controller) ----------------
#: the variabilities of a signal a connection carries
SIGNAL_VARIABILITIES = ("continuous", "discrete")


@dataclass(frozen=True)
class Replacement:
    """What ``replace_component`` did: the component, what runs in its place (an FMU's file
    name or an object's type), and the archive's parameter values for it kept (names of
    parameters of the new component) and dropped (names it lacks)."""

    component: str
    source: str
    kept: tuple[str, ...] = ()
    dropped: tuple[str, ...] = ()

    def note(self) -> str:
        """One line for the run's summary: what replaced what, which values were dropped."""
        text = f"{self.component}: replaced by {self.source}"
        if self.dropped:
            text += (f"; {len(self.dropped)} parameter value(s) bound to it dropped ({self.source} "
                     f"has no such parameter): {', '.join(self.dropped)}")
        if self.kept:
            text += f"; kept: {', '.join(self.kept)}"
        return text


def _connectors_of(system: System, name: str) -> list[tuple[str, str, Connection]]:
    """(variable, causality it needs, connection) of every connection end at ``name``."""
    ends = []
    for connection in system.connections:
        if connection.start_component == name:
            ends.append((connection.start_variable, "output", connection))
        if connection.end_component == name:
            ends.append((connection.end_variable, "input", connection))
    return ends


def check_replacement(system: System, name: str, source: str,
                      old: Mapping[str, ModelVariable], new: Mapping[str, ModelVariable]) -> None:
    """Refuse, in one line naming the component, the variable and what was expected, a
    component ``new`` (called ``source`` in messages) that does not fit the connections of
    the component ``name`` whose variables are ``old``: every connected variable exists with
    the causality of its end, the type and unit of the replaced one (a new variable without a
    unit is taken as it is), and is a signal (an input stays continuous where it was)."""
    for variable, wanted, connection in _connectors_of(system, name):
        what = f"replacing '{name}' by {source}: '{name}.{variable}'"
        found, expected = new.get(variable), old.get(variable)
        if found is None:
            raise SystemDefinitionError(f"{what} is missing (the connection {connection} needs "
                                        f"an {wanted})")
        if found.causality != wanted:
            raise SystemDefinitionError(f"{what} has causality '{found.causality}', expected "
                                        f"'{wanted}' (the connection {connection})")
        if expected is not None and found.type != expected.type:
            raise SystemDefinitionError(f"{what} is {found.type}, expected {expected.type}")
        if found.variability not in SIGNAL_VARIABILITIES or (
                wanted == "input" and expected is not None
                and expected.variability == "continuous" != found.variability):
            needed = expected.variability if expected is not None else "continuous or discrete"
            raise SystemDefinitionError(f"{what} has variability '{found.variability}', expected "
                                        f"'{needed}'")
        old_unit, new_unit = getattr(expected, "unit", None), getattr(found, "unit", None)
        if old_unit and new_unit and old_unit != new_unit:
            raise SystemDefinitionError(f"{what} has unit '{new_unit}', expected '{old_unit}'")


def replace_component(system: System, name: str, fmu: str | Path,
                      old: Mapping[str, ModelVariable], new: Mapping[str, ModelVariable],
                      implementation: object | None = None) -> Replacement:
    """Put the FMU ``fmu`` (or, with ``implementation``, an in-process object whose variables
    are ``new``) in place of the component ``name`` of ``system``, checked first against its
    connections (``check_replacement``; nothing changes on a refusal).

    The parameter values the system binds to the component are kept where their name is a
    settable variable of the new component (parameter or input, not constant) and dropped
    otherwise; the returned ``Replacement`` lists both (docs/cosimulation.md#bring-your-own-controller).
    """
    if name not in system.components:
        raise SystemDefinitionError(f"replacing '{name}': the system has no component '{name}' "
                                    f"(components: {', '.join(system.components)})")
    source = Path(fmu).name if implementation is None else type(implementation).__name__
    check_replacement(system, name, source, old, new)
    component = system.components[name]
    settable = {n for n, v in new.items() if v.causality in SETTABLE_CAUSALITIES
                and v.variability != "constant"}
    kept = {k: v for k, v in component.parameters.items() if k in settable}
    dropped = tuple(k for k in component.parameters if k not in settable)
    component.fmu = Path(fmu)
    component.parameters = kept
    component.implementation = implementation
    component.interface = dict(new) if implementation is not None else None
    return Replacement(name, source, tuple(kept), dropped)
