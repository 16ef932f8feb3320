"""The system model: components (FMU instances), connections and parameter values.

One in-memory description of a co-simulation system, whatever it came from: an SSP 1.0 file
(orchestrator.ssp reads and writes it) or Python code (this module's ``System`` API, for users
who do not write XML). The master algorithms take a ``System`` and nothing else.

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

from dataclasses import dataclass, field
from pathlib import Path

ParameterValue = float | int | bool | str


class SystemDefinitionError(ValueError):
    """A system that cannot run: the message names the component, variable or file."""


@dataclass
class Component:
    """One FMU instance in the system.

    ``step_multiple``: the component is stepped every ``step_multiple`` base steps (multi-rate;
    e.g. 5 for a controller sampled at 5 ms over a 1 ms base step).
    """

    name: str
    fmu: Path
    parameters: dict[str, ParameterValue] = field(default_factory=dict)
    step_multiple: int = 1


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
    """A parameter value written on a command line: int, float, true/false, or the string."""
    for convert in (int, float):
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
