"""Build the compiled (native) FMUs and the .ssp archives that use them.

The native FMUs are the same models as the pythonfmu FMUs, written in C (fmus/native/: one
file of equations per model and one shared FMI 2.0 glue), for hosts without Python and for
speed (docs/hosting.md). Every fact about a variable is taken from the completed
modelDescription.xml of the pythonfmu FMU the build has just made: the native one is that
file with a GUID of its own and the capability flags of the C code, and the C header of value
references and start values (``model_config.h``) is generated from it, so nothing is declared
twice. The parameter rules (ranges, open ends, integrality, the sentences of the error
messages, the cross-parameter rules and their conditions, flexcosim.packaging.c_rules) and the
controller's law tables are generated from the Python models' declarations. The archives
in ``ssp/native/`` are the pythonfmu archives with the FMU files replaced; the FMI 3.0 builds
of the same FMUs and archives (flexcosim/packaging/native_fmi3.py) go to ``native/fmi3/``. The
plant also declares Model Exchange (flexcosim/packaging/native_me.py).

The system C compiler (``$CC``, else ``cc``; orchestrator.c_toolchain) compiles with
``-std=c99 -O2 -ffp-contract=off`` (no -ffast-math, no fused multiply-add): with the same
operations in the same order as the Python modules, the results are bit-identical. Without a
C compiler the build says so in one line and goes on without the native FMUs.
"""

from __future__ import annotations

import functools
import hashlib
import io
import math
import subprocess
import sys
import tempfile
import uuid
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

from flexcosim.c_toolchain import c_compiler, compiler_name, fmi_headers
from flexcosim.models import DECLARATIONS, REPO_ROOT, cross_rules, parameter_declarations, source_module
from flexcosim.packaging.c_rules import RuleTranslationError, cross_rule_function
from flexcosim.packaging.fmus import FMU_SPECS, BuildError
from flexcosim.packaging.native_me import add_model_exchange, header_lines

NATIVE_SOURCES = REPO_ROOT / "fmus" / "native"

#: model identifier -> the model file of fmus/native/ holding its equations
MODEL_FILES = {
    "FlexibleLinkPlant": "plant.c",
    "NesoAtsmcController": "controller.c",
    "ReferenceGenerator": "reference.c",
    "SensorModel": "sensor.c",
}

GLUE_FILES = ("glue_common.c", "fmi2_glue.c", "fmi2_model_exchange.c", "model.h")

#: The native FMUs and archives go to <build>/fmus/native and <build>/ssp/native, their FMI 3.0
#: builds to <build>/fmus/native/fmi3 and <build>/ssp/native/fmi3.
NATIVE_FOLDER = "native"
FMI3_FOLDER = "native/fmi3"

#: How the binaries are compiled: the order of the operations kept (no fused multiply-add, no
#: -ffast-math). tests/fmus/test_native_fmus.py also compiles the sources with -Werror.
CFLAGS = ("-std=c99", "-O2", "-ffp-contract=off", "-fPIC", "-shared", "-fvisibility=hidden",
          "-Wall", "-Wextra")

#: CoSimulation capabilities of the C glue (the pythonfmu-specific needsExecutionTool goes)
CAPABILITIES = {
    "needsExecutionTool": "false",
    "canHandleVariableCommunicationStepSize": "true",
    "canBeInstantiatedOnlyOncePerProcess": "false",
    "canGetAndSetFMUstate": "true",
    "canSerializeFMUstate": "true",
    "canNotUseMemoryManagementFunctions": "true",
    "providesDirectionalDerivative": "false",
}

#: Per model: (canInterpolateInputs, maxOutputDerivativeOrder) of its C code, written into the
#: modelDescription and into model_config.h (CAN_INTERPOLATE_INPUTS, MAX_OUTPUT_DERIVATIVE_ORDER)
#: so the glue answers as declared. The plant integrates its torque inputs as polynomials and
#: knows the derivatives of theta and tau_applied; the controller uses input derivatives in its
#: continuous reading and knows none of u; the reference has no inputs and knows all of its
#: outputs'; the sensor samples its inputs as they are set and knows none of its outputs'
#: derivatives (docs/cosimulation.md#input-derivatives).
DERIVATIVE_CAPABILITIES = {
    "FlexibleLinkPlant": (True, 2),
    "NesoAtsmcController": (True, 0),
    "ReferenceGenerator": (False, 2),
    "SensorModel": (False, 0),
}

_TYPES = {"Real": "TYPE_REAL", "Integer": "TYPE_INTEGER", "Boolean": "TYPE_BOOLEAN",
          "Enumeration": "TYPE_ENUMERATION"}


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
    root.set("generationTool", "flexcosim native (C, FMI 2.0)")
    co_simulation = root.find("CoSimulation")
    if co_simulation is None:
        raise BuildError(f"{root.get('modelName')}: modelDescription.xml has no CoSimulation")
    for name, value in CAPABILITIES.items():
        co_simulation.set(name, value)
    interpolates, output_order = DERIVATIVE_CAPABILITIES[root.get("modelName")]
    co_simulation.set("canInterpolateInputs", "true" if interpolates else "false")
    co_simulation.set("maxOutputDerivativeOrder", str(output_order))
    for old in co_simulation.findall("SourceFiles"):
        co_simulation.remove(old)
    source_files = ET.SubElement(co_simulation, "SourceFiles")  # shipped in sources/
    for name in ("fmi2_glue.c", model_file):
        ET.SubElement(source_files, "File", name=name)
    add_model_exchange(root, root.get("modelName"))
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
    lines = [f"/* Generated by flexcosim/packaging/native.py from {model}'s modelDescription.xml:",
             "   do not edit. */",
             "#ifndef FLEXCOSIM_MODEL_CONFIG_H", "#define FLEXCOSIM_MODEL_CONFIG_H", "",
             f'#define MODEL_IDENTIFIER_STRING "{model}"', f'#define MODEL_GUID "{guid}"',
             f"#define N_VARIABLES {len(variables)}",
             *_derivative_lines(model), "", "enum {"]
    lines += [f"    VR_{v.get('name')} = {v.get('valueReference')}," for v in variables]
    lines += ["};", "", *header_lines(root), *parameter_rules(model), *model_constants(model),
              *law_tables(model),
              "#define MODEL_VARIABLE_TABLE \\", _variable_table(model, variables), "", "#endif", ""]
    return "\n".join(lines)


def _derivative_lines(model: str) -> list[str]:
    """The #defines of the model's declared derivative capabilities (DERIVATIVE_CAPABILITIES)."""
    interpolates, output_order = DERIVATIVE_CAPABILITIES[model]
    return [f"#define CAN_INTERPOLATE_INPUTS {int(interpolates)}",
            f"#define MAX_OUTPUT_DERIVATIVE_ORDER {output_order}"]


def _variable_table(model: str, variables: list[ET.Element]) -> str:
    """The initialisers of the glue's table: name, type, causality, variability, start."""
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
    return ", \\\n".join(entries)


def _c_double(value: float) -> str:
    if value == math.inf:
        return "INFINITY"
    if value == -math.inf:
        return "-INFINITY"
    return float(value).hex()


def _c_string(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'




#: model -> {C macro: constant of its pure module}: numbers the C model shares with Python
CONSTANTS = {
    "FlexibleLinkPlant": {"PLANT_MODE_ROOTS": "MODE_ROOTS"},
    "SensorModel": {"SENSOR_DELAY_MAX": "DELAY_MAX", "SENSOR_TWO_PI": "TWO_PI",
                    "SENSOR_UNIT_53": "UNIT_53"},
}


def model_constants(model: str) -> list[str]:
    """#define lines of the model's shared constants (a number or a tuple of numbers each)."""
    folder, name, _, _ = DECLARATIONS[model]
    module = source_module(folder, name)
    lines = []
    for macro, attribute in CONSTANTS.get(model, {}).items():
        value = getattr(module, attribute)
        numbers = value if isinstance(value, tuple) else (value,)
        lines.append(f"#define {macro} {', '.join(_c_double(x) for x in numbers)}")
    return [*lines, ""] if lines else []


def law_tables(model: str) -> list[str]:
    """model_config.h lines of the controller's law tables, from the Python registry
    (neso_control_laws.LAWS): N_LAWS and the C functions of law N, ``lawN`` and
    ``advance_lawN``, in the order of the ``law`` parameter. A law added in Python without
    its C functions stops the build at compile time (an undeclared lawN), never an index out
    of bounds."""
    if model != "NesoAtsmcController":
        return []
    laws = source_module("controller", "neso_control_laws").LAWS
    numbers = [entry.number for entry in laws]
    if numbers != list(range(1, len(laws) + 1)):
        raise BuildError(f"{model}: the laws are numbered {numbers}, not 1..{len(laws)}")
    return [f"#define N_LAWS {len(laws)}",
            "#define LAW_TERMS_FUNCTIONS " + ", ".join(f"law{n}" for n in numbers),
            "#define LAW_ADVANCE_FUNCTIONS " + ", ".join(f"advance_law{n}" for n in numbers), ""]


def parameter_rules(model: str) -> list[str]:
    """model_config.h lines of the parameter rules (PARAMETER_RULES, CROSS_RULES) and of the
    cross rules' conditions, translated from their Python expressions (build.c_rules)."""
    parameters, crosses = parameter_declarations(model)
    rows = []
    for p in parameters:
        rows.append(f"    {{VR_{p.name}, {int(p.integral)}, {_c_double(p.minimum)}, "
                    f"{_c_double(p.maximum)}, {int(p.min_open)}, {int(p.max_open)}, {int(p.odd)}, "
                    f"{_c_string(p.allowed())}}}")
    lines = ["#define PARAMETER_RULES \\", ", \\\n".join(rows), "", "#define CROSS_RULES \\"]
    for names, text in crosses:
        refs = ", ".join([f"VR_{n}" for n in names] + ["-1"])
        lines.append(f"    {{{{{refs}}}, {_c_string(text)}}}, \\")
    lines.append("")
    try:
        return [*lines, *cross_rule_function(cross_rules(model))]
    except RuleTranslationError as error:
        raise BuildError(f"{model}: {error}") from None


def compile_binary(compiler: str, model_file: str, header: str, out: Path,
                   glue: str = "fmi2_glue.c") -> None:
    """Compile the glue (FMI 2.0's, or ``fmi3_glue.c``) and one model file with the generated
    header into ``out`` (.so)."""
    with tempfile.TemporaryDirectory(prefix="flexcosim_native_") as tmp:
        (Path(tmp) / "model_config.h").write_text(header)
        command = [compiler, *CFLAGS, f"-I{tmp}", f"-I{NATIVE_SOURCES}", f"-I{fmi_headers()}",
                   str(NATIVE_SOURCES / glue), str(NATIVE_SOURCES / model_file),
                   "-o", str(out), "-lm"]
        done = subprocess.run(command, capture_output=True, text=True)
        if done.returncode != 0:
            raise BuildError(f"compiling {model_file} failed: {done.stderr.strip()}")


@functools.cache
def native_fmu(compiler: str, model: str, python_xml: bytes,
               documentation: tuple[tuple[str, bytes], ...] = ()) -> bytes:
    """The native FMU (zip bytes) of ``model`` for the pythonfmu modelDescription.xml and
    documentation/ files given.

    Cached: the FMUs of every archive whose description is the build's are compiled once.
    """
    model_file = MODEL_FILES[model]
    xml_text, guid = native_model_description(python_xml, model_file)
    header = config_header(xml_text, guid)
    with tempfile.TemporaryDirectory(prefix="flexcosim_native_") as tmp:
        binary = Path(tmp) / f"{model}.so"
        compile_binary(compiler, model_file, header, binary)
        fmu_path = Path(tmp) / f"{model}.fmu"
        with zipfile.ZipFile(fmu_path, "w", zipfile.ZIP_DEFLATED) as archive:
            archive.writestr("modelDescription.xml", xml_text)
            archive.write(binary, f"binaries/linux64/{model}.so")
            for name in (*GLUE_FILES, model_file):
                archive.write(NATIVE_SOURCES / name, f"sources/{name}")
            archive.writestr("sources/model_config.h", header)
            for name, payload in documentation:
                archive.writestr(name, payload)
        return fmu_path.read_bytes()


def _description(fmu: bytes | Path) -> tuple[bytes, tuple[tuple[str, bytes], ...]]:
    """The modelDescription.xml and the documentation/ files of a pythonfmu FMU."""
    with zipfile.ZipFile(io.BytesIO(fmu) if isinstance(fmu, bytes) else fmu) as archive:
        documentation = tuple((n, archive.read(n)) for n in sorted(archive.namelist())
                              if n.startswith("documentation/") and not n.endswith("/"))
        return archive.read("modelDescription.xml"), documentation


def build_native_fmu(compiler: str, python_fmu: Path, out_dir: Path, make=native_fmu) -> Path:
    """The native twin of ``python_fmu`` (a pythonfmu FMU the build made), in ``out_dir``;
    ``make``: native_fmu (FMI 2.0) or native_fmi3.native_fmi3_fmu (FMI 3.0)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    fmu_path = out_dir / python_fmu.name
    fmu_path.write_bytes(make(compiler, python_fmu.stem, *_description(python_fmu)))
    return fmu_path


def build_native_archive(compiler: str, archive: Path, out_dir: Path, make=native_fmu) -> Path:
    """A copy of the .ssp ``archive`` whose FMUs are the native twins of its own FMUs (each
    from the modelDescription.xml of the archive's copy, start values included); ``make`` as
    for build_native_fmu."""
    out_dir.mkdir(parents=True, exist_ok=True)
    target = out_dir / archive.name
    with zipfile.ZipFile(archive) as source, zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as copy:
        for info in source.infolist():
            payload = source.read(info.filename)
            model = Path(info.filename).stem
            if info.filename.endswith(".fmu") and model in MODEL_FILES:
                payload = make(compiler, model, *_description(payload))
            copy.writestr(info, payload, compress_type=zipfile.ZIP_DEFLATED)
    return target


def build_native(out: Path) -> list[Path]:
    """Native FMUs into ``out/fmus/native`` and archives into ``out/ssp/native``.

    ``out`` is the folder of a finished pythonfmu build (``out/fmus``, ``out/ssp``). Without
    a C compiler, or on a system other than Linux (the binary goes to binaries/linux64), this
    prints one line and returns an empty list.
    """
    if not sys.platform.startswith("linux"):
        print(f"flexcosim build: native FMUs are built on Linux only (this is {sys.platform}): "
              "the native FMUs and archives are not built", file=sys.stderr)
        return []
    compiler = c_compiler()
    if compiler is None:
        print(f"flexcosim build: no C compiler ({compiler_name()}) found: the native "
              "FMUs and archives are not built", file=sys.stderr)
        return []
    return build_twins(compiler, out, NATIVE_FOLDER, native_fmu)


def build_twins(compiler: str, out: Path, folder: str, make=native_fmu) -> list[Path]:
    """The native twins ``make`` makes (FMI 2.0's, or native_fmi3's FMI 3.0 ones) of the
    build's FMUs and archives, into ``out/fmus/<folder>`` and ``out/ssp/<folder>``."""
    fmus = [build_native_fmu(compiler, out / "fmus" / f"{spec.model_name}.fmu",
                             out / "fmus" / folder, make) for spec in FMU_SPECS]
    archives = [build_native_archive(compiler, path, out / "ssp" / folder, make)
                for path in sorted((out / "ssp").glob("*.ssp"))]
    return [*fmus, *archives]


def native_archive(archive: Path | str) -> Path:
    """The native twin of an .ssp archive ``flexcosim build`` wrote: the archive of the same
    name in the native/ folder beside it (the ``--native`` option of study, sweep and paper).

    Raises FileNotFoundError, in one line, when there is none.
    """
    path = Path(archive)
    twin = path.parent / NATIVE_FOLDER / path.name
    if not twin.is_file():
        raise FileNotFoundError(f"--native: {path} has no native twin {twin} (`flexcosim build` "
                                "writes it when a C compiler is there)")
    return twin
