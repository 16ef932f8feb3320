"""Wiring a system for the master: FMU instances, checked connections and parameters, the
value arrays of every instance and the transfers between them (docs/cosimulation.md).

Everything here runs once, before the first FMI call of the run; names are resolved to
indices so that the stepping loop looks nothing up.
"""

from __future__ import annotations

from dataclasses import dataclass

from flexcosim.master.fmu_instance import FmuCache, FmuInstance
from flexcosim.master.python_component import PythonComponent
from flexcosim.system.model import ParameterValue, System, SystemDefinitionError, check_system

#: one transfer: (output index in the source, target instance, input index in the target)
Transfer = tuple[int, FmuInstance, int]


@dataclass
class Wiring:
    """The instances of a system and how values move between them, by index."""

    names: list[str]
    instances: list[FmuInstance]
    by_name: dict[str, FmuInstance]
    inputs: dict[str, list[str]]          # connected inputs per component, in connection order
    columns: list[tuple[str, str]]        # recorded (component, variable), in column order
    transfers: list[list[Transfer]]       # per source instance (index as in ``instances``)
    parameters: dict[str, dict[str, ParameterValue]]  # checked, converted to the FMU types
    multiples: list[int]                  # step multiple per instance

    def record_plan(self) -> list[tuple[object, int, FmuInstance]]:
        """Per recorded column: (the instance's output array, index in it, the instance)."""
        plan = []
        for component, variable in self.columns:
            instance = self.by_name[component]
            plan.append((instance.output_values, instance.output_names.index(variable), instance))
        return plan


def record_columns(system: System, instances: dict[str, FmuInstance],
                   record: list[str] | None) -> list[tuple[str, str]]:
    """The recorded columns: every Real output by default, else the ``record`` references."""
    if record is None:
        return [(name, v.name) for name, instance in instances.items()
                for v in instance.md.modelVariables if v.causality == "output" and v.type == "Real"]
    columns = []
    for reference in record:
        component, _, variable = reference.partition(".")
        if component not in instances:
            raise SystemDefinitionError(f"record {reference}: unknown component '{component}'")
        var = instances[component].variables.get(variable)
        if var is None or var.type != "Real":
            raise SystemDefinitionError(f"record {reference}: no Real variable '{variable}'")
        columns.append((component, variable))
    return columns


def _ports(system: System, columns: list[tuple[str, str]]) -> tuple[dict[str, list[str]],
                                                                     dict[str, list[str]]]:
    """(connected inputs, outputs read) per component: connected outputs first, then the
    recorded ones, each once, in connection (then column) order."""
    inputs: dict[str, list[str]] = {name: [] for name in system.components}
    outputs: dict[str, list[str]] = {name: [] for name in system.components}
    for c in system.connections:
        if c.end_variable not in inputs[c.end_component]:
            inputs[c.end_component].append(c.end_variable)
        if c.start_variable not in outputs[c.start_component]:
            outputs[c.start_component].append(c.start_variable)
    for component, variable in columns:
        if variable not in outputs[component]:
            outputs[component].append(variable)
    return inputs, outputs


def wire(system: System, cache: FmuCache, record: list[str] | None,
         instances: dict[str, FmuInstance]) -> Wiring:
    """Load an instance per component into ``instances`` (so that the caller can release
    them whatever fails), check the system against the FMUs and build the transfers. An
    in-process component (``Component.implementation``) gets a PythonComponent."""
    for name, component in system.components.items():
        instances[name] = (FmuInstance(component, cache) if component.implementation is None
                           else PythonComponent(component))
    parameters = check_system(system, {name: i.variables for name, i in instances.items()})
    columns = record_columns(system, instances, record)
    inputs, outputs = _ports(system, columns)
    names = list(instances)
    for name in names:
        instances[name].prepare(inputs[name], outputs[name])
    index = {name: i for i, name in enumerate(names)}
    transfers: list[list[Transfer]] = [[] for _ in names]
    for c in system.connections:
        source, target = instances[c.start_component], instances[c.end_component]
        transfers[index[c.start_component]].append(
            (source.output_names.index(c.start_variable), target,
             target.input_names.index(c.end_variable)))
    return Wiring(names=names, instances=[instances[n] for n in names], by_name=instances,
                  inputs=inputs, columns=columns, transfers=transfers, parameters=parameters,
                  multiples=[system.components[n].step_multiple for n in names])
