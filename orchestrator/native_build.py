"""Build the compiled (native) FMUs and the .ssp archives that use them.

The native FMUs are the same models as the pythonfmu FMUs, written in C (fmus/native/: one
file of equations per model and one shared FMI 2.0 glue), for hosts without Python and for
speed (docs/hosting.md). Every fact about a variable is taken from the completed
modelDescription.xml of the pythonfmu FMU the build has just made: the native one is that
file with a GUID of its own and the capability flags of the C code, and the C header of value
references and start values (``model_config.h``) is generated from it, so nothing is declared
twice. The archives in ``ssp/native/`` are the pythonfmu archives with the FMU files replaced.

The system C compiler (``$CC``, else ``cc``) compiles with ``-std=c99 -O2 -ffp-contract=off``
(no -ffast-math, no fused multiply-add): with the same operations in the same order as the
Python modules, the results are bit-identical. Without a C compiler the build says so in one
line and goes on without the native FMUs.
"""

from __future__ import annotations

import hashlib
import importlib.util
import math
import os
import shutil
import subprocess
import sys
import tempfile
import uuid
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

from orchestrator.build import FMU_SPECS, BuildError

NATIVE_SOURCES = Path(__file__).resolve().parents[1] / "fmus" / "native"

#: model identifier -> the model file of fmus/native/ holding its equations
MODEL_FILES = {
    "FlexibleLinkPlant": "plant.c",
    "NesoAtsmcController": "controller.c",
    "ReferenceGenerator": "reference.c",
}

GLUE_FILES = ("fmi2_glue.c", "model.h")

CFLAGS = ("-std=c99", "-O2", "-ffp-contract=off", "-fPIC", "-shared", "-fvisibility=hidden",
          "-Wall", "-Wextra", "-Werror")

#: CoSimulation capabilities of the C glue (the pythonfmu-specific needsExecutionTool goes)
CAPABILITIES = {
    "needsExecutionTool": "false",
    "canHandleVariableCommunicationStepSize": "true",
    "canInterpolateInputs": "false",
    "canBeInstantiatedOnlyOncePerProcess": "false",
    "canGetAndSetFMUstate": "true",
    "canSerializeFMUstate": "true",
    "canNotUseMemoryManagementFunctions": "true",
    "providesDirectionalDerivative": "false",
}

_TYPES = {"Real": "TYPE_REAL", "Integer": "TYPE_INTEGER", "Boolean": "TYPE_BOOLEAN",
          "Enumeration": "TYPE_ENUMERATION"}


def c_compiler() -> str | None:
    """The C compiler to use ($CC, else cc), or None if there is none."""
    return shutil.which(os.environ.get("CC", "cc"))


def fmi_headers() -> Path:
    """FMPy's copy of the FMI 2.0 headers (fmi2Functions.h and the types it includes)."""
    import fmpy

    return Path(fmpy.__file__).parent / "c-code"


def _source_digest(model_file: str, xml_text: bytes) -> str:
    digest = hashlib.sha256(xml_text)
    for name in (*GLUE_FILES, model_file):
        digest.update((NATIVE_SOURCES / name).read_bytes())
    return digest.hexdigest()


def native_model_description(xml_text: bytes, model_file: str) -> tuple[bytes, str]:
    """(modelDescription.xml of the native FMU, its GUID) from the pythonfmu FMU's XML.

    The GUID is derived from the XML and the C sources, so a rebuild of the same sources
    gives the same GUID and any change gives another.
    """
    root = ET.fromstring(xml_text)
    guid = "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, "flexcosim-native:"
                                + _source_digest(model_file, xml_text))) + "}"
    root.set("guid", guid)
    root.set("generationTool", "flexcosim native (C, FMI 2.0 co-simulation)")
    co_simulation = root.find("CoSimulation")
    if co_simulation is None:
        raise BuildError(f"{root.get('modelName')}: modelDescription.xml has no CoSimulation")
    for name, value in CAPABILITIES.items():
        co_simulation.set(name, value)
    for old in co_simulation.findall("SourceFiles"):
        co_simulation.remove(old)
    source_files = ET.SubElement(co_simulation, "SourceFiles")  # shipped in sources/
    for name in ("fmi2_glue.c", model_file):
        ET.SubElement(source_files, "File", name=name)
    ET.indent(root)
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="utf-8"), guid


def _c_start(type_element: ET.Element) -> str:
    """The start value as an exact C double literal (0.0 when the variable has none)."""
    start = type_element.get("start")
    if start is None:
        return "0.0"
    if type_element.tag == "Boolean":
        return "1.0" if start in ("true", "1") else "0.0"
    return float(start).hex()


def config_header(xml_text: bytes, guid: str) -> str:
    """model_config.h: identifier, GUID, VR_<name> and the variable table, from the XML."""
    root = ET.fromstring(xml_text)
    model = root.get("modelName")
    variables = sorted(root.find("ModelVariables"), key=lambda v: int(v.get("valueReference")))
    refs = [int(v.get("valueReference")) for v in variables]
    if sorted(refs) != list(range(len(variables))):
        raise BuildError(f"{model}: value references are not 0..{len(variables) - 1}")
    lines = [f"/* Generated by orchestrator/native_build.py from {model}'s modelDescription.xml:",
             "   do not edit. */",
             "#ifndef FLEXCOSIM_MODEL_CONFIG_H", "#define FLEXCOSIM_MODEL_CONFIG_H", "",
             f'#define MODEL_IDENTIFIER_STRING "{model}"', f'#define MODEL_GUID "{guid}"',
             f"#define N_VARIABLES {len(variables)}", "", "enum {"]
    lines += [f"    VR_{v.get('name')} = {v.get('valueReference')}," for v in variables]
    lines += ["};", "", "static const char *const VARIABLE_NAMES[N_VARIABLES] = {"]
    lines += [f'    "{v.get("name")}",' for v in variables]
    lines += ["};", ""]
    rules = parameter_rules(root)
    if rules:
        lines += ["#define PARAMETER_RULES \\", ", \\\n".join(rules), ""]
    lines += ["#define MODEL_VARIABLE_TABLE \\"]
    entries = []
    for variable in variables:
        type_element = variable[0]
        if type_element.tag not in _TYPES:
            raise BuildError(f"{model}: variable {variable.get('name')} of type "
                             f"{type_element.tag} is not supported by the C glue")
        causality = variable.get("causality", "local")
        variability = variable.get("variability", "continuous")
        causality_name = "CALCULATED_PARAMETER" if causality == "calculatedParameter" else causality.upper()
        entries.append(f'    {{"{variable.get("name")}", {_TYPES[type_element.tag]}, '
                       f"CAUSALITY_{causality_name}, VARIABILITY_{variability.upper()}, "
                       f"{_c_start(type_element)}}}")
    lines.append(", \\\n".join(entries))
    lines += ["", "#endif", ""]
    return "\n".join(lines)


def _c_double(value: float) -> str:
    if value == math.inf:
        return "INFINITY"
    if value == -math.inf:
        return "-INFINITY"
    return float(value).hex()


def _python_parameter_specs(model: str) -> dict:
    """The Python model's parameter declarations by name (the controller's ParameterSpec)."""
    if model != "NesoAtsmcController":
        return {}
    folder = Path(__file__).resolve().parents[1] / "fmus" / "controller"
    sys.path.insert(0, str(folder))
    try:
        module_spec = importlib.util.spec_from_file_location("flexcosim_native_laws",
                                                             folder / "neso_atsmc_laws.py")
        module = importlib.util.module_from_spec(module_spec)
        sys.modules[module_spec.name] = module  # dataclasses look their module up there
        module_spec.loader.exec_module(module)
    finally:
        sys.path.remove(str(folder))
        sys.modules.pop("flexcosim_native_laws", None)
    return {spec.name: spec for spec in getattr(module, "PARAMETER_SPECS", ())}


def parameter_rules(root: ET.Element) -> list[str]:
    """C initialisers of the parameter rules: the Python model's declared ranges, flags and
    sentences where it has them, else the min/max of modelDescription.xml."""
    specs = _python_parameter_specs(root.get("modelName"))
    rules = []
    for variable in root.find("ModelVariables"):
        if variable.get("causality") != "parameter":
            continue
        name, type_element = variable.get("name"), variable[0]
        is_integer = int(type_element.tag != "Real")
        spec = specs.get(name)
        if spec is not None:
            fields = (spec.minimum, spec.maximum, spec.min_open, spec.max_open, spec.integer,
                      spec.odd, spec.allowed())
        elif type_element.get("min") is not None or type_element.get("max") is not None:
            low = float(type_element.get("min", "-inf"))
            high = float(type_element.get("max", "inf"))
            fields = (low, high, False, False, bool(is_integer), False,
                      f"{name} must be in [{type_element.get('min', '-inf')}, "
                      f"{type_element.get('max', 'inf')}]")
        else:
            continue
        low, high, min_open, max_open, integer, odd, allowed = fields
        text = allowed.replace("\\", "\\\\").replace('"', '\\"')
        rules.append(f"    {{VR_{name}, {is_integer}, {_c_double(low)}, {_c_double(high)}, "
                     f"{int(min_open)}, {int(max_open)}, {int(integer)}, {int(odd)}, \"{text}\"}}")
    return rules


def compile_binary(compiler: str, model_file: str, header: str, out: Path) -> None:
    """Compile the glue and one model file with the generated header into ``out`` (.so)."""
    with tempfile.TemporaryDirectory(prefix="flexcosim_native_") as tmp:
        (Path(tmp) / "model_config.h").write_text(header)
        command = [compiler, *CFLAGS, f"-I{tmp}", f"-I{NATIVE_SOURCES}", f"-I{fmi_headers()}",
                   str(NATIVE_SOURCES / "fmi2_glue.c"), str(NATIVE_SOURCES / model_file),
                   "-o", str(out), "-lm"]
        done = subprocess.run(command, capture_output=True, text=True)
        if done.returncode != 0:
            raise BuildError(f"compiling {model_file} failed: {done.stderr.strip()}")


def build_native_fmu(compiler: str, python_fmu: Path, out_dir: Path) -> Path:
    """The native twin of ``python_fmu`` (a pythonfmu FMU the build made), in ``out_dir``."""
    model = python_fmu.stem
    model_file = MODEL_FILES[model]
    with zipfile.ZipFile(python_fmu) as archive:
        python_xml = archive.read("modelDescription.xml")
    xml_text, guid = native_model_description(python_xml, model_file)
    header = config_header(xml_text, guid)
    out_dir.mkdir(parents=True, exist_ok=True)
    fmu_path = out_dir / f"{model}.fmu"
    with tempfile.TemporaryDirectory(prefix="flexcosim_native_") as tmp:
        binary = Path(tmp) / f"{model}.so"
        compile_binary(compiler, model_file, header, binary)
        with zipfile.ZipFile(fmu_path, "w", zipfile.ZIP_DEFLATED) as archive:
            archive.writestr("modelDescription.xml", xml_text)
            archive.write(binary, f"binaries/linux64/{model}.so")
            for name in (*GLUE_FILES, model_file):
                archive.write(NATIVE_SOURCES / name, f"sources/{name}")
            archive.writestr("sources/model_config.h", header)
    return fmu_path


def native_archive(archive: Path, native_fmus: dict[str, Path], out_dir: Path) -> Path:
    """A copy of the .ssp ``archive`` whose resources/<Name>.fmu are the native FMUs."""
    out_dir.mkdir(parents=True, exist_ok=True)
    target = out_dir / archive.name
    replacements = {f"resources/{name}.fmu": path for name, path in native_fmus.items()}
    with zipfile.ZipFile(archive) as source, zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as copy:
        for info in source.infolist():
            payload = (replacements[info.filename].read_bytes() if info.filename in replacements
                       else source.read(info.filename))
            copy.writestr(info, payload, compress_type=zipfile.ZIP_DEFLATED)
    return target


def build_native(out: Path) -> list[Path]:
    """Native FMUs into ``out/fmus/native`` and archives into ``out/ssp/native``.

    ``out`` is the folder of a finished pythonfmu build (``out/fmus``, ``out/ssp``). Without
    a C compiler this prints one line and returns an empty list.
    """
    compiler = c_compiler()
    if compiler is None:
        print(f"flexcosim build: no C compiler ({os.environ.get('CC', 'cc')}) found: the native "
              "FMUs and archives are not built", file=sys.stderr)
        return []
    native = {spec.model_name: build_native_fmu(compiler, out / "fmus" / f"{spec.model_name}.fmu",
                                                out / "fmus" / "native")
              for spec in FMU_SPECS}
    archives = [native_archive(path, native, out / "ssp" / "native")
                for path in sorted((out / "ssp").glob("*.ssp"))]
    return [*native.values(), *archives]
