"""Writing SSP 1.0: a System as a schema-valid .ssd, a self-contained .ssp archive, or an .ssv.

Files are written atomically (flexcosim.files); an archive's bytes depend only on the
system (fixed zip timestamps), so rebuilding an unchanged system changes nothing.
"""

from __future__ import annotations

import math
import os
import re
import zipfile
from dataclasses import dataclass, replace
from pathlib import Path
from urllib.parse import quote

from lxml import etree

from flexcosim.files import atomic_file, write_atomically
from flexcosim.system.model import ParameterValue, System, coerce_value, value_type_name
from flexcosim.system.ssp.validation import (
    _KIND_OF_CAUSALITY,
    _fmu_interface,
    _FmuInterface,
    check_against_fmus,
)
from flexcosim.system.ssp.xmltools import (
    _SSD_NSMAP,
    _VALUE_TYPES,
    DEFAULT_PARAMETER_SET,
    FLEXCOSIM_NAMESPACE,
    FMU_MIME_TYPE,
    GENERATION_TOOL,
    MULTIRATE_ANNOTATION,
    OMS_ANNOTATION,
    OMS_NAMESPACE,
    OSP_ANNOTATION,
    OSP_NAMESPACE,
    SSC_NS,
    SSD_FILE_NAME,
    SSD_NS,
    SSV_NS,
    ParameterStorage,
    SspError,
    _q,
    _validate,
)


def _format_double(value: float) -> str:
    """xs:double text that reads back to the same float (INF/NaN spelled as XSD wants)."""
    if math.isnan(value):
        return "NaN"
    if math.isinf(value):
        return "INF" if value > 0 else "-INF"
    return repr(float(value))


def _value_element(parent: etree._Element, namespace: str, value: ParameterValue,
                   type_: str) -> etree._Element:
    element = etree.SubElement(parent, _q(namespace, type_))
    if type_ == "Real":
        element.set("value", _format_double(float(value)))
    elif type_ == "Integer":
        element.set("value", str(int(value)))
    elif type_ == "Boolean":
        element.set("value", "true" if value else "false")
    else:
        element.set("value", str(value))
    return element


def _parameter_set_element(name: str, parameters: dict[str, ParameterValue],
                           types: dict[str, str], nsmap: dict[str, str] | None) -> etree._Element:
    parameter_set = etree.Element(_q(SSV_NS, "ParameterSet"), nsmap=nsmap)
    parameter_set.set("version", "1.0")
    parameter_set.set("name", name)
    container = etree.SubElement(parameter_set, _q(SSV_NS, "Parameters"))
    for variable, value in parameters.items():
        parameter = etree.SubElement(container, _q(SSV_NS, "Parameter"), name=variable)
        _value_element(parameter, SSV_NS, value, types[variable])
    return parameter_set


def _annotation(parent: etree._Element, annotation_type: str) -> etree._Element:
    annotations = parent.find(_q(SSD_NS, "Annotations"))
    if annotations is None:
        annotations = etree.SubElement(parent, _q(SSD_NS, "Annotations"))
    return etree.SubElement(annotations, _q(SSC_NS, "Annotation"), type=annotation_type)


def _file_stem(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", text).strip("._") or "component"


def ssd_identifier(name: str) -> str:
    """``name`` as the identifier OMSimulator requires of model and system names
    ([a-zA-Z][a-zA-Z0-9_]*): every other character becomes "_", and a name that does not start
    with a letter gets an "s" in front ("example1-cf-atsmc" -> "example1_cf_atsmc")."""
    text = re.sub(r"[^A-Za-z0-9_]", "_", name)
    return text if text[:1].isalpha() and text[:1].isascii() else f"s{text}"


def _uri(relative: str) -> str:
    return quote(relative, safe="/")


def _variable_types(system: System, interfaces: dict[str, _FmuInterface]) -> dict[str, dict[str, str]]:
    types: dict[str, dict[str, str]] = {}
    for name, component in system.components.items():
        variables = interfaces[name].variables
        types[name] = {p: ("Integer" if variables[p].type == "Enumeration" else variables[p].type)
                       for p in component.parameters}
    return types


@dataclass
class _Document:
    ssd: etree._Element
    ssv: dict[str, etree._Element]   # relative path -> parameter set root


def _checked_copy(system: System, parameter_sets: ParameterStorage, parameter_set_name: str) -> System:
    """A copy of ``system`` to write (its parameter dicts coerced in place by the FMU check),
    after the writer's own arguments and the connections' component names are checked."""
    if parameter_sets not in ("inline", "ssv"):
        raise SspError(f"parameter_sets must be 'inline' or 'ssv', not {parameter_sets!r}")
    if not parameter_set_name:
        raise SspError("parameter_set_name must not be empty")
    checked = System(system.name, {n: replace(c, parameters=dict(c.parameters))
                                   for n, c in system.components.items()},
                     list(system.connections), system.start_time, system.stop_time,
                     system.step_size, system.source, list(system.power_bonds))
    for connection in checked.connections:
        for component in (connection.start_component, connection.end_component):
            if component not in checked.components:
                raise SspError(f"connection {connection}: unknown component '{component}'")
    return checked


def _root_element(system: System) -> etree._Element:
    """The SystemStructureDescription, declaring the osp and fc namespaces only where used."""
    nsmap = dict(_SSD_NSMAP)
    if system.step_size or system.power_bonds:
        nsmap["osp"] = OSP_NAMESPACE
        nsmap["oms"] = OMS_NAMESPACE
    if any(c.step_multiple != 1 for c in system.components.values()):
        nsmap["fc"] = FLEXCOSIM_NAMESPACE
    root = etree.Element(_q(SSD_NS, "SystemStructureDescription"), nsmap=nsmap)
    root.set("version", "1.0")
    root.set("name", ssd_identifier(system.name))
    root.set("generationTool", GENERATION_TOOL)
    return root


def _connected_variables(system: System) -> dict[str, list[str]]:
    """Each component's connected variables, in the order the connections first name them."""
    connected: dict[str, list[str]] = {name: [] for name in system.components}
    for connection in system.connections:
        for component, variable in ((connection.start_component, connection.start_variable),
                                    (connection.end_component, connection.end_variable)):
            if variable not in connected[component]:
                connected[component].append(variable)
    return connected


def _connector_unit(variable_name: str, interface: _FmuInterface) -> str | None:
    """The unit a connector declares: the variable's, if its FMU defines it by SI base units
    (an SSP unit needs a BaseUnit; a unit declared by name only is left out)."""
    unit = interface.variables[variable_name].unit
    return unit if unit is not None and interface.units.get(unit) is not None else None


def _connectors(element: etree._Element, name: str, variable_names: list[str],
                interface: _FmuInterface) -> None:
    """A component's Connectors: kind, type and unit from the FMU's modelDescription."""
    connectors = etree.SubElement(element, _q(SSD_NS, "Connectors"))
    for variable_name in variable_names:
        variable = interface.variables[variable_name]
        if variable.type not in _VALUE_TYPES:
            raise SspError(f"connector '{name}.{variable_name}': {variable.type} "
                           "connectors are not supported")
        connector = etree.SubElement(connectors, _q(SSD_NS, "Connector"), name=variable_name,
                                     kind=_KIND_OF_CAUSALITY[variable.causality])
        type_element = etree.SubElement(connector, _q(SSC_NS, variable.type))
        unit = _connector_unit(variable_name, interface) if variable.type == "Real" else None
        if unit is not None:
            type_element.set("unit", unit)


def _units_element(root: etree._Element, connected: dict[str, list[str]],
                   interfaces: dict[str, _FmuInterface]) -> None:
    """ssd:Units: the definition of every unit a connector declares, from its FMU."""
    definitions: dict[str, dict[str, float]] = {}
    for name, variable_names in connected.items():
        interface = interfaces[name]
        for variable_name in variable_names:
            unit = _connector_unit(variable_name, interface)
            if unit is None:
                continue
            definition = interface.units[unit]
            if definitions.setdefault(unit, definition) != definition:
                raise SspError(f"unit '{unit}' of '{name}.{variable_name}' is defined differently "
                               "by another FMU of the system")
    if not definitions:
        return
    units = etree.SubElement(root, _q(SSD_NS, "Units"))
    for unit in sorted(definitions):
        element = etree.SubElement(etree.SubElement(units, _q(SSC_NS, "Unit"), name=unit),
                                   _q(SSC_NS, "BaseUnit"))
        for attribute, value in definitions[unit].items():
            if value != (1.0 if attribute == "factor" else 0):
                element.set(attribute, _format_double(value) if attribute in ("factor", "offset")
                            else str(int(value)))


def _parameter_bindings(element: etree._Element, file_label: str, parameters: dict[str, ParameterValue],
                        types: dict[str, str], parameter_sets: ParameterStorage,
                        parameter_set_name: str, ssv_files: dict[str, etree._Element]) -> None:
    """A component's ParameterBindings: the set inline, or a new .ssv added to ``ssv_files``
    under a file name not yet taken."""
    bindings = etree.SubElement(element, _q(SSD_NS, "ParameterBindings"))
    if parameter_sets == "inline":
        binding = etree.SubElement(bindings, _q(SSD_NS, "ParameterBinding"))
        values = etree.SubElement(binding, _q(SSD_NS, "ParameterValues"))
        values.append(_parameter_set_element(parameter_set_name, parameters, types, None))
        return
    stem = _file_stem(file_label)
    while f"resources/{stem}.ssv" in ssv_files:
        stem += "_"
    relative = f"resources/{stem}.ssv"
    etree.SubElement(bindings, _q(SSD_NS, "ParameterBinding"), source=_uri(relative))
    ssv_files[relative] = _parameter_set_element(parameter_set_name, parameters, types,
                                                 {"ssv": SSV_NS})


def _step_multiple_annotations(element: etree._Element, step_multiple: int,
                               step_size: float | None) -> None:
    """Multi-rate: our StepMultiple, and OSP's StepSizeHint when the base step is known."""
    multiple = etree.SubElement(_annotation(element, MULTIRATE_ANNOTATION),
                                _q(FLEXCOSIM_NAMESPACE, "StepMultiple"))
    multiple.set("value", str(step_multiple))
    if step_size:
        hint = etree.SubElement(_annotation(element, OSP_ANNOTATION), _q(OSP_NAMESPACE, "StepSizeHint"))
        hint.set("value", _format_double(step_multiple * step_size))


def _connections_element(system_element: etree._Element, system: System) -> None:
    if system.connections:
        connections = etree.SubElement(system_element, _q(SSD_NS, "Connections"))
        for connection in system.connections:
            etree.SubElement(connections, _q(SSD_NS, "Connection"),
                             startElement=connection.start_component,
                             startConnector=connection.start_variable,
                             endElement=connection.end_component,
                             endConnector=connection.end_variable)


def _oms_annotation(system_element: etree._Element, step_size: float | None) -> None:
    """OMSimulator's annotation of the root system, last in ssd:System as the schema orders
    it: a weakly coupled system (FixedStepMaster "oms-ma") with the base step. OMSimulator
    takes the system's kind from nothing else (docs/hosting.md#omsimulator)."""
    if not step_size:
        return
    annotations = etree.SubElement(_annotation(system_element, OMS_ANNOTATION),
                                   _q(OMS_NAMESPACE, "Annotations"))
    information = etree.SubElement(annotations, _q(OMS_NAMESPACE, "SimulationInformation"))
    etree.SubElement(information, _q(OMS_NAMESPACE, "FixedStepMaster"), description="oms-ma",
                     stepSize=_format_double(step_size), relativeTolerance="0.0001")


def _default_experiment(root: etree._Element, system: System) -> None:
    """The DefaultExperiment: start/stop time, and the base step as OSP's FixedStepAlgorithm."""
    experiment = etree.SubElement(root, _q(SSD_NS, "DefaultExperiment"))
    experiment.set("startTime", _format_double(system.start_time))
    if system.stop_time is not None:
        experiment.set("stopTime", _format_double(system.stop_time))
    if system.step_size:
        if not (math.isfinite(system.step_size) and system.step_size > 0):
            raise SspError(f"system '{system.name}': step_size must be a positive number")
        algorithm = etree.SubElement(_annotation(experiment, OSP_ANNOTATION),
                                     _q(OSP_NAMESPACE, "Algorithm"))
        etree.SubElement(algorithm, _q(OSP_NAMESPACE, "FixedStepAlgorithm"),
                         baseStepSize=_format_double(system.step_size), numWorkerThreads="0")


def _power_bonds(system_element: etree._Element, system: System) -> None:
    """The system's power bonds, in an OSP annotation of ssd:System after OMSimulator's, which
    must come first (docs/cosimulation.md#power-bonds): OMSimulator refuses root-level
    annotations other than its own, and SSP 1.0 allows one element per ssc:Annotation.
    ``<osp:PowerBond name=".."><osp:Port element=".." effort=".." flow=".."/> x 2``."""
    if not system.power_bonds:
        return
    bonds = etree.SubElement(_annotation(system_element, OSP_ANNOTATION),
                             _q(OSP_NAMESPACE, "PowerBonds"))
    for bond in system.power_bonds:
        for port in bond.ports:
            if port.component not in system.components:
                raise SspError(f"power bond '{bond.name}': no component '{port.component}'")
        element = etree.SubElement(bonds, _q(OSP_NAMESPACE, "PowerBond"), name=bond.name)
        for port in bond.ports:
            etree.SubElement(element, _q(OSP_NAMESPACE, "Port"), element=port.component,
                             effort=port.effort, flow=port.flow)


def _build_document(system: System, sources: dict[str, str], parameter_sets: ParameterStorage,
                    parameter_set_name: str) -> _Document:
    """The SSD (and .ssv roots) of ``system``; FMU sources are the given relative URIs."""
    checked = _checked_copy(system, parameter_sets, parameter_set_name)
    interfaces = check_against_fmus(checked)
    types = _variable_types(checked, interfaces)
    root = _root_element(checked)
    system_element = etree.SubElement(root, _q(SSD_NS, "System"),
                                      name=ssd_identifier(checked.name))
    elements = etree.SubElement(system_element, _q(SSD_NS, "Elements"))
    connected = _connected_variables(checked)
    ssv_files: dict[str, etree._Element] = {}
    for name, component in checked.components.items():
        element = etree.SubElement(elements, _q(SSD_NS, "Component"), name=name,
                                   type=FMU_MIME_TYPE, source=sources[name])
        if connected[name]:
            _connectors(element, name, connected[name], interfaces[name])
        if component.parameters:
            _parameter_bindings(element, f"{checked.name}-{name}", component.parameters, types[name],
                                parameter_sets, parameter_set_name, ssv_files)
        if component.step_multiple != 1:
            _step_multiple_annotations(element, component.step_multiple, checked.step_size)
    _connections_element(system_element, checked)
    _oms_annotation(system_element, checked.step_size)
    _power_bonds(system_element, checked)
    _units_element(root, connected, interfaces)
    _default_experiment(root, checked)
    # Our own output must be valid: a failure here is a bug in this module, caught early.
    _validate(root, "ssd", f"{checked.name} ({SSD_FILE_NAME} being written)")
    for relative, ssv in ssv_files.items():
        _validate(ssv, "ssv", f"{checked.name} ({relative} being written)")
    return _Document(root, ssv_files)


def _serialize(root: etree._Element) -> bytes:
    # The declaration in double quotes, as every SSP tool's own files have it.
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + etree.tostring(
        root, pretty_print=True, encoding="UTF-8", xml_declaration=False)


def _relative_uri(target: Path, base: Path) -> str:
    """``target`` as a URI relative to folder ``base`` (``..`` when it lies outside)."""
    return _uri(Path(os.path.relpath(target.resolve(), base.resolve())).as_posix())


def write_ssd(system: System, path: str | os.PathLike[str], *,
              parameter_sets: ParameterStorage = "inline",
              parameter_set_name: str = DEFAULT_PARAMETER_SET) -> Path:
    """Write ``system`` as an SSP 1.0 .ssd file at ``path``; returns the path.

    FMU sources are written relative to the .ssd's folder, so the file stays valid when the
    folder moves with its FMUs. ``parameter_sets="inline"`` puts each component's parameters
    inside the .ssd; ``"ssv"`` writes one ``resources/<system>-<component>.ssv`` per
    component next to it. Every set is named ``parameter_set_name`` (see the module
    docstring). Connectors, causalities and types come from the FMUs' modelDescription, which
    is also checked against the system (SspError on mismatch). The output is schema-checked.
    """
    path = Path(path)
    sources = {name: _relative_uri(component.fmu, path.parent)
               for name, component in system.components.items()}
    document = _build_document(system, sources, parameter_sets, parameter_set_name)
    for relative, ssv in document.ssv.items():
        write_atomically(path.parent / relative, _serialize(ssv))
    write_atomically(path, _serialize(document.ssd))
    return path


_ZIP_DATE = (1980, 1, 1, 0, 0, 0)  # fixed timestamps: the same system gives the same bytes


def _zip_entry(zf: zipfile.ZipFile, name: str, data: bytes, compress: bool) -> None:
    info = zipfile.ZipInfo(name, date_time=_ZIP_DATE)
    info.compress_type = zipfile.ZIP_DEFLATED if compress else zipfile.ZIP_STORED
    info.external_attr = 0o644 << 16
    zf.writestr(info, data)


def write_ssp(system: System, path: str | os.PathLike[str], *,
              parameter_sets: ParameterStorage = "ssv",
              parameter_set_name: str = DEFAULT_PARAMETER_SET) -> Path:
    """Write ``system`` as a self-contained .ssp archive at ``path``; returns the path.

    The archive holds SystemStructure.ssd at its root and the FMUs (one copy per distinct
    FMU file, under its own name) and, with ``parameter_sets="ssv"`` (the default), one .ssv
    per parameterised component under ``resources/``; ``"inline"`` keeps the parameters in
    the .ssd. Every component's set is named ``parameter_set_name`` (default ``"default"``),
    so that ``ecospy``'s ``init(parameter_set="default")`` applies all of them. The archive
    is written atomically, and its bytes depend only on the
    system (fixed zip timestamps), so rebuilding an unchanged system changes nothing.
    """
    path = Path(path)
    fmu_entries: dict[Path, str] = {}
    sources: dict[str, str] = {}
    taken: set[str] = set()
    for name, component in system.components.items():
        fmu = component.fmu.resolve()
        if fmu not in fmu_entries:
            entry = f"resources/{component.fmu.name}"
            counter = 2
            while entry in taken:
                entry = f"resources/{component.fmu.stem}-{counter}{component.fmu.suffix}"
                counter += 1
            taken.add(entry)
            fmu_entries[fmu] = entry
        sources[name] = _uri(fmu_entries[fmu])
    document = _build_document(system, sources, parameter_sets, parameter_set_name)

    with atomic_file(path) as stream, zipfile.ZipFile(stream, "w") as zf:
        _zip_entry(zf, SSD_FILE_NAME, _serialize(document.ssd), compress=True)
        for relative, ssv in document.ssv.items():
            _zip_entry(zf, relative, _serialize(ssv), compress=True)
        for fmu, entry in fmu_entries.items():
            _zip_entry(zf, entry, fmu.read_bytes(), compress=False)  # already a zip
    return path


def write_ssv(path: str | os.PathLike[str], parameters: dict[str, ParameterValue], *,
              name: str = DEFAULT_PARAMETER_SET, fmu: str | os.PathLike[str] | None = None) -> Path:
    """Write one parameter set as an .ssv file; returns the path.

    With ``fmu``, each value is written with the type of the FMU variable of the same name
    (an int for a Real variable becomes ssv:Real, as libcosim needs the exact type) and
    unknown names are refused; without it the Python types decide (float -> Real, int ->
    Integer, bool -> Boolean, str -> String).
    """
    path = Path(path)
    values = dict(parameters)
    if fmu is not None:
        interface = _fmu_interface(Path(fmu), f"parameter set '{path.name}'")
        types = {}
        for variable_name, value in values.items():
            variable = interface.variables.get(variable_name)
            if variable is None:
                raise SspError(f"{path}: parameter '{variable_name}': {Path(fmu).name} has no "
                               f"variable '{variable_name}'")
            try:
                values[variable_name] = coerce_value(value, variable)
            except ValueError as error:
                raise SspError(f"{path}: parameter '{variable_name}' {error}") from None
            types[variable_name] = "Integer" if variable.type == "Enumeration" else variable.type
    else:
        types = {k: value_type_name(v) for k, v in values.items()}
        unknown = [k for k, t in types.items() if t not in _VALUE_TYPES]
        if unknown:
            raise SspError(f"{path}: parameter '{unknown[0]}' has a value of type "
                           f"{types[unknown[0]]} (Real, Integer, Boolean or String expected)")
    root = _parameter_set_element(name, values, types, {"ssv": SSV_NS})
    _validate(root, "ssv", str(path))
    write_atomically(path, _serialize(root))
    return path

