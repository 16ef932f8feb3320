"""``--set`` and ``--vary`` values checked against the FMUs, the same way for every command.

A value is accepted when its component exists, its FMU has the variable, the variable is a
parameter or an input that no connection drives (a connection would overwrite the value at
initialisation and at every step), and the value has the variable's type (text from a command
line is read as that type; an Integer within fmi2Integer's range), is finite, and lies within
the [min, max] the FMU declares. Each refusal is one line: the option, the value as given, and
what is allowed. See docs/cosimulation.md.
"""

from __future__ import annotations

import math

from flexcosim.system.model import (
    SETTABLE_CAUSALITIES,
    ModelVariable,
    ParameterValue,
    System,
    coerce_value,
    out_of_range,
)
from flexcosim.system.ssp import fmu_variables


class SettingError(ValueError):
    """A ``--set`` or ``--vary`` value that cannot be honoured, in one line naming it."""


def parse_assignment(text: str, option: str = "--set") -> tuple[str, str]:
    """``component.variable=value`` -> (reference, value text), or a SettingError."""
    reference, sep, value = text.partition("=")
    component, dot, variable = reference.strip().partition(".")
    if not sep or not dot or not component or not variable:
        raise SettingError(f"{option} {text}: expected component.variable=value")
    return reference.strip(), value.strip()


def _given(value: ParameterValue) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    return str(value)


def number_text(text: str) -> float:
    """A number as written on a command line: what ``float`` reads, except digits grouped
    with underscores (``float('0_1')`` is 1.0, not the 0.1 that was surely meant); ValueError
    otherwise."""
    if "_" in text:
        raise ValueError(f"{text!r} is not a number (no underscores in numbers)")
    return float(text)


def _read_text(text: str, variable: ModelVariable) -> ParameterValue:
    """Command-line text read as the variable's type (ValueError saying what is allowed)."""
    if variable.type in ("String", "Enumeration"):
        return text  # coerce_value reads an Enumeration's item name or integer
    if variable.type == "Boolean":
        if text.lower() in ("true", "1", "false", "0"):
            return text.lower() in ("true", "1")
        raise ValueError("is Boolean in the FMU, give true or false")
    try:
        number = number_text(text)
    except ValueError:
        raise ValueError(f"is {variable.type} in the FMU, and {text!r} is not a number") from None
    if math.isinf(number) and "inf" not in text.lower():
        raise ValueError(f"is {variable.type} in the FMU, and the value is beyond a double")
    if variable.type == "Integer" and math.isfinite(number) and not number.is_integer():
        raise ValueError(f"is Integer in the FMU, and {text!r} is not an integer")
    return int(number) if variable.type == "Integer" and math.isfinite(number) else number


def settable_variable(system: System, reference: str, prefix: str) -> ModelVariable:
    """The FMU variable ``reference`` names, if a value may be set on it; else a SettingError
    starting with ``prefix`` (the option and the value as given)."""

    component_name, _, variable_name = reference.partition(".")
    component = system.components.get(component_name)
    if component is None or not variable_name:
        raise SettingError(f"{prefix}: unknown component '{component_name}' (the system has "
                           f"{', '.join(system.components)})")
    variable = fmu_variables(component.fmu).get(variable_name)
    if variable is None:
        raise SettingError(f"{prefix}: {component.fmu.name} has no variable '{variable_name}'")
    if variable.causality not in SETTABLE_CAUSALITIES or variable.variability == "constant":
        raise SettingError(f"{prefix}: {reference} has causality '{variable.causality}', only "
                           "parameters and inputs can be set")
    driving = next((c for c in system.connections
                    if (c.end_component, c.end_variable) == (component_name, variable_name)), None)
    if driving is not None:
        raise SettingError(f"{prefix}: {reference} is driven by the connection {driving}, which "
                           "overwrites the value at every step; only unconnected inputs and "
                           "parameters can be set")
    return variable


def checked_setting(system: System, reference: str, value: ParameterValue,
                    option: str = "--set") -> ParameterValue:
    """``value`` for ``reference`` (text from a command line, or a typed value) converted to
    the variable's type and checked; a SettingError naming ``option`` otherwise."""
    prefix = f"{option} {reference}={_given(value)}"
    variable = settable_variable(system, reference, prefix)
    try:
        if isinstance(value, str):
            value = _read_text(value, variable)
        value = coerce_value(value, variable)
    except ValueError as error:
        raise SettingError(f"{prefix}: {reference} {error}") from None
    if isinstance(value, float) and not math.isfinite(value):
        raise SettingError(f"{prefix}: {variable.name} must be a finite number")
    problem = out_of_range(value, variable)
    if problem:
        raise SettingError(f"{prefix}: {problem}")
    return value


def apply_settings(system: System, values: dict[str, ParameterValue],
                   option: str = "--set") -> dict[str, ParameterValue]:
    """Check every value and set it on ``system``; the values as set (of the FMUs' types)."""
    checked = {reference: checked_setting(system, reference, value, option)
               for reference, value in values.items()}
    for reference, value in checked.items():
        system.set_parameter(reference, value)
    return checked
