"""Build the FMUs with pythonfmu and complete their modelDescription.xml.

pythonfmu 0.7.0 writes no units, no UnitDefinitions, no output dependencies, no
InitialUnknowns and no DefaultExperiment; ``fmpy validate`` then fails (docs/hosting.md).
This module stages each FMU's sources (adapter, pure modules, and the shared modules of
fmus/common under FMU-specific names), lets pythonfmu build the archive, and rewrites
modelDescription.xml from the adapter's own ``VARIABLES`` table, so that names, units and
descriptions are declared once.
"""

from __future__ import annotations

import ast
import contextlib
import functools
import importlib
import importlib.util
import math
import re
import shutil
import sys
import tempfile
import zipfile
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from xml.etree import ElementTree as ET

from flexcosim.models import FMU_SOURCES, REPO_ROOT, source_module
from flexcosim.packaging.documentation import index_html, model_png
from flexcosim.packaging.pythonfmu_patch import patch_fmu_entries
from flexcosim.system.model import Connection, PowerBond, PowerBondPort, System
from flexcosim.system.ssp import read_ssv, read_system, write_ssp


@dataclass(frozen=True)
class FmuSpec:
    """Where an FMU's sources live and how it is assembled."""

    model_name: str          # modelIdentifier, the class name in the adapter, the .fmu name
    folder: str              # fmus/<folder>/
    adapter: str             # the pythonfmu script (module name unique across our FMUs)
    pure_modules: tuple[str, ...] = field(default_factory=tuple)
    stop_time: float = 20.0
    step_size: float = 1e-3

    @property
    def glue_module(self) -> str:
        """The name the shared glue gets inside this FMU."""
        return f"flexcosim_{self.folder}_glue"

    @property
    def parameters_module(self) -> str:
        """The name the shared parameter declarations get inside this FMU."""
        return f"flexcosim_{self.folder}_parameters"


FMU_SPECS: tuple[FmuSpec, ...] = (
    FmuSpec("FlexibleLinkPlant", "plant", "flexlink_plant_fmu.py", ("flexlink_dynamics.py",)),
    FmuSpec("NesoAtsmcController", "controller", "neso_atsmc_controller_fmu.py",
            ("neso_observer.py", "neso_control_laws.py", "torque_pairing.py", "transient_profile.py",
             "neso_atsmc_laws.py")),
    FmuSpec("ReferenceGenerator", "reference", "reference_generator_fmu.py",
            ("reference_trajectories.py",)),
    FmuSpec("SensorModel", "sensor", "sensor_model_fmu.py", ("sensor_model.py",)),
)

#: SI unit definitions: name -> exponents of the FMI base units (kg, m, s, A, K, mol, cd, rad).
UNIT_DEFINITIONS: dict[str, dict[str, int] | None] = {
    "1": {},
    "s": {"s": 1},
    "m": {"m": 1},
    "m/s": {"m": 1, "s": -1},
    "m/s2": {"m": 1, "s": -2},
    "kg": {"kg": 1},
    "rad": {"rad": 1},
    "rad/s": {"rad": 1, "s": -1},
    "rad/s2": {"rad": 1, "s": -2},
    "rad/s3": {"rad": 1, "s": -3},
    "1/s": {"s": -1},
    "N.m": {"kg": 1, "m": 2, "s": -2},
    "N.m.s/rad": {"kg": 1, "m": 2, "s": -1, "rad": -1},
    "N.m2": {"kg": 1, "m": 3, "s": -2},
    "J": {"kg": 1, "m": 2, "s": -2},
    "W": {"kg": 1, "m": 2, "s": -3},
    "kg.m2": {"kg": 1, "m": 2},
    "kg/m": {"kg": 1, "m": -1},
    "1/(kg.m2)": {"kg": -1, "m": -2},
    "N.m/s": {"kg": 1, "m": 2, "s": -3},
    "N.m.s": {"kg": 1, "m": 2, "s": -1},
    "N.m/rad": {"kg": 1, "m": 2, "s": -2, "rad": -1},
    "N.m/(rad.s)": {"kg": 1, "m": 2, "s": -3, "rad": -1},
    "1/s2": {"s": -2},
    "1/s3": {"s": -3},
    "s2": {"s": 2},
    # Gains of the super-twisting law multiply |s|^(1/2): FMI 2.0 base-unit exponents are
    # integers, so these units are declared by name only (no BaseUnit).
    "rad^0.5/s": None,
    "rad^0.5/s2": None,
    "rad^0.5/s3": None,
}


class BuildError(RuntimeError):
    """A build step failed; the message says which FMU and why."""


def _start_text(value: object, fmi_type: str) -> str:
    """A start attribute that the FMU reads back as exactly ``value`` (fmus/common)."""
    return source_module("common", "flexcosim_parameters").start_text(value, fmi_type)


def _load_adapter_class(stage: Path, spec: FmuSpec) -> type:
    """Import the staged adapter module (the glue is importable from the stage)."""
    sys.path.insert(0, str(stage))
    try:
        module_name = Path(spec.adapter).stem
        module_spec = importlib.util.spec_from_file_location(module_name, stage / spec.adapter)
        module = importlib.util.module_from_spec(module_spec)
        module_spec.loader.exec_module(module)
    finally:
        sys.path.remove(str(stage))
    return getattr(module, spec.model_name)


#: Write the selectors (law, observer, integrator, shape, ...) as FMI Enumerations with their
#: items. Off: libcosim and ecos ignore Enumeration variables ("FMI 2.0 Enumeration variable
#: type not supported, variable ... will be ignored"), so these hosts could no longer select
#: a law; the selectors are Integers with min/max and the items in their description.
SELECTORS_AS_ENUMERATIONS = False


def _bound(value: float, open_end: bool, inward: float, integral: bool) -> str:
    """An FMI min/max attribute (closed): an open end is the nearest value inside."""
    if integral:
        return str(int(value))
    return repr(math.nextafter(float(value), inward) if open_end else float(value))


def _declare_range(type_element: ET.Element, parameter: object, spec: FmuSpec,
                   type_definitions: ET.Element) -> None:
    """min/max of a declared parameter; an Enumeration gets its items as a SimpleType."""
    if parameter.type == "Boolean":
        return
    if parameter.type == "Enumeration" and SELECTORS_AS_ENUMERATIONS:
        type_name = f"{spec.model_name}.{parameter.name}"
        simple = ET.SubElement(type_definitions, "SimpleType", name=type_name)
        enumeration = ET.SubElement(simple, "Enumeration")
        for value, (item, text) in enumerate(parameter.items, start=1):
            ET.SubElement(enumeration, "Item", name=item, value=str(value), description=text)
        type_element.tag = "Enumeration"
        type_element.set("declaredType", type_name)
        return
    integral = parameter.type in ("Integer", "Enumeration")
    if math.isfinite(parameter.minimum):
        type_element.set("min", _bound(parameter.minimum, parameter.min_open, math.inf, integral))
    if math.isfinite(parameter.maximum):
        type_element.set("max", _bound(parameter.maximum, parameter.max_open, -math.inf, integral))


def complete_model_description(xml_text: bytes, variables: tuple, spec: FmuSpec) -> bytes:
    """Add units, descriptions, ModelStructure and DefaultExperiment to pythonfmu's XML."""
    root = ET.fromstring(xml_text)
    model_variables = root.find("ModelVariables")
    type_definitions = ET.Element("TypeDefinitions")
    index_of, used_units = _annotate_variables(model_variables, variables, spec, type_definitions)
    # UnitDefinitions come first among the children of fmiModelDescription (FMI 2.0 schema).
    unit_definitions = _unit_definitions(used_units, spec)
    root.insert(list(root).index(root.find("CoSimulation")) + 1, unit_definitions)
    if len(type_definitions):  # TypeDefinitions follow UnitDefinitions
        root.insert(list(root).index(unit_definitions) + 1, type_definitions)
    # DefaultExperiment goes after LogCategories, before ModelVariables.
    old = root.find("DefaultExperiment")
    if old is not None:
        root.remove(old)
    experiment = ET.Element("DefaultExperiment", startTime="0.0", stopTime=repr(spec.stop_time),
                            stepSize=repr(spec.step_size))
    root.insert(list(root).index(model_variables), experiment)
    _fill_model_structure(root.find("ModelStructure"), variables, index_of)
    ET.indent(root)
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="utf-8")


def _annotate_variables(model_variables: ET.Element, variables: tuple, spec: FmuSpec,
                        type_definitions: ET.Element) -> tuple[dict[str, int], set[str]]:
    """Each ScalarVariable's description, unit, and (parameters) range and start, from its
    declaration; returns the variables' 1-based indices and the units used."""
    by_name = {v.name: v for v in variables}
    index_of = {}
    used_units = set()
    for index, element in enumerate(list(model_variables), start=1):
        name = element.get("name")
        declared = by_name[name]
        index_of[name] = index
        element.set("description", declared.description)
        type_element = element[0]
        if type_element.tag == "Real" and declared.unit:
            type_element.set("unit", declared.unit)
            used_units.add(declared.unit)
        if declared.parameter is not None:
            _declare_range(type_element, declared.parameter, spec, type_definitions)
            type_element.set("start", _start_text(declared.start, type_element.tag))
    return index_of, used_units


def _unit_definitions(used_units: set[str], spec: FmuSpec) -> ET.Element:
    """UnitDefinitions of the used units, in name order, with their SI base-unit exponents."""
    unit_definitions = ET.Element("UnitDefinitions")
    for unit in sorted(used_units):
        if unit not in UNIT_DEFINITIONS:
            raise BuildError(f"{spec.model_name}: unit '{unit}' has no entry in UNIT_DEFINITIONS")
        unit_element = ET.SubElement(unit_definitions, "Unit", name=unit)
        exponents = UNIT_DEFINITIONS[unit]
        if exponents is not None:
            ET.SubElement(unit_element, "BaseUnit", {k: str(v) for k, v in exponents.items()})
    return unit_definitions


def _fill_model_structure(structure: ET.Element, variables: tuple, index_of: dict[str, int]) -> None:
    """ModelStructure anew: outputs with their direct dependencies on inputs, and InitialUnknowns."""
    for child in list(structure):
        structure.remove(child)
    outputs = [v for v in variables if v.causality == "output"]
    if outputs:
        outputs_element = ET.SubElement(structure, "Outputs")
        for var in outputs:
            deps = " ".join(str(index_of[d]) for d in var.depends_on)
            kinds = " ".join("dependent" for _ in var.depends_on)
            ET.SubElement(outputs_element, "Unknown", index=str(index_of[var.name]),
                          dependencies=deps, dependenciesKind=kinds)
    initial = [v for v in variables if v.causality in ("output", "calculatedParameter")]
    if initial:
        initial_element = ET.SubElement(structure, "InitialUnknowns")
        for var in sorted(initial, key=lambda v: index_of[v.name]):
            deps = sorted(index_of[name] for name in initial_dependencies(var, variables))
            ET.SubElement(initial_element, "Unknown", index=str(index_of[var.name]),
                          dependencies=" ".join(map(str, deps)),
                          dependenciesKind=" ".join("dependent" for _ in deps))


def initial_dependencies(var: object, variables: tuple) -> tuple[str, ...]:
    """The knowns an initial unknown ``var`` depends on in initialisation mode: the inputs it
    depends on at a communication point (its ``depends_on``) and every parameter.

    Why these (docs/hosting.md#what-the-fmus-declare): in initialisation mode the glue computes
    the outputs with the adapter's one ``compute_outputs``, from the model the parameters
    build (the plant's start state theta0, dtheta0 included) and the inputs set so far, so an
    output depends on the same inputs as at a communication point: the plant's theta or energy
    on no input, its tau_applied on tau (tests/fmus/test_initial_dependencies.py sets each
    input in initialisation mode: an output it moved that this omits fails there). FMI 2.0
    (ModelStructure, InitialUnknowns) counts as knowns the inputs and the variables with
    initial="exact": our parameters (fixed, exact by default). Every parameter is listed (a
    superset where an output ignores some: the integrator's settings, a law's unused gains),
    since only the inputs' absence matters to a host's loop detection; without the attribute
    FMI 2.0 takes every input, and a host such as OMSimulator finds an algebraic loop at
    initialisation that is not there.
    """
    parameters = tuple(v.name for v in variables if v.causality == "parameter")
    return (*var.depends_on, *parameters)


_SHARED_PARAMETERS_IMPORT = re.compile(r"^(\s*(?:import|from)\s+)flexcosim_parameters\b", re.M)


def _stage_module(source: Path, target: Path, spec: FmuSpec) -> Path:
    """Copy one module into the stage, importing the shared parameters under this FMU's name."""
    text = _SHARED_PARAMETERS_IMPORT.sub(rf"\g<1>{spec.parameters_module}", source.read_text())
    target.write_text(text)
    return target


def build_fmu(spec: FmuSpec, out_dir: Path) -> Path:
    """Build one FMU into ``out_dir`` and return its path."""
    from pythonfmu.builder import FmuBuilder

    source = FMU_SOURCES / spec.folder
    common = FMU_SOURCES / "common"
    out_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix=f"flexcosim_{spec.folder}_") as tmp:
        stage = Path(tmp)
        _stage_module(source / spec.adapter, stage / spec.adapter, spec)
        project_files = [_stage_module(source / module, stage / module, spec)
                         for module in spec.pure_modules]
        project_files.append(_stage_module(common / "fmu_glue.py",
                                           stage / f"{spec.glue_module}.py", spec))
        project_files.append(_stage_module(common / "flexcosim_parameters.py",
                                           stage / f"{spec.parameters_module}.py", spec))
        adapter_class = _load_adapter_class(stage, spec)
        documentation = _documentation(adapter_class, spec)
        fmu_path = FmuBuilder.build_FMU(
            stage / spec.adapter,
            dest=out_dir / f"{spec.model_name}.fmu",
            project_files=project_files,
            canGetAndSetFMUstate=True,
            canSerializeFMUstate=True,
        )
        for module in (Path(spec.adapter).stem, *(Path(m).stem for m in spec.pure_modules),
                       spec.glue_module, spec.parameters_module):
            sys.modules.pop(module, None)
    _rewrite_model_description(Path(fmu_path), adapter_class.VARIABLES, spec)
    _add_entries(Path(fmu_path), documentation)
    return Path(fmu_path)


def _documentation(adapter_class: type, spec: FmuSpec) -> dict[str, bytes]:
    """documentation/index.html and model.png of an FMU, from its adapter's tables."""

    modules = (spec.adapter, *spec.pure_modules)
    summary = "\n\n".join(ast.get_docstring(ast.parse((FMU_SOURCES / spec.folder / m).read_text())) or ""
                           for m in modules)
    page = index_html(spec.model_name, adapter_class.description, summary, adapter_class.VARIABLES)
    return {"documentation/index.html": page.encode("utf-8"),
            "model.png": model_png(spec.model_name, adapter_class.VARIABLES)}


def _add_entries(fmu_path: Path, entries: dict[str, bytes]) -> None:
    """Append files to a built FMU (a zip archive)."""
    with zipfile.ZipFile(fmu_path, "a", zipfile.ZIP_DEFLATED) as archive:
        for name, payload in entries.items():
            archive.writestr(name, payload)


def _rewrite_model_description(fmu_path: Path, variables: tuple, spec: FmuSpec) -> None:
    """Complete modelDescription.xml and apply flexcosim.packaging.pythonfmu_patch to a built FMU."""
    with zipfile.ZipFile(fmu_path) as archive:
        entries = [(info, archive.read(info.filename)) for info in archive.infolist()]
    entries = patch_fmu_entries(entries, spec.model_name)
    tmp_path = fmu_path.with_suffix(".fmu.tmp")
    with zipfile.ZipFile(tmp_path, "w", zipfile.ZIP_DEFLATED) as archive:
        for info, payload in entries:
            if info.filename == "modelDescription.xml":
                payload = complete_model_description(payload, variables, spec)
                archive.writestr(zipfile.ZipInfo(start_values_entry(), info.date_time),
                                 start_values_json(payload), zipfile.ZIP_DEFLATED)
            archive.writestr(info.filename, payload)
    tmp_path.replace(fmu_path)


# Where a pythonfmu FMU's glue reads its parameters' start values (fmus/common/fmu_glue.py):
#: in resources/, which every host extracts (FMPy's simulate_fmu extracts only binaries/ and
#: resources/), from the one modelDescription.xml they are declared in.
@functools.cache
def start_values_entry() -> str:
    """The archive entry of the start values, ``resources/<START_VALUES_FILE>``."""
    return "resources/" + source_module("common", "flexcosim_parameters").START_VALUES_FILE


def start_values_json(xml_text: bytes) -> bytes:
    """The start-values entry of an FMU: the start attribute of every parameter of its
    modelDescription.xml ``xml_text``, by name."""
    starts = {element.get("name"): element[0].get("start")
              for element in ET.fromstring(xml_text).iter("ScalarVariable")
              if element.get("causality") == "parameter"}
    return source_module("common", "flexcosim_parameters").start_values_text(starts).encode("utf-8")


SSP_SOURCES = REPO_ROOT / "ssp"


# law number -> archive suffix (example1-atsmc.ssp, example1-cf-atsmc.ssp, ...), from the
#: controller's law registry.
@functools.cache
def law_suffixes() -> dict[int, str]:
    """Law number -> archive suffix, read from the controller's law registry on first use."""
    return {law.number: law.suffix for law in source_module("controller", "neso_control_laws").LAWS}

#: example -> the parameter sets of ssp/ bound to each component
EXAMPLE_PARAMETER_SETS = {
    1: {"plant": "example1-plant.ssv", "controller": "example1-controller.ssv",
        "reference": "reference-sine.ssv"},
    2: {"plant": "example2-plant.ssv", "controller": "example2-controller.ssv",
        "reference": "reference-sine.ssv"},
}


#: The hub's torque port as a power bond (docs/cosimulation.md#power-bonds): the plant sees
#: tau * dtheta; the controller, which measures no velocity, u * x2_hat (its estimate).
HUB_POWER_BOND = PowerBond("hub_torque", (PowerBondPort("plant", "tau", "dtheta"),
                                          PowerBondPort("controller", "u", "x2_hat")))


def ssp_name(example: int, law: int, robust: bool = False, scenario: str = "") -> str:
    """The archive name of an example and law, e.g. ``example1-cf-atsmc.ssp`` (with
    ``robust``: ``example1-cf-atsmc-robust.ssp``, docs/robustness.md#robust-archives; with a
    ``scenario`` of SCENARIOS: ``example1-cf-atsmc-pick-and-place.ssp``)."""
    tail = ("-robust" if robust else "") + (f"-{scenario}" if scenario else "")
    return f"example{example}-{law_suffixes()[law]}{tail}.ssp"


def with_start_values(fmu: Path, target: Path, values: dict) -> Path:
    """A copy of ``fmu`` at ``target`` whose parameters start from ``values``.

    Only the start attributes of modelDescription.xml change, and the start-values entry with
    them: the FMU's glue takes its parameters' values from there, so a host that applies no
    parameter bindings (FMPy's simulate_ssp, say) runs with ``values`` too.
    """
    with zipfile.ZipFile(fmu) as archive:
        entries = {info.filename: (info, archive.read(info.filename)) for info in archive.infolist()}
    if start_values_entry() not in entries:
        raise BuildError(f"{fmu.name}: no {start_values_entry()} (not an FMU flexcosim build made)")
    info, xml_text = entries["modelDescription.xml"]
    xml_text = _replace_starts(xml_text, values, fmu.name)
    entries["modelDescription.xml"] = info, xml_text
    entries[start_values_entry()] = entries[start_values_entry()][0], start_values_json(xml_text)
    target.parent.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as archive:
        for info, payload in entries.values():
            archive.writestr(info, payload)
    return target


def _replace_starts(xml_text: bytes, values: dict, fmu_name: str) -> bytes:
    root = ET.fromstring(xml_text)
    elements = {element.get("name"): element for element in root.iter("ScalarVariable")}
    for name, value in values.items():
        element = elements.get(name)
        if element is None or element.get("causality") != "parameter":
            raise BuildError(f"{fmu_name}: no parameter '{name}' to start from {value!r}")
        element[0].set("start", _start_text(value, element[0].tag))
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="utf-8")


@contextlib.contextmanager
def _staged_template(fmu_dir: Path) -> Iterator[Path]:
    """A temporary folder holding ssp/closed-loop.ssd as SystemStructure.ssd and every built
    FMU in resources/: the template read (and its connectors checked) with the FMUs beside it."""
    with tempfile.TemporaryDirectory(prefix="flexcosim_ssp_") as tmp:
        stage = Path(tmp)
        (stage / "resources").mkdir()
        shutil.copy2(SSP_SOURCES / "closed-loop.ssd", stage / "SystemStructure.ssd")
        for spec in FMU_SPECS:
            shutil.copy2(fmu_dir / f"{spec.model_name}.fmu", stage / "resources")
        yield stage


def _write_archive(system: System, law: int, stage: Path, out: Path) -> Path:
    """``system`` with ``law`` selected and the hub's power bond, written as OUT/<name>.ssp with
    FMU copies that start from its parameter values (``with_start_values``, for the hosts that
    ignore the bindings)."""
    system.components["controller"].parameters["law"] = law
    system.power_bonds = [HUB_POWER_BOND]
    copies = stage / system.name
    for component in system.components.values():
        component.fmu = with_start_values(component.fmu, copies / component.fmu.name,
                                          component.parameters)
    return write_ssp(system, out / f"{system.name}.ssp")


def build_systems(out: Path, fmu_dir: Path) -> list[Path]:
    """One .ssp archive per paper example and law, from ssp/closed-loop.ssd and the .ssv sets.

    The template is read with the built FMUs beside it (so that its connectors are checked
    against the FMUs' interfaces), each scenario's parameter sets are bound to the components
    and the law is selected; flexcosim.system.ssp writes the archive (FMUs in resources/, one
    .ssv per component, every set named "default"). Each archive's FMUs are copies that start
    from the archive's parameter values (``with_start_values``), for the hosts that ignore
    the bindings.
    """

    out.mkdir(parents=True, exist_ok=True)
    written = []
    with _staged_template(fmu_dir) as stage:
        for example, sets in EXAMPLE_PARAMETER_SETS.items():
            for law, robust, scenario in _every_archive():
                system = read_system(stage)
                system.name = ssp_name(example, law, robust, scenario).removesuffix(".ssp")
                for component, ssv in sets.items():
                    system.components[component].parameters.update(read_ssv(SSP_SOURCES / ssv))
                if robust:  # the safeguards over the example's controller set
                    system.components["controller"].parameters.update(
                        read_ssv(SSP_SOURCES / f"{system.name}.ssv"))
                if scenario:  # the scenario's sets over the example's
                    for component, ssv in SCENARIOS[scenario].items():
                        system.components[component].parameters.update(read_ssv(SSP_SOURCES / ssv))
                written.append(_write_archive(system, law, stage, out))
    return written


# -- robust variants (docs/robustness.md#robust-archives) ----------------------------------------
#: Laws that also get an archive with safeguards, example<N>-<suffix>-robust.ssp, its controller
#: set ssp/example<N>-<suffix>-robust.ssv applied over the example's.
ROBUST_LAWS = (1, 2)


#: Scenarios other than the paper's (its reference r = sin t): name -> the parameter sets of
#: ssp/ bound over the example's; each law of each example gets an archive
#: example<N>-<suffix>-<name>.ssp. pick-and-place: moves of 0.4 s with rests of 1.5 s
#: (docs/model.md#reference-trajectories, shape 4), where an adaptive step pays
#: (docs/cosimulation.md#adaptive-macro-step).
SCENARIOS = {"pick-and-place": {"reference": "reference-pick-and-place.ssv"}}


def archive_variants() -> list[tuple[int, bool]]:
    """(law, robust) of every archive of an example: each law, then the robust variants."""
    return [(law, False) for law in law_suffixes()] + [(law, True) for law in ROBUST_LAWS]


def scenario_variants() -> list[tuple[int, str]]:
    """(law, scenario) of every scenario archive of an example: each law of each SCENARIOS."""
    return [(law, scenario) for scenario in SCENARIOS for law in law_suffixes()]


def _every_archive() -> list[tuple[int, bool, str]]:
    """(law, robust, scenario) of every archive of an example, in the order they are built."""
    return ([(law, robust, "") for law, robust in archive_variants()]
            + [(law, False, scenario) for law, scenario in scenario_variants()])


# -- the archives with the sensor between plant and controller (docs/fmus.md#sensormodelfmu) ----
#: The component name of the SensorModel in an archive.
SENSOR = "sensor"

#: The connections the sensor replaces, and the pair each becomes: the hub angle goes to the
#: controller through the sensor, the command to the plant through its torque lag.
SENSOR_WIRING = {
    ("plant", "theta", "controller", "y"): (("plant", "theta", SENSOR, "theta"),
                                             (SENSOR, "y_measured", "controller", "y")),
    ("controller", "u", "plant", "tau"): (("controller", "u", SENSOR, "u"),
                                           (SENSOR, "tau_commanded", "plant", "tau")),
}

#: The scenarios with the sensor: the archive name (``{suffix}``: the law's) -> the parameter
#: sets of ssp/ of each component, applied in order. ``example1-<law>-sensed.ssp`` is Example 1
#: with the sensor at its defaults (transparent: the results of example1-<law>.ssp, bit for bit,
#: docs/fmus.md#the-sensor-in-the-loop); ``rig-<law>.ssp`` the laboratory rig with its
#: encoder (docs/model.md#the-laboratory-rig, docs/controller.md#gains-for-the-rig).
SENSED_SCENARIOS = {
    "example1-{suffix}-sensed": {"plant": ("example1-plant.ssv",),
                                 "controller": ("example1-controller.ssv",),
                                 "reference": ("reference-sine.ssv",), SENSOR: ()},
    "rig-{suffix}": {"plant": ("rig-plant.ssv",),
                     "controller": ("example1-controller.ssv", "rig-controller.ssv"),
                     "reference": ("rig-reference.ssv",), SENSOR: ("rig-sensor.ssv",)},
}


def sensed_archive_names() -> list[str]:
    """The archives with the sensor that ``flexcosim build`` writes, scenario by scenario."""
    return [f"{pattern.format(suffix=suffix)}.ssp" for pattern in SENSED_SCENARIOS
            for suffix in law_suffixes().values()]


def archive_names() -> list[str]:
    """Every archive ``flexcosim build`` writes into each of its archive folders: the paper's
    examples and laws (robust variants included), their scenarios, and the archives with
    the sensor."""
    return ([ssp_name(example, law, robust, scenario) for example in EXAMPLE_PARAMETER_SETS
             for law, robust, scenario in _every_archive()] + sensed_archive_names())


def insert_sensor(system: System, fmu: Path) -> None:
    """Put a SensorModel (``fmu``) between plant and controller of ``system``: each connection
    of SENSOR_WIRING becomes its pair through the sensor, the others stay as they are."""
    system.add_component(SENSOR, fmu)
    connections = []
    for connection in system.connections:
        key = (connection.start_component, connection.start_variable,
               connection.end_component, connection.end_variable)
        connections.extend([connection] if key not in SENSOR_WIRING else [
            Connection(*pair) for pair in SENSOR_WIRING[key]])
    missing = set(SENSOR_WIRING) - {(c.start_component, c.start_variable, c.end_component,
                                     c.end_variable) for c in system.connections}
    if missing:
        raise BuildError(f"{system.name}: no connection {sorted(missing)[0]} for the sensor to take")
    system.connections = connections


def build_sensed_systems(out: Path, fmu_dir: Path) -> list[Path]:
    """The archives of SENSED_SCENARIOS, one per law: ssp/closed-loop.ssd with the sensor
    inserted (``insert_sensor``), each component's parameter sets bound, the law selected, and
    FMU copies that start from the archive's values (as ``build_systems`` makes them)."""
    out.mkdir(parents=True, exist_ok=True)
    written = []
    with _staged_template(fmu_dir) as stage:
        for pattern, sets in SENSED_SCENARIOS.items():
            for law, suffix in law_suffixes().items():
                system = read_system(stage)
                system.name = pattern.format(suffix=suffix)
                insert_sensor(system, stage / "resources" / "SensorModel.fmu")
                for component, ssvs in sets.items():
                    for ssv in ssvs:
                        system.components[component].parameters.update(read_ssv(SSP_SOURCES / ssv))
                written.append(_write_archive(system, law, stage, out))
    return written
