"""The FMI 3.0 builds of the native FMUs: their modelDescription.xml, derived, and the FMUs.

The FMI 3.0 modelDescription is a translation of the native FMI 2.0 one (which derives from
the pythonfmu FMU's and so from the one parameter declaration, fmus/common/
flexcosim_parameters.py): the same variables with the same value references, units, ranges,
starts and descriptions, written in FMI 3.0's terms (Real -> Float64, Integer -> Int32,
Boolean -> Boolean, and Enumeration where the declaration declares one, with its items),
dependencies and derivatives by value reference, plus the independent variable ``time`` FMI
3.0 requires (value reference N, after the others). The dependencies add the knowns FMI 3.0
counts and FMI 2.0 does not: the parameters and ``time`` (``_model_structure``). No variable
is listed a second time.
The binary is the same model file with the FMI 3.0 glue (fmus/native/fmi3_glue.c) and the
same generated header, compiled with the same flags (docs/hosting.md, "FMI 3.0").
"""

from __future__ import annotations

import functools
import hashlib
import sys
import tempfile
import uuid
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

from flexcosim.c_toolchain import c_compiler
from flexcosim.models import parameter_declarations
from flexcosim.packaging import native as nb
from flexcosim.packaging.fmus import UNIT_DEFINITIONS, BuildError
from flexcosim.packaging.native_me import MODEL_EXCHANGE_MODELS, traced_knowns
from flexcosim.packaging.traced_dependencies import TIME

#: FMI 3.0 type of each FMI 2.0 type of the native modelDescription
TYPES = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean", "Enumeration": "Enumeration"}

#: FMI 3.0 capabilities of the glue (fmi3_glue.c): no event mode, early return or
#: intermediate update in co-simulation (docs/hosting.md, "FMI 3.0")
CS_CAPABILITIES = {
    "needsExecutionTool": "false",
    "canBeInstantiatedOnlyOncePerProcess": "false",
    "canGetAndSetFMUState": "true",
    "canSerializeFMUState": "true",
    "providesDirectionalDerivatives": "false",
    "providesAdjointDerivatives": "false",
    "canHandleVariableCommunicationStepSize": "true",
    "maxOutputDerivativeOrder": "0",
    "providesIntermediateUpdate": "false",
    "mightReturnEarlyFromDoStep": "false",
    "canReturnEarlyAfterIntermediateUpdate": "false",
    "hasEventMode": "false",
}
ME_CAPABILITIES = {key: CS_CAPABILITIES[key] for key in list(CS_CAPABILITIES)[:6]}
ME_CAPABILITIES["needsCompletedIntegratorStep"] = "false"

#: The co-simulation models whose outputs the glue computes from the time it keeps
#: (``compute_outputs(time)``): the reference's r(t), r'(t), r''(t) and the controller's
#: transient profile in u and s. Every output of these lists ``time``: a superset where a
#: parameter makes one constant (the constant reference) or where the model gives no finer
#: fact (the controller's other outputs). The sensor's outputs read no time; the plant's are
#: traced through its equations (native_me.traced_knowns).
FUNCTIONS_OF_TIME = ("ReferenceGenerator", "NesoAtsmcController")

#: Where an FMI 3.0 FMU keeps its Linux binary
BINARY_FOLDER = "binaries/x86_64-linux"

#: The root attributes FMI 3.0 keeps (guid becomes instantiationToken)
ROOT_ATTRIBUTES = ("modelName", "description", "author", "version", "copyright", "license",
                   "generationDateAndTime", "variableNamingConvention")

#: Attributes of an FMI 2.0 ScalarVariable and of its type element that FMI 3.0 keeps as they are
VARIABLE_ATTRIBUTES = ("name", "valueReference", "description", "causality", "variability",
                       "initial")
TYPE_ATTRIBUTES = ("quantity", "unit", "displayUnit", "min", "max", "nominal", "start")


def instantiation_token(fmi2_xml: bytes, glue_source: bytes) -> str:
    """The token: derived from the FMI 2.0 description (its GUID names the sources) and the
    FMI 3.0 glue, so the same sources give the same token and any change another."""
    digest = hashlib.sha256(fmi2_xml + glue_source).hexdigest()
    return "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, "flexcosim-native-fmi3:" + digest)) + "}"


def _enumerations(model: str) -> dict[str, tuple[tuple[str, str], ...]]:
    """name -> items of the model's Enumeration parameters (the declaration's)."""
    parameters, _ = parameter_declarations(model)
    return {p.name: p.items for p in parameters if p.type == "Enumeration" and p.items}


def _type_definitions(model: str, enumerations: dict) -> ET.Element | None:
    if not enumerations:
        return None
    definitions = ET.Element("TypeDefinitions")
    for name, items in enumerations.items():
        enumeration = ET.SubElement(definitions, "EnumerationType", name=f"{model}.{name}")
        for value, (item, text) in enumerate(items, start=1):
            ET.SubElement(enumeration, "Item", name=item, value=str(value), description=text)
    return definitions


def _variable(scalar: ET.Element, vr_of_index: dict[str, str], model: str,
              enumerations: dict) -> ET.Element:
    """The FMI 3.0 element of one FMI 2.0 ScalarVariable."""
    type_element = scalar[0]
    name = scalar.get("name")
    kind = "Enumeration" if name in enumerations else TYPES.get(type_element.tag)
    if kind is None:
        raise BuildError(f"{model}: variable {name} of type {type_element.tag} has no FMI 3.0 form")
    attributes = {k: scalar.get(k) for k in VARIABLE_ATTRIBUTES if scalar.get(k) is not None}
    attributes.update({k: type_element.get(k) for k in TYPE_ATTRIBUTES
                       if type_element.get(k) is not None})
    if kind == "Enumeration":
        attributes["declaredType"] = f"{model}.{name}"
        attributes.pop("unit", None)
    if type_element.get("derivative") is not None:
        attributes["derivative"] = vr_of_index[type_element.get("derivative")]
    return ET.Element(kind, attributes)


def time_dependent(model: str, scalars: list[ET.Element]) -> set[str]:
    """The variables of ``model`` whose value at a communication point (or in continuous-time
    mode, or at the start time) depends on the independent variable."""
    if model in MODEL_EXCHANGE_MODELS:
        return {name for name, knowns in traced_knowns().items() if TIME in knowns}
    if model in FUNCTIONS_OF_TIME:
        return {s.get("name") for s in scalars if s.get("causality") == "output"}
    return set()


def _model_structure(structure: ET.Element, vr_of_index: dict[str, str], on_time: set[str],
                     time_vr: str, parameters: list[str]) -> ET.Element:
    """Outputs, continuous-state derivatives and initial unknowns, by value reference. FMI
    3.0 counts more knowns than FMI 2.0 for an Output or a ContinuousStateDerivative (the
    parameters, the independent variable; docs/hosting.md#what-the-fmus-declare): these list
    every parameter (a superset), and the value references ``on_time`` (any element) also
    ``time_vr``."""
    result = ET.Element("ModelStructure")
    for section, tag in (("Outputs", "Output"), ("Derivatives", "ContinuousStateDerivative"),
                         ("InitialUnknowns", "InitialUnknown")):
        for unknown in structure.findall(f"{section}/Unknown"):
            vr = vr_of_index[unknown.get("index")]
            element = ET.SubElement(result, tag, valueReference=vr)
            if unknown.get("dependencies") is not None:
                pairs = dict(zip((vr_of_index[i] for i in unknown.get("dependencies").split()),
                                 unknown.get("dependenciesKind", "").split()))
                if section != "InitialUnknowns":
                    pairs.update((known, "dependent") for known in parameters)
                if vr in on_time:
                    pairs[time_vr] = "dependent"
                ordered = sorted(pairs, key=int)
                element.set("dependencies", " ".join(ordered))
                element.set("dependenciesKind", " ".join(pairs[known] for known in ordered))
    return result


def _interfaces(root: ET.Element, model_identifier: str) -> list[ET.Element]:
    interfaces = []
    if root.find("ModelExchange") is not None:
        interfaces.append(ET.Element("ModelExchange", modelIdentifier=model_identifier,
                                     **ME_CAPABILITIES))
    interfaces.append(ET.Element("CoSimulation", modelIdentifier=model_identifier,
                                 **CS_CAPABILITIES))
    return interfaces


def fmi3_model_description(fmi2_xml: bytes, token: str) -> bytes:
    """The FMI 3.0 modelDescription.xml of the native FMU whose FMI 2.0 one is ``fmi2_xml``."""
    root = ET.fromstring(fmi2_xml)
    model = root.get("modelName")
    scalars = list(root.find("ModelVariables"))
    vr_of_index = {str(i + 1): v.get("valueReference") for i, v in enumerate(scalars)}
    enumerations = _enumerations(model)
    out = ET.Element("fmiModelDescription", fmiVersion="3.0")
    for key in ROOT_ATTRIBUTES:
        if root.get(key) is not None:
            out.set(key, root.get(key))
    out.set("instantiationToken", token)
    out.set("generationTool", "flexcosim native (C, FMI 3.0)")
    out.extend(_interfaces(root, root.find("CoSimulation").get("modelIdentifier")))
    out.append(root.find("UnitDefinitions"))
    definitions = _type_definitions(model, enumerations)
    if definitions is not None:
        out.append(definitions)
    for tag in ("LogCategories", "DefaultExperiment"):
        if root.find(tag) is not None:
            out.append(root.find(tag))
    variables = ET.SubElement(out, "ModelVariables")
    ET.SubElement(variables, "Float64", name="time", valueReference=str(len(scalars)),
                  description="Simulation time", causality="independent",
                  variability="continuous", unit="s")
    variables.extend(_variable(s, vr_of_index, model, enumerations) for s in scalars)
    on_time = {s.get("valueReference") for s in scalars
               if s.get("name") in time_dependent(model, scalars)}
    parameters = [s.get("valueReference") for s in scalars if s.get("causality") == "parameter"]
    out.append(_model_structure(root.find("ModelStructure"), vr_of_index, on_time,
                                str(len(scalars)), parameters))
    _ensure_unit(out.find("UnitDefinitions"), "s")
    ET.indent(out)
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(out, encoding="utf-8")


def _ensure_unit(units: ET.Element, name: str) -> None:
    """The unit ``name`` among the UnitDefinitions (the build's table), kept in name order."""
    if name not in {u.get("name") for u in units}:
        unit = ET.SubElement(units, "Unit", name=name)
        ET.SubElement(unit, "BaseUnit", {k: str(v) for k, v in UNIT_DEFINITIONS[name].items()})
        units[:] = sorted(units, key=lambda u: u.get("name"))


def _enumerations_typed(fmi2_xml: bytes, model: str) -> bytes:
    """The FMI 2.0 description with the declaration's Enumeration parameters typed
    Enumeration (FMI 2.0 writes them Integer), for the C table of the FMI 3.0 glue, which
    reads and writes them with fmi3Get/SetInt64."""
    root = ET.fromstring(fmi2_xml)
    enumerations = _enumerations(model)
    for scalar in root.find("ModelVariables"):
        if scalar.get("name") in enumerations and scalar[0].tag == "Integer":
            scalar[0].tag = "Enumeration"
    return ET.tostring(root, encoding="utf-8")


def build_description(model: str, model_file: str) -> bytes:
    """sources/buildDescription.xml: the two files to compile (FMI 3.0's SourceFiles)."""
    root = ET.Element("fmiBuildDescription", fmiVersion="3.0")
    configuration = ET.SubElement(root, "BuildConfiguration", modelIdentifier=model)
    files = ET.SubElement(configuration, "SourceFileSet", language="C99")
    for name in ("fmi3_glue.c", model_file):
        ET.SubElement(files, "SourceFile", name=name)
    ET.indent(root)
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="utf-8")


@functools.cache
def native_fmi3_fmu(compiler: str, model: str, python_xml: bytes,
                    documentation: tuple[tuple[str, bytes], ...] = ()) -> bytes:
    """The FMI 3.0 native FMU (zip bytes) of ``model`` for the pythonfmu modelDescription.xml
    and documentation/ files given (cached, as the FMI 2.0 ones)."""
    model_file = nb.MODEL_FILES[model]
    fmi2_xml, _ = nb.native_model_description(python_xml, model_file)
    token = instantiation_token(fmi2_xml, (nb.NATIVE_SOURCES / "fmi3_glue.c").read_bytes())
    header = nb.config_header(_enumerations_typed(fmi2_xml, model), token)
    with tempfile.TemporaryDirectory(prefix="flexcosim_native3_") as tmp:
        binary = Path(tmp) / f"{model}.so"
        nb.compile_binary(compiler, model_file, header, binary, glue="fmi3_glue.c")
        fmu_path = Path(tmp) / f"{model}.fmu"
        with zipfile.ZipFile(fmu_path, "w", zipfile.ZIP_DEFLATED) as archive:
            archive.writestr("modelDescription.xml", fmi3_model_description(fmi2_xml, token))
            archive.write(binary, f"{BINARY_FOLDER}/{model}.so")
            for name in ("glue_common.c", "fmi3_glue.c", "model.h", model_file):
                archive.write(nb.NATIVE_SOURCES / name, f"sources/{name}")
            archive.writestr("sources/model_config.h", header)
            archive.writestr("sources/buildDescription.xml", build_description(model, model_file))
            for name, payload in documentation:
                archive.writestr(name, payload)
        return fmu_path.read_bytes()


def build_native_fmi3(out: Path) -> list[Path]:
    """The FMI 3.0 builds of the native FMUs and archives into ``out/fmus/native/fmi3`` and
    ``out/ssp/native/fmi3``; nothing where build_native builds nothing (it says why)."""
    compiler = c_compiler()
    if not sys.platform.startswith("linux") or compiler is None:
        return []
    return nb.build_twins(compiler, out, nb.FMI3_FOLDER, native_fmi3_fmu)
