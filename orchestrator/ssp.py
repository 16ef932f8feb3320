"""Read, write and validate SSP 1.0 systems (System Structure and Parameterization).

An SSP system is the project's public exchange format (design/interfaces.md): any SSP tool
(libcosim, ecos, FMPy) must load the archives we build and run the same scenario, and our
own master must load archives written by others. This module maps SSP 1.0 onto the system
model of :mod:`orchestrator.system` and back:

- :func:`read_system` reads an ``.ssp`` archive, an unpacked folder or an ``.ssd`` file into
  a :class:`~orchestrator.system.System`, after validating every XML file it reads against the
  SSP 1.0 schemas that ship inside FMPy;
- :func:`write_ssd` / :func:`write_ssp` write a system as a valid SystemStructure.ssd or as a
  self-contained ``.ssp`` archive (FMUs copied into ``resources/``);
- :func:`validate_ssp` checks a file without building a System for the caller;
- :func:`read_ssv` / :func:`write_ssv` read and write a single parameter set (``.ssv``).

Every problem is raised as :class:`SspError`, whose message is one line naming the file, the
line and the problem, e.g.
``example1.ssp!/SystemStructure.ssd, line 12: Element 'ssd:Connection': The attribute
'startConnector' is required but missing.`` (files inside an archive are named
``ARCHIVE!/MEMBER``).

What is supported, and why the rest is refused rather than ignored
------------------------------------------------------------------
Supported: one flat system of FMU components (``application/x-fmu-sharedlibrary``);
connections between component connectors; parameter bindings on components and on the
system, inline (``ssd:ParameterValues/ssv:ParameterSet``) or by reference to ``.ssv`` files,
with the ``prefix`` attribute; Real, Integer, Boolean and String values; the
DefaultExperiment (startTime, stopTime) and the step annotations below. Refused with an
SspError: nested systems, components that are not FMUs, connections to system connectors,
signal dictionaries, parameter mappings, connection transformations and Enumeration/Binary
values. Each of them would change what the system computes, so dropping it silently would run
a different scenario than the file describes.

Annotations (other tools ignore annotation types they do not know)
------------------------------------------------------------------
Base step, inside ``ssd:DefaultExperiment`` -> ``System.step_size``: the Open Simulation
Platform annotation, in the form libcosim reads::

    <ssd:Annotations>
      <ssc:Annotation type="com.opensimulationplatform">
        <osp:Algorithm>
          <osp:FixedStepAlgorithm baseStepSize="0.001" numWorkerThreads="0"/>
        </osp:Algorithm>
      </ssc:Annotation>
    </ssd:Annotations>

(``xmlns:osp="http://opensimulationplatform.com/SSP/OSPAnnotations"``). The reader also
accepts ``osp:FixedStepAlgorithm`` directly inside ``ssc:Annotation``, but the writer never
produces that form: libcosim rejects it ("No such node (osp:Algorithm)").

Multi-rate, inside ``ssd:Component`` -> ``Component.step_multiple`` (flexcosim's own)::

    <ssd:Annotations>
      <ssc:Annotation type="org.flexcosim.multirate">
        <fc:StepMultiple value="5"/>
      </ssc:Annotation>
    </ssd:Annotations>

(``xmlns:fc="http://flexcosim.org/SSP/Annotations"``; ``value`` is an integer >= 1: the
component is stepped every ``value`` base steps, with a step of ``value * baseStepSize``).
Next to it the writer puts the equivalent OSP hint,
``<ssc:Annotation type="com.opensimulationplatform"><osp:StepSizeHint value="0.005"/>``, so
that libcosim runs the same multi-rate schedule; when a file has only the OSP hint, the reader
derives ``step_multiple`` from it.

Parameter-set names
-------------------
Every component's parameter set gets the same name, ``parameter_set_name`` of
:func:`write_ssp` (default :data:`DEFAULT_PARAMETER_SET`, ``"default"``). ecos applies a set
only when it is named in ``init(parameter_set=...)`` and ignores unknown names silently, so one
common name lets one ``init(parameter_set="default")`` apply them all; libcosim applies each
component's first set by default. A scenario name (e.g. ``"example1-atsmc"``) works as well.

Prefixes
--------
The writer uses exactly the prefixes ``ssd``, ``ssc``, ``ssv``, ``osp`` and ``fc``: libcosim
(boost property_tree) and ecos (pugixml) match qualified names literally, so an SSD with other
prefixes, valid as XML, would not load there. The reader accepts any prefix.
"""

from __future__ import annotations

import hashlib
import math
import os
import re
import shutil
import tempfile
import threading
import zipfile
from collections.abc import Iterator
from dataclasses import dataclass, field, replace
from functools import cache, lru_cache
from pathlib import Path, PurePosixPath
from typing import Literal, NoReturn
from urllib.parse import quote, unquote, urlsplit
from urllib.request import url2pathname

from lxml import etree

from orchestrator.system import (
    Connection,
    ParameterValue,
    System,
    SystemDefinitionError,
)

__all__ = [
    "DEFAULT_PARAMETER_SET",
    "FLEXCOSIM_NAMESPACE",
    "MULTIRATE_ANNOTATION",
    "OSP_ANNOTATION",
    "OSP_NAMESPACE",
    "SspError",
    "default_cache_dir",
    "read_ssv",
    "read_system",
    "validate_ssp",
    "write_ssd",
    "write_ssp",
    "write_ssv",
]

SSD_NS = "http://ssp-standard.org/SSP1/SystemStructureDescription"
SSC_NS = "http://ssp-standard.org/SSP1/SystemStructureCommon"
SSV_NS = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
SSM_NS = "http://ssp-standard.org/SSP1/SystemStructureParameterMapping"
SSB_NS = "http://ssp-standard.org/SSP1/SystemStructureSignalDictionary"
OSP_NAMESPACE = "http://opensimulationplatform.com/SSP/OSPAnnotations"
FLEXCOSIM_NAMESPACE = "http://flexcosim.org/SSP/Annotations"

#: ssc:Annotation type of the OSP annotations (base step, step-size hints).
OSP_ANNOTATION = "com.opensimulationplatform"
#: ssc:Annotation type of flexcosim's per-component step multiple.
MULTIRATE_ANNOTATION = "org.flexcosim.multirate"
#: Name given to every component's parameter set unless the caller chooses another.
DEFAULT_PARAMETER_SET = "default"

FMU_MIME_TYPE = "application/x-fmu-sharedlibrary"
PARAMETER_SET_MIME_TYPE = "application/x-ssp-parameter-set"
SSD_FILE_NAME = "SystemStructure.ssd"
GENERATION_TOOL = "flexcosim"

_PREFIXES = {SSD_NS: "ssd", SSC_NS: "ssc", SSV_NS: "ssv", SSM_NS: "ssm", SSB_NS: "ssb",
             OSP_NAMESPACE: "osp", FLEXCOSIM_NAMESPACE: "fc"}
_SSD_NSMAP = {"ssd": SSD_NS, "ssc": SSC_NS, "ssv": SSV_NS}
_VALUE_TYPES = ("Real", "Integer", "Boolean", "String")

ParameterStorage = Literal["inline", "ssv"]


class SspError(SystemDefinitionError):
    """An SSP file that cannot be read or written; the message is one line naming the file
    (``ARCHIVE!/MEMBER`` inside an archive), the line when known, and the problem."""


def _q(namespace: str, local: str) -> str:
    return f"{{{namespace}}}{local}"


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


def _located(where: str, line: int | None, message: str) -> str:
    location = f"{where}, line {line}" if line else where
    return f"{location}: {_one_line(message)}"


# --------------------------------------------------------------------------------------------
# Schemas and XML parsing
# --------------------------------------------------------------------------------------------

def _schema_dir() -> Path:
    import fmpy  # only for the location of the SSP schemas it ships

    return Path(fmpy.__file__).resolve().parent / "ssp" / "schema"


# The normative SSD schema (XML Schema 1.0) leaves the contents of ssd:ParameterValues and
# ssc:Annotation to lax wildcards. A wrapper that also imports the parameter-value and mapping
# schemas makes the validator check inline ssv:ParameterSet elements against their own schema
# (lax = validate what a loaded schema declares), with line numbers in the .ssd itself.
_SSD_WRAPPER = f"""<xs:schema xmlns:xs="http://www.w3.org/2001/XMLSchema">
  <xs:import namespace="{SSD_NS}" schemaLocation="SystemStructureDescription.xsd"/>
  <xs:import namespace="{SSV_NS}" schemaLocation="SystemStructureParameterValues.xsd"/>
  <xs:import namespace="{SSM_NS}" schemaLocation="SystemStructureParameterMapping.xsd"/>
</xs:schema>"""

_schema_lock = threading.Lock()


@cache
def _schema(kind: Literal["ssd", "ssv"]) -> etree.XMLSchema:
    folder = _schema_dir()
    if kind == "ssd":
        wrapper = etree.fromstring(_SSD_WRAPPER.encode(),
                                   base_url=(folder / "flexcosim-ssd-wrapper.xsd").as_uri())
        return etree.XMLSchema(wrapper)
    return etree.XMLSchema(etree.parse(str(folder / "SystemStructureParameterValues.xsd")))


def _clark_to_prefixed(message: str) -> str:
    """'{http://...SystemStructureDescription}Connection' -> 'ssd:Connection'."""
    def prefixed(match: re.Match[str]) -> str:
        prefix = _PREFIXES.get(match.group(1))
        return f"{prefix}:" if prefix else match.group(0)
    return re.sub(r"\{([^}]*)\}", prefixed, message)


def _validate(root: etree._Element, kind: Literal["ssd", "ssv"], where: str) -> None:
    """Validate against the SSP 1.0 schema; raise SspError naming the first violation."""
    schema = _schema(kind)
    with _schema_lock:
        if schema.validate(root):
            return
        errors = list(schema.error_log)
    first = errors[0]
    message = _clark_to_prefixed(first.message)
    if len(errors) > 1:
        message += f" ({len(errors) - 1} further schema error{'s' if len(errors) > 2 else ''})"
    raise SspError(_located(where, first.line, message))


def _parse_xml(path: Path, where: str) -> etree._Element:
    """Parse an XML file (no entities, no network) or raise a one-line SspError."""
    parser = etree.XMLParser(resolve_entities=False, no_network=True, remove_comments=True)
    try:
        return etree.parse(str(path), parser).getroot()
    except etree.XMLSyntaxError as error:
        message = re.sub(r", line \d+, column \d+$", "", error.msg or str(error))
        _raise(where, error.lineno, f"malformed XML: {message}")
    except OSError as error:
        _raise(where, None, f"cannot read the file ({error.strerror or error})")


def _raise(where: str, line: int | None, message: str) -> NoReturn:
    raise SspError(_located(where, line, message))


# --------------------------------------------------------------------------------------------
# Locating the SSD: archive (extracted once into a cache), folder or file
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class _Location:
    """Where the SSD is on disk and how files are named in messages."""

    ssd: Path                  # the SystemStructure.ssd (or other .ssd) on disk
    base: Path                 # the folder relative URIs are resolved against
    label: str                 # how the base folder is named in messages
    separator: str             # "!/" inside an archive, "/" on disk
    archive_root: Path | None  # extraction folder of an archive: sources must stay inside

    def name(self, path: Path) -> str:
        """The message name of a file under ``base`` (else its own path)."""
        try:
            relative = path.resolve().relative_to(self.base.resolve())
        except ValueError:
            return str(path)
        if self.label in ("", "."):
            return relative.as_posix()
        return f"{self.label}{self.separator}{relative.as_posix()}"


def default_cache_dir() -> Path:
    """Where archives are extracted: $FLEXCOSIM_CACHE_DIR, else $XDG_CACHE_HOME/flexcosim/ssp,
    else ~/.cache/flexcosim/ssp."""
    explicit = os.environ.get("FLEXCOSIM_CACHE_DIR")
    if explicit:
        return Path(explicit)
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".cache") / "flexcosim" / "ssp"


def _extract_archive(archive: Path, cache_dir: Path | None) -> Path:
    """Extract ``archive`` once into a folder named after its content hash; return the folder.

    Content addressing makes the extraction reusable across reads, runs and processes (a
    study's workers read the same archive), and a changed archive gets a new folder. The
    folder is filled under a temporary name and renamed into place, so concurrent readers
    never see a half-extracted archive.
    """
    where = str(archive)
    digest = hashlib.sha256()
    try:
        with archive.open("rb") as stream:
            for chunk in iter(lambda: stream.read(1 << 20), b""):
                digest.update(chunk)
    except OSError as error:
        _raise(where, None, f"cannot read the archive ({error.strerror or error})")
    root = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    target = root / f"{archive.stem}-{digest.hexdigest()[:16]}"
    if (target / SSD_FILE_NAME).is_file():
        return target
    root.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=".extract-", dir=root))
    try:
        try:
            with zipfile.ZipFile(archive) as zf:
                names = zf.namelist()
                if SSD_FILE_NAME not in names:
                    _raise(where, None, f"no {SSD_FILE_NAME} at the root of the archive")
                for name in names:
                    member = PurePosixPath(name)
                    if member.is_absolute() or ".." in member.parts or ":" in name:
                        _raise(where, None, f"archive member '{name}' points outside the archive")
                zf.extractall(staging)
        except zipfile.BadZipFile as error:
            _raise(where, None, f"not an SSP archive (zip): {error}")
        try:
            staging.rename(target)
        except OSError:
            if not (target / SSD_FILE_NAME).is_file():  # not a concurrent reader's result
                raise
    finally:
        if staging.exists():
            shutil.rmtree(staging, ignore_errors=True)
    return target


def _locate(path: Path, cache_dir: Path | None) -> _Location:
    where = str(path)
    if path.is_dir():
        ssd = path / SSD_FILE_NAME
        if not ssd.is_file():
            _raise(where, None, f"folder has no {SSD_FILE_NAME}")
        return _Location(ssd, path, where.rstrip("/"), "/", None)
    if not path.exists():
        _raise(where, None, "no such file or folder")
    if path.suffix.lower() == ".ssd":
        return _Location(path, path.parent, str(path.parent), "/", None)
    folder = _extract_archive(path, cache_dir)
    return _Location(folder / SSD_FILE_NAME, folder, where, "!/", folder)


def _resolve_uri(uri: str, location: _Location, where: str, line: int | None, what: str) -> Path:
    """Resolve a component or parameter source URI relative to the SSD's folder."""
    parts = urlsplit(uri)
    if parts.fragment:
        _raise(where, line, f"{what}: source '{uri}' selects a fragment, which is not supported")
    if parts.scheme == "file":
        return Path(url2pathname(unquote(parts.path)))
    if parts.scheme or parts.netloc:
        _raise(where, line, f"{what}: source '{uri}' is not a relative or file: URI")
    resolved = (location.base / unquote(parts.path)).resolve()
    if location.archive_root is not None:
        try:
            resolved.relative_to(location.archive_root.resolve())
        except ValueError:
            _raise(where, line, f"{what}: source '{uri}' points outside the archive")
    return resolved


# --------------------------------------------------------------------------------------------
# What an FMU offers (from its modelDescription.xml, through FMPy)
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class _Variable:
    name: str
    type: str          # Real, Integer, Enumeration, Boolean, String
    causality: str
    variability: str


@dataclass(frozen=True)
class _FmuInterface:
    model_name: str
    co_simulation: bool
    variables: dict[str, _Variable]


@lru_cache(maxsize=64)
def _read_interface(path: str, _mtime_ns: int, _size: int) -> _FmuInterface:
    from fmpy import read_model_description

    description = read_model_description(path, validate=False)
    variables = {v.name: _Variable(v.name, v.type, v.causality, v.variability)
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
                       f"{_one_line(error)}") from None
    if not interface.co_simulation:
        raise SspError(f"{context}: '{fmu.name}' is not a co-simulation FMU")
    return interface


_KIND_OF_CAUSALITY = {"input": "input", "output": "output", "parameter": "parameter",
                      "calculatedParameter": "calculatedParameter"}


def _coerce(value: ParameterValue, variable: _Variable) -> ParameterValue:
    """``value`` converted to the FMU variable's type, or ValueError if it does not fit.

    An int is accepted for a Real (it is exact); a float for an Integer only when integral.
    bool is kept apart from numbers: True for a Real is almost surely a mistake.
    """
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


# --------------------------------------------------------------------------------------------
# Reading
# --------------------------------------------------------------------------------------------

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
        if local in ("Enumeration", "Binary"):
            _raise(where, child.sourceline, f"parameter '{parameter.get('name')}': ssv:{local} "
                   "values are not supported (use Integer, Real, Boolean or String)")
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
    mime = element.get("type", FMU_MIME_TYPE)
    if mime != FMU_MIME_TYPE:
        _raise(where, line, f"{what}: components of type '{mime}' are not supported (only FMUs, "
               f"{FMU_MIME_TYPE})")
    if element.get("implementation", "any") == "ModelExchange":
        _raise(where, line, f"{what}: implementation=\"ModelExchange\" is not supported "
               "(co-simulation only)")
    source = element.get("source", "")
    fmu = _resolve_uri(source, location, where, line, what)
    if not fmu.is_file():
        _raise(where, line, f"{what}: FMU '{source}' not found")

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

    system.add_component(name, fmu, step_multiple=step_multiple)
    origins.components[name] = _Origin(where, line)

    connectors = _child(element, SSD_NS, "Connectors")
    for connector in _children(connectors, SSD_NS, "Connector") if connectors is not None else []:
        connector_name = connector.get("name", "")
        key = (name, connector_name)
        if key in origins.connectors:
            _raise(where, connector.sourceline, f"connector '{name}.{connector_name}' is "
                   "declared twice")
        origins.connectors[key] = (connector.get("kind", ""), _connector_type(connector),
                                   _Origin(where, connector.sourceline))
    return _bindings(element, location, where, what, validate, parameter_set)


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
    origins = _Origins()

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

    connections = _child(system_element, SSD_NS, "Connections")
    for connection in _children(connections, SSD_NS, "Connection") if connections is not None else []:
        _read_connection(connection, system, origins, where)

    # System-level bindings name 'component.variable' (after their prefix) and take
    # precedence over the components' own bindings (SSP 1.0, ParameterBinding).
    for value in _bindings(system_element, location, where, f"system '{system.name}'",
                           validate, parameter_set):
        component, _, variable = value.name.partition(".")
        if component not in system.components or not variable:
            raise value.origin.error(f"parameter '{value.name}' of system '{system.name}': "
                                     f"unknown component '{component}' (names on the system level "
                                     "are component.variable)")
        bound.append((component, replace(value, name=variable)))
    for component, value in bound:
        system.components[component].parameters[value.name] = value.value
        origins.parameters[(component, value.name)] = value.origin

    if check_fmus:
        _check_against_fmus(system, origins)
    return system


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


def validate_ssp(path: str | os.PathLike[str], *, check_fmus: bool = True,
                 cache_dir: str | os.PathLike[str] | None = None) -> None:
    """Check an .ssp / folder / .ssd: the schemas, the structure and (``check_fmus``) the FMUs.

    Raises SspError on the first problem; returns None when the system is usable.
    """
    _load(path, True, check_fmus, None, cache_dir)


def read_ssv(path: str | os.PathLike[str], *, validate: bool = True) -> dict[str, ParameterValue]:
    """The parameters of one .ssv parameter set, as ``{name: value}`` (schema-checked)."""
    path = Path(path)
    root = _parse_xml(path, str(path))
    if validate:
        _validate(root, "ssv", str(path))
    elif root.tag != _q(SSV_NS, "ParameterSet"):
        _raise(str(path), root.sourceline, "the root element is not ssv:ParameterSet")
    return {v.name: v.value for v in _parameter_set_values(root, "", str(path))}


# --------------------------------------------------------------------------------------------
# Writing
# --------------------------------------------------------------------------------------------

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


def _build_document(system: System, sources: dict[str, str], parameter_sets: ParameterStorage,
                    parameter_set_name: str) -> _Document:
    """The SSD (and .ssv roots) of ``system``; FMU sources are the given relative URIs."""
    if parameter_sets not in ("inline", "ssv"):
        raise SspError(f"parameter_sets must be 'inline' or 'ssv', not {parameter_sets!r}")
    if not parameter_set_name:
        raise SspError("parameter_set_name must not be empty")
    checked = System(system.name, {n: replace(c, parameters=dict(c.parameters))
                                   for n, c in system.components.items()},
                     list(system.connections), system.start_time, system.stop_time,
                     system.step_size, system.source)
    for connection in checked.connections:
        for component in (connection.start_component, connection.end_component):
            if component not in checked.components:
                raise SspError(f"connection {connection}: unknown component '{component}'")
    interfaces = _check_against_fmus(checked)
    types = _variable_types(checked, interfaces)

    nsmap = dict(_SSD_NSMAP)
    if checked.step_size:
        nsmap["osp"] = OSP_NAMESPACE
    if any(c.step_multiple != 1 for c in checked.components.values()):
        nsmap["fc"] = FLEXCOSIM_NAMESPACE
    root = etree.Element(_q(SSD_NS, "SystemStructureDescription"), nsmap=nsmap)
    root.set("version", "1.0")
    root.set("name", checked.name)
    root.set("generationTool", GENERATION_TOOL)
    system_element = etree.SubElement(root, _q(SSD_NS, "System"), name=checked.name)
    elements = etree.SubElement(system_element, _q(SSD_NS, "Elements"))

    connected: dict[str, list[str]] = {name: [] for name in checked.components}
    for connection in checked.connections:
        for component, variable in ((connection.start_component, connection.start_variable),
                                    (connection.end_component, connection.end_variable)):
            if variable not in connected[component]:
                connected[component].append(variable)

    ssv_files: dict[str, etree._Element] = {}
    used_stems: set[str] = set()
    for name, component in checked.components.items():
        element = etree.SubElement(elements, _q(SSD_NS, "Component"), name=name,
                                   type=FMU_MIME_TYPE, source=sources[name])
        variables = interfaces[name].variables
        if connected[name]:
            connectors = etree.SubElement(element, _q(SSD_NS, "Connectors"))
            for variable_name in connected[name]:
                variable = variables[variable_name]
                if variable.type not in _VALUE_TYPES:
                    raise SspError(f"connector '{name}.{variable_name}': {variable.type} "
                                   "connectors are not supported")
                connector = etree.SubElement(connectors, _q(SSD_NS, "Connector"),
                                             name=variable_name,
                                             kind=_KIND_OF_CAUSALITY[variable.causality])
                etree.SubElement(connector, _q(SSC_NS, variable.type))
        if component.parameters:
            bindings = etree.SubElement(element, _q(SSD_NS, "ParameterBindings"))
            parameter_set = _parameter_set_element(parameter_set_name, component.parameters,
                                                   types[name], None)
            if parameter_sets == "inline":
                binding = etree.SubElement(bindings, _q(SSD_NS, "ParameterBinding"))
                values = etree.SubElement(binding, _q(SSD_NS, "ParameterValues"))
                values.append(parameter_set)
            else:
                stem = _file_stem(f"{checked.name}-{name}")
                while stem in used_stems:
                    stem += "_"
                used_stems.add(stem)
                relative = f"resources/{stem}.ssv"
                etree.SubElement(bindings, _q(SSD_NS, "ParameterBinding"), source=_uri(relative))
                ssv_files[relative] = _parameter_set_element(parameter_set_name,
                                                             component.parameters, types[name],
                                                             {"ssv": SSV_NS})
        if component.step_multiple != 1:
            multiple = etree.SubElement(_annotation(element, MULTIRATE_ANNOTATION),
                                        _q(FLEXCOSIM_NAMESPACE, "StepMultiple"))
            multiple.set("value", str(component.step_multiple))
            if checked.step_size:
                hint = etree.SubElement(_annotation(element, OSP_ANNOTATION),
                                        _q(OSP_NAMESPACE, "StepSizeHint"))
                hint.set("value", _format_double(component.step_multiple * checked.step_size))

    if checked.connections:
        connections = etree.SubElement(system_element, _q(SSD_NS, "Connections"))
        for connection in checked.connections:
            etree.SubElement(connections, _q(SSD_NS, "Connection"),
                             startElement=connection.start_component,
                             startConnector=connection.start_variable,
                             endElement=connection.end_component,
                             endConnector=connection.end_variable)

    experiment = etree.SubElement(root, _q(SSD_NS, "DefaultExperiment"))
    experiment.set("startTime", _format_double(checked.start_time))
    if checked.stop_time is not None:
        experiment.set("stopTime", _format_double(checked.stop_time))
    if checked.step_size:
        if not (math.isfinite(checked.step_size) and checked.step_size > 0):
            raise SspError(f"system '{checked.name}': step_size must be a positive number")
        algorithm = etree.SubElement(_annotation(experiment, OSP_ANNOTATION),
                                     _q(OSP_NAMESPACE, "Algorithm"))
        etree.SubElement(algorithm, _q(OSP_NAMESPACE, "FixedStepAlgorithm"),
                         baseStepSize=_format_double(checked.step_size), numWorkerThreads="0")

    # Our own output must be valid: a failure here is a bug in this module, caught early.
    _validate(root, "ssd", f"{checked.name} ({SSD_FILE_NAME} being written)")
    for relative, ssv in ssv_files.items():
        _validate(ssv, "ssv", f"{checked.name} ({relative} being written)")
    return _Document(root, ssv_files)


def _serialize(root: etree._Element) -> bytes:
    # The declaration in double quotes, as every SSP tool's own files have it.
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + etree.tostring(
        root, pretty_print=True, encoding="UTF-8", xml_declaration=False)


def _publish(temporary: str, path: Path) -> None:
    """Give a finished temporary file the usual permissions (mkstemp makes it 0600, which
    hides it from tools running as another user) and move it into place."""
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(temporary, 0o666 & ~umask)
    os.replace(temporary, path)


def _write_atomically(path: Path, data: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(handle, "wb") as stream:
            stream.write(data)
        _publish(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise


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
        _write_atomically(path.parent / relative, _serialize(ssv))
    _write_atomically(path, _serialize(document.ssd))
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
    is written to a temporary file and renamed into place, and its bytes depend only on the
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

    path.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    os.close(handle)
    try:
        with zipfile.ZipFile(temporary, "w") as zf:
            _zip_entry(zf, SSD_FILE_NAME, _serialize(document.ssd), compress=True)
            for relative, ssv in document.ssv.items():
                _zip_entry(zf, relative, _serialize(ssv), compress=True)
            for fmu, entry in fmu_entries.items():
                _zip_entry(zf, entry, fmu.read_bytes(), compress=False)  # already a zip
        _publish(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise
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
                values[variable_name] = _coerce(value, variable)
            except ValueError as error:
                raise SspError(f"{path}: parameter '{variable_name}' {error}") from None
            types[variable_name] = "Integer" if variable.type == "Enumeration" else variable.type
    else:
        types = {k: _python_type_name(v) for k, v in values.items()}
        unknown = [k for k, t in types.items() if t not in _VALUE_TYPES]
        if unknown:
            raise SspError(f"{path}: parameter '{unknown[0]}' has a value of type "
                           f"{types[unknown[0]]} (Real, Integer, Boolean or String expected)")
    root = _parameter_set_element(name, values, types, {"ssv": SSV_NS})
    _validate(root, "ssv", str(path))
    _write_atomically(path, _serialize(root))
    return path

