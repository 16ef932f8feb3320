"""Model Exchange in the native plant FMU: its continuous states, in the modelDescription and
in the C header.

The native FlexibleLinkPlant declares ModelExchange beside CoSimulation (one binary, one
modelIdentifier, as the Reference-FMUs do). Its ME state vector has a fixed length, 2 + 2 x
the largest ``n_modes`` the parameter declaration allows: theta, dtheta, delta_i, delta_dot_i
(i = 1..max); the modes beyond ``n_modes`` stay at 0 with derivative 0. theta, dtheta and
ddtheta are outputs already; the modal coordinates and their rates are added as local
variables after the pythonfmu FMU's variables (value references from its count on). The
derivatives are the function the co-simulation step integrates (plant.c, ``derivatives``);
the saturation acts on the input tau, so with the input held between the host's input
changes the right-hand side is smooth and no event indicator is needed (docs/hosting.md,
"Model Exchange").
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from xml.etree import ElementTree as ET

from flexcosim.models import source_module
from flexcosim.packaging.fmus import UNIT_DEFINITIONS, BuildError
from flexcosim.packaging.traced_dependencies import TIME, plant_dependencies

#: The models that also declare Model Exchange; the controller and the reference are sampled
#: (their state changes at communication points) and stay co-simulation only.
MODEL_EXCHANGE_MODELS = ("FlexibleLinkPlant",)

#: ME capabilities of the C glue (the same state support as its co-simulation).
ME_CAPABILITIES = {
    "needsExecutionTool": "false",
    "completedIntegratorStepNotNeeded": "true",
    "canBeInstantiatedOnlyOncePerProcess": "false",
    "canNotUseMemoryManagementFunctions": "true",
    "canGetAndSetFMUstate": "true",
    "canSerializeFMUstate": "true",
    "providesDirectionalDerivative": "false",
}

#: The scale of each kind of state (CVODE in FMPy takes atol = rtol x nominal): the hub angle
#: and rate are of order 1 (rad, rad/s); in the paper's Example 1 the tip deflection reaches
#: 0.92 m, the first modal coordinate about half of it and the higher ones one to two orders
#: less: 0.1 m sits among them, 1 m/s among their rates (docs/hosting.md, "Model Exchange").
NOMINALS = {"theta": 1.0, "dtheta": 1.0, "delta": 0.1, "delta_dot": 1.0}

#: The plant's output that the ME state derivatives' linear solve gives with the modal
#: accelerations (the derivative of dtheta).
ACCELERATION = "ddtheta"


@dataclass(frozen=True)
class Local:
    """A local variable the ME plant adds: a modal coordinate, its rate or acceleration."""

    name: str
    unit: str
    description: str
    start: float | None  # None: calculated (no start)


def max_modes() -> int:
    """The largest n_modes the plant's parameter declaration allows."""
    module = source_module("plant", "flexlink_dynamics")
    return int(next(p for p in module.PARAMETERS if p.name == "n_modes").maximum)


def added_locals() -> list[Local]:
    """The local variables of the modal states, in value-reference order."""
    n = max_modes()
    locals_ = [Local(f"delta_{i}", "m", f"Modal coordinate {i} (0 beyond n_modes)", 0.0)
               for i in range(1, n + 1)]
    locals_ += [Local(f"delta_dot_{i}", "m/s", f"Rate of modal coordinate {i}", 0.0)
                for i in range(1, n + 1)]
    locals_ += [Local(f"delta_ddot_{i}", "m/s2", f"Acceleration of modal coordinate {i}", None)
                for i in range(1, n + 1)]
    return locals_


def states() -> list[tuple[str, str, float]]:
    """(state, its derivative, nominal) in the order of the ME state vector."""
    n = range(1, max_modes() + 1)
    return [("theta", "dtheta", NOMINALS["theta"]), ("dtheta", ACCELERATION, NOMINALS["dtheta"]),
            *((f"delta_{i}", f"delta_dot_{i}", NOMINALS["delta"]) for i in n),
            *((f"delta_dot_{i}", f"delta_ddot_{i}", NOMINALS["delta_dot"]) for i in n)]


def traced_knowns() -> dict[str, frozenset[str]]:
    """Each output and state derivative of the ME plant -> the states, inputs and ``TIME``
    it depends on, traced through the plant's equations (traced_dependencies)."""
    outputs, derivatives = plant_dependencies([name for name, _, _ in states()])
    knowns = dict(outputs)
    for (_, derivative, _), derivative_knowns in zip(states(), derivatives):
        if knowns.setdefault(derivative, derivative_knowns) != derivative_knowns:
            raise BuildError(f"FlexibleLinkPlant: {derivative} traces to two sets of knowns")
    return knowns


def declare_dependencies(unknown: ET.Element, knowns: frozenset[str], index: dict[str, str],
                          inputs: set[str]) -> None:
    """``unknown``'s dependencies: its traced states and inputs (FMI 2.0 declares no
    independent variable here); the inputs must be those the adapter declares."""
    declared = {i for i in (unknown.get("dependencies") or "").split() if i in inputs}
    listed = sorted(int(index[name]) for name in knowns - {TIME})
    if unknown.get("dependencies") is not None and declared != {str(i) for i in listed} & inputs:
        raise BuildError(f"FlexibleLinkPlant: variable {unknown.get('index')} is declared to "
                         f"depend on inputs {sorted(declared)}, its equations on others")
    unknown.set("dependencies", " ".join(map(str, listed)))
    unknown.set("dependenciesKind", " ".join("dependent" for _ in listed))


def _add_units(units: ET.Element) -> None:
    """The locals' units among the UnitDefinitions (the build's table), kept in name order."""
    known = {u.get("name") for u in units}
    for unit in {local.unit for local in added_locals()} - known:
        element = ET.SubElement(units, "Unit", name=unit)
        ET.SubElement(element, "BaseUnit", {k: str(v) for k, v in UNIT_DEFINITIONS[unit].items()})
    units[:] = sorted(units, key=lambda u: u.get("name"))


def _add_locals(variables: ET.Element) -> None:
    next_vr = len(variables)
    for offset, local in enumerate(added_locals()):
        attributes = {"name": local.name, "valueReference": str(next_vr + offset),
                      "description": local.description, "causality": "local",
                      "variability": "continuous",
                      "initial": "exact" if local.start is not None else "calculated"}
        variable = ET.SubElement(variables, "ScalarVariable", attributes)
        real = ET.SubElement(variable, "Real", unit=local.unit)
        if local.start is not None:
            real.set("start", repr(local.start))


def _structure(root: ET.Element) -> None:
    """Outputs' and Derivatives' (in state order) dependencies on states and inputs, and the
    new derivatives among the InitialUnknowns."""
    variables = list(root.find("ModelVariables"))
    index = {v.get("name"): str(i + 1) for i, v in enumerate(variables)}
    for name, derivative, nominal in states():
        variables[int(index[derivative]) - 1].find("Real").set("derivative", index[name])
        variables[int(index[name]) - 1].find("Real").set("nominal", repr(nominal))
    inputs = {index[v.get("name")] for v in variables if v.get("causality") == "input"}
    name_of = {i: name for name, i in index.items()}
    knowns = traced_knowns()
    structure = root.find("ModelStructure")
    outputs = structure.find("Outputs")
    for unknown in outputs if outputs is not None else ():
        declare_dependencies(unknown, knowns[name_of[unknown.get("index")]], index, inputs)
    derivatives = ET.Element("Derivatives")
    for _, derivative, _ in states():
        unknown = ET.SubElement(derivatives, "Unknown", index=index[derivative])
        declare_dependencies(unknown, knowns[derivative], index, inputs)
    structure.insert(list(structure).index(outputs) + 1 if outputs is not None else 0, derivatives)
    initial = structure.find("InitialUnknowns")
    if initial is None:
        initial = ET.SubElement(structure, "InitialUnknowns")
    listed = {u.get("index"): u for u in initial}
    # The modal accelerations come out of the one solve that gives the hub's (plant.c,
    # ``derivatives``): in initialisation mode they depend on the knowns ddtheta depends on.
    solved_with = listed[index[ACCELERATION]]
    for local in added_locals():
        if local.start is None and index[local.name] not in listed:
            ET.SubElement(initial, "Unknown", index=index[local.name],
                          dependencies=solved_with.get("dependencies"),
                          dependenciesKind=solved_with.get("dependenciesKind"))
    initial[:] = sorted(initial, key=lambda u: int(u.get("index")))


def add_model_exchange(root: ET.Element, model: str) -> None:
    """Declare Model Exchange in the native modelDescription ``root`` of ``model`` (in place;
    nothing for a model without ME)."""
    if model not in MODEL_EXCHANGE_MODELS:
        return
    co_simulation = root.find("CoSimulation")
    me = ET.Element("ModelExchange", modelIdentifier=co_simulation.get("modelIdentifier"),
                    **ME_CAPABILITIES)
    root.insert(list(root).index(co_simulation), me)
    me.append(copy.deepcopy(co_simulation.find("SourceFiles")))
    _add_units(root.find("UnitDefinitions"))
    _add_locals(root.find("ModelVariables"))
    _structure(root)
    root.set("numberOfEventIndicators", "0")


def header_lines(root: ET.Element) -> list[str]:
    """model_config.h lines of Model Exchange: the state vector's value references, its
    derivatives' and its nominals (none for a model without ME)."""
    if root.find("ModelExchange") is None:
        return []
    entries = states()
    return ["#define MODEL_EXCHANGE 1", f"#define N_CONTINUOUS_STATES {len(entries)}",
            "#define ME_STATE_VRS " + ", ".join(f"VR_{s}" for s, _, _ in entries),
            "#define ME_DERIVATIVE_VRS " + ", ".join(f"VR_{d}" for _, d, _ in entries),
            "#define ME_NOMINALS " + ", ".join(float(x).hex() for _, _, x in entries), ""]
