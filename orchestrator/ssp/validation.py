"""A system checked against its FMUs' modelDescription.xml: components, connectors,
connections and parameter values (converted to the variables' types).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

from orchestrator.messages import one_line
from orchestrator.ssp.xmltools import SspError, _located
from orchestrator.system import Connection, ParameterValue, System


@dataclass(frozen=True)
class FmuVariable:
    """One variable of an FMU's modelDescription.xml, as the checks need it.

    ``items``: an Enumeration's item names and their integer values (FMI 2.0 sets
    enumerations through fmi2SetInteger); empty for other types.
    """

    name: str
    type: str          # Real, Integer, Enumeration, Boolean, String
    causality: str
    variability: str
    items: tuple[tuple[str, int], ...] = ()


@dataclass(frozen=True)
class _FmuInterface:
    model_name: str
    co_simulation: bool
    variables: dict[str, FmuVariable]


def _items(variable: object) -> tuple[tuple[str, int], ...]:
    declared = getattr(variable, "declaredType", None)
    return tuple((item.name, int(item.value)) for item in getattr(declared, "items", None) or ())


@lru_cache(maxsize=64)
def _read_interface(path: str, _mtime_ns: int, _size: int) -> _FmuInterface:
    from fmpy import read_model_description

    description = read_model_description(path, validate=False)
    variables = {v.name: FmuVariable(v.name, v.type, v.causality, v.variability, _items(v))
                 for v in description.modelVariables}
    return _FmuInterface(description.modelName, description.coSimulation is not None, variables)


def _fmu_interface(fmu: Path, context: str) -> _FmuInterface:
    """The FMU's variables, cached per file version; SspError names ``context`` on failure."""
    try:
        stat = fmu.stat()
    except OSError:
        raise SspError(f"{context}: FMU '{fmu}' not found") from None
    try:
        interface = _read_interface(str(fmu.resolve()), stat.st_mtime_ns, stat.st_size)
    except Exception as error:  # FMPy raises plain Exceptions for broken FMUs
        raise SspError(f"{context}: cannot read the modelDescription.xml of '{fmu}': "
                       f"{one_line(error)}") from None
    if not interface.co_simulation:
        raise SspError(f"{context}: '{fmu.name}' is not a co-simulation FMU")
    return interface


_KIND_OF_CAUSALITY = {"input": "input", "output": "output", "parameter": "parameter",
                      "calculatedParameter": "calculatedParameter"}


def _coerce(value: ParameterValue, variable: FmuVariable) -> ParameterValue:
    """``value`` converted to the FMU variable's type, or ValueError if it does not fit.

    An int is accepted for a Real (it is exact); a float for an Integer only when integral.
    bool is kept apart from numbers: True for a Real is almost surely a mistake.
    """
    if variable.type == "Enumeration" and isinstance(value, str):
        return _enumeration_value(value, variable)
    kind = "Integer" if variable.type == "Enumeration" else variable.type
    if kind == "Real" and isinstance(value, int | float) and not isinstance(value, bool):
        return float(value)
    if kind == "Integer" and not isinstance(value, bool):
        if isinstance(value, int):
            return value
        if isinstance(value, float) and value.is_integer():
            return int(value)
    if kind == "Boolean" and isinstance(value, bool):
        return value
    if kind == "String" and isinstance(value, str):
        return value
    raise ValueError(f"is {variable.type} in the FMU, but the value {value!r} is "
                     f"{_python_type_name(value)}")


def _enumeration_value(text: str, variable: FmuVariable) -> int:
    """An enumeration item given by name (or by its integer value written as text)."""
    items = dict(variable.items)
    if text.strip() in items:
        return items[text.strip()]
    if text.strip().lstrip("+-").isdigit():
        return int(text)
    allowed = ", ".join(f"{name} ({value})" for name, value in variable.items) or "none declared"
    raise ValueError(f"is an Enumeration in the FMU, and {text!r} is not one of its items: "
                     f"{allowed}")


def _python_type_name(value: object) -> str:
    if isinstance(value, bool):
        return "Boolean"
    if isinstance(value, int):
        return "Integer"
    if isinstance(value, float):
        return "Real"
    if isinstance(value, str):
        return "String"
    return type(value).__name__


@dataclass
class _Origin:
    """Where a fact came from in the SSP files, for error messages."""

    where: str
    line: int | None = None

    def error(self, message: str) -> SspError:
        return SspError(_located(self.where, self.line, message))


@dataclass
class _Origins:
    components: dict[str, _Origin] = field(default_factory=dict)
    connections: list[_Origin] = field(default_factory=list)
    parameters: dict[tuple[str, str], _Origin] = field(default_factory=dict)
    connectors: dict[tuple[str, str], tuple[str, str | None, _Origin]] = field(default_factory=dict)


def _check_against_fmus(system: System, origins: _Origins | None = None) -> dict[str, _FmuInterface]:
    """Check components, connections and parameters against the FMUs' modelDescription.

    Returns each component's interface. Parameter values are converted in place to the
    variables' types (an Integer in an .ssv bound to a Real variable becomes a float).
    Errors name the SSP file and line when ``origins`` knows them, else the component.
    """
    interfaces: dict[str, _FmuInterface] = {}
    for name, component in system.components.items():
        try:
            interfaces[name] = _fmu_interface(component.fmu, f"component '{name}'")
        except SspError as error:
            if origins and name in origins.components:
                raise origins.components[name].error(str(error)) from None
            raise

    if origins:
        for (component_name, connector), (kind, type_, origin) in origins.connectors.items():
            variable = interfaces[component_name].variables.get(connector)
            what = f"connector '{component_name}.{connector}'"
            if variable is None:
                raise origin.error(f"{what}: {system.components[component_name].fmu.name} has no "
                                   f"variable '{connector}'")
            expected_kind = _KIND_OF_CAUSALITY.get(variable.causality)
            if kind != "inout" and kind != expected_kind:
                raise origin.error(f"{what} is declared kind=\"{kind}\" but the FMU variable has "
                                   f"causality=\"{variable.causality}\"")
            allowed = {variable.type, "Integer"} if variable.type == "Enumeration" \
                else {variable.type}
            if type_ is not None and type_ not in allowed:
                raise origin.error(f"{what} is declared ssc:{type_} but the FMU variable is "
                                   f"{variable.type}")

    seen_inputs: dict[tuple[str, str], Connection] = {}
    for index, connection in enumerate(system.connections):
        origin = (origins.connections[index] if origins and index < len(origins.connections)
                  else _Origin(f"system '{system.name}'"))
        prefix = f"connection {connection}"
        start = interfaces[connection.start_component].variables.get(connection.start_variable)
        end = interfaces[connection.end_component].variables.get(connection.end_variable)
        for side, variable, component_name, variable_name in (
                ("start", start, connection.start_component, connection.start_variable),
                ("end", end, connection.end_component, connection.end_variable)):
            if variable is None:
                raise origin.error(f"{prefix}: {system.components[component_name].fmu.name} "
                                   f"('{component_name}') has no variable '{variable_name}'")
            wanted = "output" if side == "start" else "input"
            if variable.causality != wanted:
                raise origin.error(f"{prefix}: '{component_name}.{variable_name}' has causality "
                                   f"'{variable.causality}', a connection {side} must be an {wanted}")
        assert start is not None and end is not None
        if start.type != end.type:
            raise origin.error(f"{prefix}: connects a {start.type} to a {end.type}")
        key = (connection.end_component, connection.end_variable)
        if key in seen_inputs:
            raise origin.error(f"{prefix}: input '{key[0]}.{key[1]}' is already driven by "
                               f"{seen_inputs[key]}")
        seen_inputs[key] = connection

    for name, component in system.components.items():
        interface = interfaces[name]
        for variable_name, value in list(component.parameters.items()):
            origin = (origins.parameters.get((name, variable_name)) if origins else None) \
                or _Origin(f"system '{system.name}'")
            what = f"parameter '{name}.{variable_name}'"
            variable = interface.variables.get(variable_name)
            if variable is None:
                raise origin.error(f"{what}: {component.fmu.name} has no variable "
                                   f"'{variable_name}'")
            if variable.causality not in ("parameter", "input") or variable.variability == "constant":
                raise origin.error(f"{what}: the FMU variable has causality "
                                   f"'{variable.causality}' and variability "
                                   f"'{variable.variability}', it cannot be set (parameters and "
                                   f"inputs can)")
            try:
                component.parameters[variable_name] = _coerce(value, variable)
            except ValueError as error:
                raise origin.error(f"{what} {error}") from None
    return interfaces


def fmu_variables(fmu: str | os.PathLike[str]) -> dict[str, FmuVariable]:
    """The variables an FMU declares, by name (cached per file version); SspError if unreadable."""
    return dict(_fmu_interface(Path(fmu), f"FMU '{fmu}'").variables)


def check_system(system: System) -> None:
    """Check a System against its FMUs (variables exist, causalities and types fit) and convert
    its parameter values in place to the variables' types; SspError naming the component."""
    _check_against_fmus(system)


def validate_ssp(path: str | os.PathLike[str], *, check_fmus: bool = True,
                 cache_dir: str | os.PathLike[str] | None = None) -> None:
    """Check an .ssp / folder / .ssd: the schemas, the structure and (``check_fmus``) the FMUs.

    Raises SspError on the first problem; returns None when the system is usable.
    """
    from orchestrator.ssp.reading import _load

    _load(path, True, check_fmus, None, cache_dir)
