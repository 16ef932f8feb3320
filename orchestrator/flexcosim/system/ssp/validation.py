"""A system checked against its FMUs' modelDescription.xml: components, connectors,
connections and parameter values (converted to the variables' types).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

from flexcosim.messages import one_line
from flexcosim.system.model import ProblemKey, System, enumeration_items
from flexcosim.system.model import check_system as check_against_variables
from flexcosim.system.ssp.xmltools import SspError, _located


@dataclass(frozen=True)
class FmuVariable:
    """One variable of an FMU's modelDescription.xml, as the checks need it.

    ``items``: an Enumeration's item names and their integer values (FMI 2.0 sets
    enumerations through fmi2SetInteger); empty for other types. ``min``/``max``: the declared
    range of a Real, Integer or Enumeration (None where it declares none). ``unit``: a Real's
    unit name (None where it declares none).
    """

    name: str
    type: str          # Real, Integer, Enumeration, Boolean, String
    causality: str
    variability: str
    items: tuple[tuple[str, int], ...] = ()
    min: float | None = None
    max: float | None = None
    unit: str | None = None


@dataclass(frozen=True)
class _FmuInterface:
    model_name: str
    co_simulation: bool
    variables: dict[str, FmuVariable]
    #: unit name -> SI base-unit exponents, factor and offset (None: declared without a BaseUnit)
    units: dict[str, dict[str, float] | None] = field(default_factory=dict)


def _fmu_variable(variable: object) -> FmuVariable:
    """FMPy's ScalarVariable as the checks need it (min and max as numbers)."""
    low, high = getattr(variable, "min", None), getattr(variable, "max", None)
    return FmuVariable(variable.name, variable.type, variable.causality, variable.variability,
                       enumeration_items(variable), None if low is None else float(low),
                       None if high is None else float(high), getattr(variable, "unit", None))


@lru_cache(maxsize=64)
def _read_interface(path: str, _mtime_ns: int, _size: int) -> _FmuInterface:
    # deferred: FMPy is loaded when an archive is first checked (start-up time)
    from flexcosim.fmi_versions import read_description

    description = read_description(path)  # FMI 3.0's Float64/Int32 read as Real/Integer
    variables = {v.name: _fmu_variable(v) for v in description.modelVariables}
    units = {unit.name: _base_unit(unit.baseUnit) for unit in description.unitDefinitions}
    return _FmuInterface(description.modelName, description.coSimulation is not None, variables, units)


#: The attributes of an FMI 2.0 BaseUnit, which SSP's ssc:BaseUnit shares.
BASE_UNIT_ATTRIBUTES = ("kg", "m", "s", "A", "K", "mol", "cd", "rad", "factor", "offset")


def _base_unit(base_unit: object | None) -> dict[str, float] | None:
    """FMPy's BaseUnit as a dict of its attributes (None for a unit declared without one)."""
    if base_unit is None:
        return None
    return {name: getattr(base_unit, name) for name in BASE_UNIT_ATTRIBUTES}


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


def check_against_fmus(system: System, origins: _Origins | None = None) -> dict[str, _FmuInterface]:
    """Check components, connectors, connections and parameters against the FMUs'
    modelDescription (connections and parameters by flexcosim.system.model.check_system).

    Returns each component's interface. Parameter values are converted in place to the
    variables' types (an Integer in an .ssv bound to a Real variable becomes a float).
    Errors name the SSP file and line when ``origins`` knows them, else the system.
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

    def located(key: ProblemKey, message: str) -> SspError:
        origin = None
        if origins and key[0] == "connection" and key[1] < len(origins.connections):
            origin = origins.connections[key[1]]
        elif origins and key[0] == "parameter":
            origin = origins.parameters.get((key[1], key[2]))
        return (origin or _Origin(f"system '{system.name}'")).error(message)

    converted = check_against_variables(
        system, {name: i.variables for name, i in interfaces.items()}, located)
    for name, values in converted.items():
        system.components[name].parameters.update(values)
    return interfaces


def fmu_variables(fmu: str | os.PathLike[str]) -> dict[str, FmuVariable]:
    """The variables an FMU declares, by name (cached per file version); SspError if unreadable."""
    return dict(_fmu_interface(Path(fmu), f"FMU '{fmu}'").variables)
