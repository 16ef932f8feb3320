"""Reading SSP 1.0: an .ssp / folder / .ssd into a System, and single .ssv parameter sets.
"""

from __future__ import annotations

import math
import os
import re
from collections.abc import Iterator
from dataclasses import dataclass, replace
from pathlib import Path

from lxml import etree

from flexcosim.system.model import Connection, ParameterValue, PowerBond, PowerBondPort, System
from flexcosim.system.ssp.archive import _locate, _Location, _resolve_uri
from flexcosim.system.ssp.validation import _Origin, _Origins, check_against_fmus
from flexcosim.system.ssp.xmltools import (
    _VALUE_TYPES,
    FLEXCOSIM_NAMESPACE,
    FMU_MIME_TYPE,
    MULTIRATE_ANNOTATION,
    OSP_ANNOTATION,
    OSP_NAMESPACE,
    PARAMETER_SET_MIME_TYPE,
    SSC_NS,
    SSD_NS,
    SSV_NS,
    _clark_to_prefixed,
    _parse_xml,
    _q,
    _raise,
    _validate,
)


def _children(element: etree._Element, namespace: str, local: str) -> list[etree._Element]:
    return element.findall(_q(namespace, local))


def _child(element: etree._Element, namespace: str, local: str) -> etree._Element | None:
    return element.find(_q(namespace, local))


def _annotations(element: etree._Element, annotation_type: str) -> Iterator[etree._Element]:
    """The ssc:Annotation children of ``element``'s ssd:Annotations with the given type."""
    container = _child(element, SSD_NS, "Annotations")
    if container is None:
        return
    for annotation in _children(container, SSC_NS, "Annotation"):
        if annotation.get("type") == annotation_type:
            yield annotation


def _float_attribute(element: etree._Element, name: str, where: str) -> float:
    text = element.get(name)
    try:
        value = float(text) if text is not None else math.nan
    except ValueError:
        value = math.nan
    if not math.isfinite(value) or value <= 0.0:
        tag = _clark_to_prefixed(element.tag)
        _raise(where, element.sourceline, f"{tag}: {name}=\"{text}\" must be a positive number")
    return value


def _parameter_value(parameter: etree._Element, where: str) -> ParameterValue:
    """The value of an ssv:Parameter (already schema-valid) as a Python value."""
    for child in parameter:
        if not isinstance(child.tag, str) or etree.QName(child).namespace != SSV_NS:
            continue
        local = etree.QName(child).localname
        text = child.get("value", "")
        try:
            if local == "Real":
                return float(text)
            if local == "Integer":
                return int(text)
        except ValueError:  # only reachable with validate=False
            _raise(where, child.sourceline, f"parameter '{parameter.get('name')}': '{text}' is "
                   f"not a valid ssv:{local} value")
        if local == "Boolean":
            return text.strip() in ("true", "1")
        if local == "String":
            return text
        if local == "Enumeration":  # an item name, mapped to its integer against the FMU
            return text.strip()
        if local == "Binary":
            _raise(where, child.sourceline, f"parameter '{parameter.get('name')}': ssv:Binary "
                   "values are not supported (use Integer, Real, Boolean, String or Enumeration)")
    _raise(where, parameter.sourceline, f"parameter '{parameter.get('name')}' has no value")


@dataclass
class _BoundValue:
    name: str
    value: ParameterValue
    origin: _Origin


def _parameter_set_values(parameter_set: etree._Element, prefix: str, where: str) -> list[_BoundValue]:
    values = []
    parameters = _child(parameter_set, SSV_NS, "Parameters")
    for parameter in _children(parameters, SSV_NS, "Parameter") if parameters is not None else []:
        value = _parameter_value(parameter, where)
        values.append(_BoundValue(prefix + parameter.get("name", ""), value,
                                  _Origin(where, parameter.sourceline)))
    return values


def _bindings(element: etree._Element, location: _Location, where: str, owner: str,
              validate: bool, parameter_set: str | None) -> list[_BoundValue]:
    """All values of ``element``'s parameter bindings, in document order (later wins)."""
    values: list[_BoundValue] = []
    container = _child(element, SSD_NS, "ParameterBindings")
    if container is None:
        return values
    for binding in _children(container, SSD_NS, "ParameterBinding"):
        line = binding.sourceline
        mime = binding.get("type", PARAMETER_SET_MIME_TYPE)
        if mime != PARAMETER_SET_MIME_TYPE:
            _raise(where, line, f"{owner}: parameter binding of type '{mime}' is not supported")
        if binding.get("sourceBase", "SSD") != "SSD":
            _raise(where, line, f"{owner}: parameter binding with sourceBase=\"component\" is not "
                   "supported")
        if _child(binding, SSD_NS, "ParameterMapping") is not None:
            _raise(where, line, f"{owner}: parameter mappings are not supported")
        prefix = binding.get("prefix", "")
        source = binding.get("source")
        if source:
            path = _resolve_uri(source, location, where, line, owner)
            ssv_where = location.name(path)
            if not path.is_file():
                _raise(where, line, f"{owner}: parameter set '{source}' not found")
            root = _parse_xml(path, ssv_where)
            if validate:
                _validate(root, "ssv", ssv_where)
            elif root.tag != _q(SSV_NS, "ParameterSet"):
                _raise(ssv_where, root.sourceline, "the root element is not ssv:ParameterSet")
            sets = [(root, ssv_where)]
        else:
            inline = _child(binding, SSD_NS, "ParameterValues")
            sets = [(s, where) for s in
                    (_children(inline, SSV_NS, "ParameterSet") if inline is not None else [])]
        for parameter_set_element, set_where in sets:
            if parameter_set is not None and parameter_set_element.get("name") != parameter_set:
                continue
            values.extend(_parameter_set_values(parameter_set_element, prefix, set_where))
    return values


def _connector_type(connector: etree._Element) -> str | None:
    for local in (*_VALUE_TYPES, "Enumeration", "Binary"):
        if _child(connector, SSC_NS, local) is not None:
            return local
    return None


def _read_component(element: etree._Element, system: System, origins: _Origins,
                    location: _Location, where: str, validate: bool,
                    parameter_set: str | None) -> list[_BoundValue]:
    name = element.get("name", "")
    line = element.sourceline
    what = f"component '{name}'"
    if name in system.components:
        _raise(where, line, f"{what} is defined twice")
    _check_component_kind(element, where, what)
    source = element.get("source", "")
    fmu = _resolve_uri(source, location, where, line, what)
    if not fmu.is_file():
        _raise(where, line, f"{what}: FMU '{source}' not found")
    system.add_component(name, fmu, step_multiple=_step_multiple(element, system, where, what))
    origins.components[name] = _Origin(where, line)
    _read_connectors(element, name, origins, where)
    return _bindings(element, location, where, what, validate, parameter_set)


def _check_component_kind(element: etree._Element, where: str, what: str) -> None:
    """Only co-simulation FMUs are components we run."""
    mime = element.get("type", FMU_MIME_TYPE)
    if mime != FMU_MIME_TYPE:
        _raise(where, element.sourceline, f"{what}: components of type '{mime}' are not supported "
               f"(only FMUs, {FMU_MIME_TYPE})")
    if element.get("implementation", "any") == "ModelExchange":
        _raise(where, element.sourceline, f"{what}: implementation=\"ModelExchange\" is not "
               "supported (co-simulation only)")


def _step_multiple(element: etree._Element, system: System, where: str, what: str) -> int:
    """The component's step multiple: our fc:StepMultiple, else OSP's StepSizeHint over the
    base step, else 1."""
    step_multiple = 1
    annotated = False
    for annotation in _annotations(element, MULTIRATE_ANNOTATION):
        multiple = _child(annotation, FLEXCOSIM_NAMESPACE, "StepMultiple")
        if multiple is None:
            continue
        text = multiple.get("value", "")
        if not re.fullmatch(r"\s*\+?\d+\s*", text) or int(text) < 1:
            _raise(where, multiple.sourceline, f"{what}: fc:StepMultiple value=\"{text}\" must be "
                   "an integer >= 1")
        step_multiple, annotated = int(text), True
    if not annotated and system.step_size:
        for annotation in _annotations(element, OSP_ANNOTATION):
            hint = _child(annotation, OSP_NAMESPACE, "StepSizeHint")
            if hint is not None:
                ratio = _float_attribute(hint, "value", where) / system.step_size
                if abs(ratio - round(ratio)) > 1e-9 * max(1.0, ratio) or round(ratio) < 1:
                    _raise(where, hint.sourceline, f"{what}: osp:StepSizeHint is not a whole "
                           f"multiple of the base step {system.step_size!r}")
                step_multiple = round(ratio)
    return step_multiple


def _read_connectors(element: etree._Element, name: str, origins: _Origins, where: str) -> None:
    """Record each connector's kind, type and origin (checked against the FMU later)."""
    connectors = _child(element, SSD_NS, "Connectors")
    for connector in _children(connectors, SSD_NS, "Connector") if connectors is not None else []:
        connector_name = connector.get("name", "")
        key = (name, connector_name)
        if key in origins.connectors:
            _raise(where, connector.sourceline, f"connector '{name}.{connector_name}' is "
                   "declared twice")
        origins.connectors[key] = (connector.get("kind", ""), _connector_type(connector),
                                   _Origin(where, connector.sourceline))


def _read_connection(element: etree._Element, system: System, origins: _Origins,
                     where: str) -> None:
    line = element.sourceline
    start = (element.get("startElement"), element.get("startConnector", ""))
    end = (element.get("endElement"), element.get("endConnector", ""))
    text = f"{start[0] or '(system)'}.{start[1]} -> {end[0] or '(system)'}.{end[1]}"
    for component, connector in (start, end):
        if not component:
            _raise(where, line, f"connection {text}: connections to the system's own connectors "
                   "are not supported (startElement and endElement are needed)")
        if component not in system.components:
            _raise(where, line, f"connection {text}: unknown component '{component}'")
        if (component, connector) not in origins.connectors:
            _raise(where, line, f"connection {text}: component '{component}' declares no "
                   f"connector '{connector}'")
    for local in ("LinearTransformation", "BooleanMappingTransformation",
                  "IntegerMappingTransformation", "EnumerationMappingTransformation"):
        if _child(element, SSC_NS, local) is not None:
            _raise(where, line, f"connection {text}: ssc:{local} is not supported")
    assert start[0] is not None and end[0] is not None
    system.connections.append(Connection(start[0], start[1], end[0], end[1]))
    origins.connections.append(_Origin(where, line))


def _read_default_experiment(root: etree._Element, system: System, where: str) -> None:
    experiment = _child(root, SSD_NS, "DefaultExperiment")
    if experiment is None:
        return
    try:
        if experiment.get("startTime") is not None:
            system.start_time = float(experiment.get("startTime"))
        if experiment.get("stopTime") is not None:
            system.stop_time = float(experiment.get("stopTime"))
    except ValueError:  # only reachable with validate=False
        _raise(where, experiment.sourceline, "ssd:DefaultExperiment: startTime and stopTime must "
               "be numbers")
    if system.stop_time is not None:
        if system.stop_time < system.start_time:
            _raise(where, experiment.sourceline, "ssd:DefaultExperiment: stopTime is before "
                   "startTime")
    for annotation in _annotations(experiment, OSP_ANNOTATION):
        algorithms = list(annotation.iter(_q(OSP_NAMESPACE, "FixedStepAlgorithm")))
        if algorithms:
            system.step_size = _float_attribute(algorithms[0], "baseStepSize", where)


def _read_power_bonds(element: etree._Element, system: System, where: str) -> None:
    """The power bonds of ``element``'s OSP annotation: ssd:System's, where
    flexcosim.system.ssp.writing._power_bonds writes them, or the root's, where archives written
    before it did (docs/cosimulation.md#power-bonds)."""
    for annotation in _annotations(element, OSP_ANNOTATION):
        for bond in annotation.iter(_q(OSP_NAMESPACE, "PowerBond")):
            ports = [PowerBondPort(p.get("element", ""), p.get("effort", ""), p.get("flow", ""))
                     for p in bond.iter(_q(OSP_NAMESPACE, "Port"))]
            if len(ports) != 2 or not all(p.component and p.effort and p.flow for p in ports):
                _raise(where, bond.sourceline, f"osp:PowerBond '{bond.get('name')}': needs two "
                       "osp:Port elements with element, effort and flow")
            system.power_bonds.append(PowerBond(bond.get("name", ""), (ports[0], ports[1])))


def _load(path: str | os.PathLike[str], validate: bool, check_fmus: bool,
          parameter_set: str | None, cache_dir: str | os.PathLike[str] | None) -> System:
    given = Path(path)
    location = _locate(given, Path(cache_dir) if cache_dir is not None else None)
    where = location.name(location.ssd)
    root = _parse_xml(location.ssd, where)
    if validate:
        _validate(root, "ssd", where)
    elif root.tag != _q(SSD_NS, "SystemStructureDescription"):
        _raise(where, root.sourceline, "the root element is not ssd:SystemStructureDescription")
    system_element = _child(root, SSD_NS, "System")
    if system_element is None:
        _raise(where, root.sourceline, "no ssd:System")
    system = System(name=system_element.get("name") or root.get("name") or "system",
                    source=given)
    _read_default_experiment(root, system, where)
    _read_power_bonds(system_element, system, where)
    _read_power_bonds(root, system, where)
    origins = _Origins()
    bound = _read_elements(system_element, system, origins, location, where, validate, parameter_set)
    connections = _child(system_element, SSD_NS, "Connections")
    for connection in _children(connections, SSD_NS, "Connection") if connections is not None else []:
        _read_connection(connection, system, origins, where)
    bound += _system_bindings(system_element, system, location, where, validate, parameter_set)
    for component, value in bound:
        system.components[component].parameters[value.name] = value.value
        origins.parameters[(component, value.name)] = value.origin
    if check_fmus:
        check_against_fmus(system, origins)
    return system


def _read_elements(system_element: etree._Element, system: System, origins: _Origins,
                   location: _Location, where: str, validate: bool,
                   parameter_set: str | None) -> list[tuple[str, _BoundValue]]:
    """Add the system's components; returns their bound parameter values, by component."""
    bound: list[tuple[str, _BoundValue]] = []
    elements = _child(system_element, SSD_NS, "Elements")
    for element in elements if elements is not None else []:
        if not isinstance(element.tag, str):
            continue
        if element.tag == _q(SSD_NS, "Component"):
            values = _read_component(element, system, origins, location, where, validate,
                                     parameter_set)
            bound.extend((element.get("name", ""), value) for value in values)
        else:
            local = etree.QName(element).localname
            _raise(where, element.sourceline, f"ssd:{local} '{element.get('name')}': only FMU "
                   "components are supported inside a system (no nested systems or signal "
                   "dictionaries)")
    if system_element.find(f"{_q(SSD_NS, 'SignalDictionaries')}") is not None:
        _raise(where, system_element.sourceline, "signal dictionaries are not supported")
    return bound


def _system_bindings(system_element: etree._Element, system: System, location: _Location,
                     where: str, validate: bool,
                     parameter_set: str | None) -> list[tuple[str, _BoundValue]]:
    """System-level bindings name 'component.variable' (after their prefix) and take
    precedence over the components' own bindings (SSP 1.0, ParameterBinding)."""
    bound = []
    for value in _bindings(system_element, location, where, f"system '{system.name}'",
                           validate, parameter_set):
        component, _, variable = value.name.partition(".")
        if component not in system.components or not variable:
            raise value.origin.error(f"parameter '{value.name}' of system '{system.name}': "
                                     f"unknown component '{component}' (names on the system level "
                                     "are component.variable)")
        bound.append((component, replace(value, name=variable)))
    return bound


def read_system(path: str | os.PathLike[str], *, validate: bool = True, check_fmus: bool = True,
                parameter_set: str | None = None,
                cache_dir: str | os.PathLike[str] | None = None) -> System:
    """Read an SSP 1.0 system into a :class:`System`.

    ``path`` is an ``.ssp`` archive, a folder holding ``SystemStructure.ssd``, or an ``.ssd``
    file. Sources are resolved relative to the .ssd's folder; an archive is extracted once
    into ``cache_dir`` (default :func:`default_cache_dir`), in a folder named after its content
    hash, and the components' ``fmu`` paths point into that folder.

    ``validate``: check the .ssd and every .ssv against the SSP 1.0 schemas.
    ``check_fmus``: check connectors, connections and parameters against each FMU's
    modelDescription.xml (variables exist, causalities and types fit), and convert parameter
    values to the variables' types. ``parameter_set``: apply only the parameter sets of that
    name (as ecos and libcosim select them); by default every binding is applied, later ones
    and system-level ones taking precedence, as SSP specifies.

    Raises SspError (a SystemDefinitionError) with a one-line message naming the file and line.
    """
    return _load(path, validate, check_fmus, parameter_set, cache_dir)


def read_ssv(path: str | os.PathLike[str], *, validate: bool = True) -> dict[str, ParameterValue]:
    """The parameters of one .ssv parameter set, as ``{name: value}`` (schema-checked)."""
    path = Path(path)
    root = _parse_xml(path, str(path))
    if validate:
        _validate(root, "ssv", str(path))
    elif root.tag != _q(SSV_NS, "ParameterSet"):
        _raise(str(path), root.sourceline, "the root element is not ssv:ParameterSet")
    return {v.name: v.value for v in _parameter_set_values(root, "", str(path))}


def validate_ssp(path: str | os.PathLike[str], *, check_fmus: bool = True,
                 cache_dir: str | os.PathLike[str] | None = None) -> None:
    """Check an .ssp / folder / .ssd: the schemas, the structure and (``check_fmus``) the FMUs.

    Raises SspError on the first problem; returns None when the system is usable.
    """
    _load(path, True, check_fmus, None, cache_dir)
