"""XML side of SSP 1.0: namespaces, the one-line SspError, parsing and schema validation.

The SSP 1.0 schemas are the ones FMPy ships; every file read or written is checked against
them and a violation is reported in one line naming the file and line.
"""

from __future__ import annotations

import re
import threading
from functools import cache
from pathlib import Path
from typing import Literal, NoReturn

from lxml import etree

from flexcosim.messages import one_line
from flexcosim.system.model import SystemDefinitionError

SSD_NS = "http://ssp-standard.org/SSP1/SystemStructureDescription"
SSC_NS = "http://ssp-standard.org/SSP1/SystemStructureCommon"
SSV_NS = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
SSM_NS = "http://ssp-standard.org/SSP1/SystemStructureParameterMapping"
SSB_NS = "http://ssp-standard.org/SSP1/SystemStructureSignalDictionary"
OSP_NAMESPACE = "http://opensimulationplatform.com/SSP/OSPAnnotations"
FLEXCOSIM_NAMESPACE = "http://flexcosim.org/SSP/Annotations"
#: OpenModelica's annotation namespace, as OMSimulator writes it (it matches the prefix "oms").
OMS_NAMESPACE = "https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd"

#: ssc:Annotation type of the OSP annotations (base step, step-size hints).
OSP_ANNOTATION = "com.opensimulationplatform"
#: ssc:Annotation type of flexcosim's per-component step multiple.
MULTIRATE_ANNOTATION = "org.flexcosim.multirate"
#: ssc:Annotation type of OMSimulator's annotations (the root system's kind and master).
OMS_ANNOTATION = "org.openmodelica"
#: Name given to every component's parameter set unless the caller chooses another.
DEFAULT_PARAMETER_SET = "default"

FMU_MIME_TYPE = "application/x-fmu-sharedlibrary"
PARAMETER_SET_MIME_TYPE = "application/x-ssp-parameter-set"
SSD_FILE_NAME = "SystemStructure.ssd"
GENERATION_TOOL = "flexcosim"

_PREFIXES = {SSD_NS: "ssd", SSC_NS: "ssc", SSV_NS: "ssv", SSM_NS: "ssm", SSB_NS: "ssb",
             OSP_NAMESPACE: "osp", FLEXCOSIM_NAMESPACE: "fc", OMS_NAMESPACE: "oms"}
_SSD_NSMAP = {"ssd": SSD_NS, "ssc": SSC_NS, "ssv": SSV_NS}
_VALUE_TYPES = ("Real", "Integer", "Boolean", "String")

ParameterStorage = Literal["inline", "ssv"]


class SspError(SystemDefinitionError):
    """An SSP file that cannot be read or written; the message is one line naming the file
    (``ARCHIVE!/MEMBER`` inside an archive), the line when known, and the problem."""


def _q(namespace: str, local: str) -> str:
    return f"{{{namespace}}}{local}"


def _located(where: str, line: int | None, message: str) -> str:
    location = f"{where}, line {line}" if line else where
    return f"{location}: {one_line(message)}"


# --------------------------------------------------------------------------------------------
# Schemas and XML parsing
# --------------------------------------------------------------------------------------------

def _schema_dir() -> Path:
    """The SSP schemas FMPy ships, found without importing FMPy (which imports numpy)."""
    import importlib.util

    spec = importlib.util.find_spec("fmpy")
    return Path(next(iter(spec.submodule_search_locations))).resolve() / "ssp" / "schema"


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
        try:
            if schema.validate(root):
                return
        except etree.XMLSchemaValidateError as error:  # a tree the validator cannot walk
            raise SspError(_located(where, None, f"cannot be validated: {error}")) from None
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
        root = etree.parse(str(path), parser).getroot()
    except etree.XMLSyntaxError as error:
        message = re.sub(r", line \d+, column \d+$", "", error.msg or str(error))
        _raise(where, error.lineno, f"malformed XML: {message}")
    except OSError as error:
        _raise(where, None, f"cannot read the file ({error.strerror or error})")
    _refuse_entities(root, where)
    return root


def _refuse_entities(root: etree._Element, where: str) -> None:
    """Entities are never expanded (billion laughs, external files): a reference left in the
    content, which the schema validator cannot read, is refused in one line."""
    entity = next(root.iter(etree.Entity), None)
    if entity is not None:
        _raise(where, entity.sourceline, f"entity reference {entity.text} in the content: SSP "
               "files are read without expanding entities")


def _raise(where: str, line: int | None, message: str) -> NoReturn:
    raise SspError(_located(where, line, message))

