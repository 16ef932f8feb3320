"""Build the FMUs with pythonfmu and complete their modelDescription.xml.

pythonfmu 0.7.0 writes no units, no UnitDefinitions, no output dependencies, no
InitialUnknowns and no DefaultExperiment; ``fmpy validate`` then fails (design/toolchain.md).
This module stages each FMU's sources (adapter, pure modules, and the shared glue under an
FMU-specific name), lets pythonfmu build the archive, and rewrites modelDescription.xml from
the adapter's own ``VARIABLES`` table, so that names, units and descriptions are declared once.
"""

from __future__ import annotations

import importlib.util
import shutil
import struct
import sys
import tempfile
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from xml.etree import ElementTree as ET

REPO_ROOT = Path(__file__).resolve().parents[1]
FMU_SOURCES = REPO_ROOT / "fmus"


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


FMU_SPECS: tuple[FmuSpec, ...] = (
    FmuSpec("FlexibleLinkPlant", "plant", "flexlink_plant_fmu.py", ("flexlink_dynamics.py",)),
    FmuSpec("NesoAtsmcController", "controller", "neso_atsmc_controller_fmu.py",
            ("neso_observer.py", "neso_atsmc_laws.py")),
    FmuSpec("ReferenceGenerator", "reference", "reference_generator_fmu.py",
            ("reference_trajectories.py",)),
)

#: SI unit definitions: name -> exponents of the FMI base units (kg, m, s, A, K, mol, cd, rad).
UNIT_DEFINITIONS: dict[str, dict[str, int] | None] = {
    "1": {},
    "s": {"s": 1},
    "m": {"m": 1},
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
    # Gains of the super-twisting law multiply |s|^(1/2): FMI 2.0 base-unit exponents are
    # integers, so these units are declared by name only (no BaseUnit).
    "rad^0.5/s": None,
    "rad^0.5/s2": None,
    "rad^0.5/s3": None,
}


class BuildError(RuntimeError):
    """A build step failed; the message says which FMU and why."""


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


def complete_model_description(xml_text: bytes, variables: tuple, spec: FmuSpec) -> bytes:
    """Add units, descriptions, ModelStructure and DefaultExperiment to pythonfmu's XML."""
    root = ET.fromstring(xml_text)
    by_name = {v.name: v for v in variables}
    model_variables = root.find("ModelVariables")
    scalar_variables = list(model_variables)
    index_of = {}
    used_units = set()
    for index, element in enumerate(scalar_variables, start=1):
        name = element.get("name")
        declared = by_name[name]
        index_of[name] = index
        element.set("description", declared.description)
        type_element = element[0]
        if type_element.tag == "Real":
            type_element.set("unit", declared.unit)
            used_units.add(declared.unit)
    # UnitDefinitions come first among the children of fmiModelDescription (FMI 2.0 schema).
    unit_definitions = ET.Element("UnitDefinitions")
    for unit in sorted(used_units):
        if unit not in UNIT_DEFINITIONS:
            raise BuildError(f"{spec.model_name}: unit '{unit}' has no entry in UNIT_DEFINITIONS")
        unit_element = ET.SubElement(unit_definitions, "Unit", name=unit)
        exponents = UNIT_DEFINITIONS[unit]
        if exponents is not None:
            ET.SubElement(unit_element, "BaseUnit", {k: str(v) for k, v in exponents.items()})
    co_simulation = root.find("CoSimulation")
    root.insert(list(root).index(co_simulation) + 1, unit_definitions)
    # DefaultExperiment goes after LogCategories, before ModelVariables.
    old = root.find("DefaultExperiment")
    if old is not None:
        root.remove(old)
    experiment = ET.Element("DefaultExperiment", startTime="0.0", stopTime=repr(spec.stop_time),
                            stepSize=repr(spec.step_size))
    root.insert(list(root).index(model_variables), experiment)
    # ModelStructure: outputs with their direct dependencies on inputs, and InitialUnknowns.
    structure = root.find("ModelStructure")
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
            ET.SubElement(initial_element, "Unknown", index=str(index_of[var.name]))
    ET.indent(root)
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="utf-8")


def build_fmu(spec: FmuSpec, out_dir: Path) -> Path:
    """Build one FMU into ``out_dir`` and return its path."""
    from pythonfmu.builder import FmuBuilder

    source = FMU_SOURCES / spec.folder
    out_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix=f"flexcosim_{spec.folder}_") as tmp:
        stage = Path(tmp)
        shutil.copy2(source / spec.adapter, stage / spec.adapter)
        project_files = []
        for module in spec.pure_modules:
            shutil.copy2(source / module, stage / module)
            project_files.append(stage / module)
        glue = stage / f"{spec.glue_module}.py"
        shutil.copy2(FMU_SOURCES / "common" / "fmu_glue.py", glue)
        project_files.append(glue)
        adapter_class = _load_adapter_class(stage, spec)
        fmu_path = FmuBuilder.build_FMU(
            stage / spec.adapter,
            dest=out_dir / f"{spec.model_name}.fmu",
            project_files=project_files,
            canGetAndSetFMUstate=True,
            canSerializeFMUstate=True,
        )
        sys.modules.pop(Path(spec.adapter).stem, None)
    _rewrite_model_description(Path(fmu_path), adapter_class.VARIABLES, spec)
    return Path(fmu_path)


def elf_symbol_offset(image: bytes, name: bytes) -> int:
    """File offset of the code of symbol ``name`` in a 64-bit little-endian ELF image."""
    if image[:4] != b"\x7fELF" or image[4] != 2 or image[5] != 1:
        raise BuildError("not a 64-bit little-endian ELF file")
    (section_table,) = struct.unpack_from("<Q", image, 0x28)
    entry_size, count, _ = struct.unpack_from("<HHH", image, 0x3A)
    sections = [struct.unpack_from("<IIQQQQIIQQ", image, section_table + i * entry_size)
                for i in range(count)]
    for _, kind, _, _, offset, size, link, _, _, sym_size in sections:
        if kind not in (2, 11):  # SHT_SYMTAB, SHT_DYNSYM
            continue
        strings = sections[link][4]
        for j in range(size // sym_size):
            st_name, _, _, st_shndx, st_value, _ = struct.unpack_from(
                "<IBBHQQ", image, offset + j * sym_size)
            start = strings + st_name
            if image[start:image.index(b"\0", start)] == name and st_value and st_shndx:
                home = sections[st_shndx]
                return st_value - home[3] + home[4]
    raise BuildError(f"symbol {name.decode()} not found")


#: endbr64 (kept: _dl_fini calls the function indirectly) followed by ret.
_RETURN_AT_ONCE = bytes.fromhex("f30f1efac3")


def patch_pythonfmu_binary(image: bytes) -> bytes:
    """Disable pythonfmu 0.7.0's ``finalizePythonInterpreter`` in its Linux binary.

    Measured with valgrind on this project's FMUs: at process exit (or at dlclose) the
    binary's static destructor releases the shared_ptr holding its interpreter state, then
    its ELF fini function ``finalizePythonInterpreter`` releases the same shared_ptr again,
    reading and decrementing a freed control block ("Invalid read of size 4 ... 8 bytes
    inside a block of size 128 free'd"). Depending on what reused that memory, the host then
    aborts at exit ("corrupted double-linked list"). The function only resets that
    shared_ptr, which the static destructor does anyway, so making it return at once leaves
    a single, correct release. The patch keeps the function's endbr64 landing pad.
    """
    offset = elf_symbol_offset(image, b"finalizePythonInterpreter")
    if image[offset:offset + 4] != _RETURN_AT_ONCE[:4]:
        raise BuildError("unexpected code at finalizePythonInterpreter: pythonfmu changed?")
    if image[offset:offset + 5] == _RETURN_AT_ONCE:
        return image
    return image[:offset] + _RETURN_AT_ONCE + image[offset + 5:]


def _rewrite_model_description(fmu_path: Path, variables: tuple, spec: FmuSpec) -> None:
    """Complete modelDescription.xml and patch the Linux binary inside a built FMU."""
    with zipfile.ZipFile(fmu_path) as archive:
        entries = [(info, archive.read(info.filename)) for info in archive.infolist()]
    tmp_path = fmu_path.with_suffix(".fmu.tmp")
    with zipfile.ZipFile(tmp_path, "w", zipfile.ZIP_DEFLATED) as archive:
        for info, payload in entries:
            if info.filename == "modelDescription.xml":
                payload = complete_model_description(payload, variables, spec)
            elif info.filename == f"binaries/linux64/{spec.model_name}.so":
                payload = patch_pythonfmu_binary(payload)
            archive.writestr(info.filename, payload)
    tmp_path.replace(fmu_path)


SSP_SOURCES = REPO_ROOT / "ssp"

#: law number -> archive suffix (interfaces.md: example1-atsmc.ssp, example1-cf-atsmc.ssp, ...)
LAW_SUFFIXES = {1: "atsmc", 2: "cf-atsmc", 3: "astsmc", 4: "ladrc", 5: "pid"}

#: example -> the parameter sets of ssp/ bound to each component
EXAMPLE_PARAMETER_SETS = {
    1: {"plant": "example1-plant.ssv", "controller": "example1-controller.ssv",
        "reference": "reference-sine.ssv"},
    2: {"plant": "example2-plant.ssv", "controller": "example2-controller.ssv",
        "reference": "reference-sine.ssv"},
}


def ssp_name(example: int, law: int) -> str:
    """The archive name of an example and law, e.g. ``example1-cf-atsmc.ssp``."""
    return f"example{example}-{LAW_SUFFIXES[law]}.ssp"


def build_systems(out: Path, fmu_dir: Path) -> list[Path]:
    """One .ssp archive per paper example and law, from ssp/closed-loop.ssd and the .ssv sets.

    The template is read with the built FMUs beside it (so that its connectors are checked
    against the FMUs' interfaces), each scenario's parameter sets are bound to the components
    and the law is selected; orchestrator.ssp writes the archive (FMUs in resources/, one
    .ssv per component, every set named "default").
    """
    from orchestrator.ssp import read_ssv, read_system, write_ssp

    out.mkdir(parents=True, exist_ok=True)
    written = []
    with tempfile.TemporaryDirectory(prefix="flexcosim_ssp_") as tmp:
        stage = Path(tmp)
        (stage / "resources").mkdir()
        shutil.copy2(SSP_SOURCES / "closed-loop.ssd", stage / "SystemStructure.ssd")
        for spec in FMU_SPECS:
            shutil.copy2(fmu_dir / f"{spec.model_name}.fmu", stage / "resources")
        for example, sets in EXAMPLE_PARAMETER_SETS.items():
            for law in LAW_SUFFIXES:
                system = read_system(stage)
                system.name = f"example{example}-{LAW_SUFFIXES[law]}"
                for component, ssv in sets.items():
                    system.components[component].parameters.update(read_ssv(SSP_SOURCES / ssv))
                system.components["controller"].parameters["law"] = law
                written.append(write_ssp(system, out / ssp_name(example, law)))
    return written


def build_all(out: Path) -> list[Path]:
    """Build every FMU into ``out/fmus`` and the paper's .ssp archives into ``out/ssp``."""
    from orchestrator.native_build import build_native

    fmus = [build_fmu(spec, out / "fmus") for spec in FMU_SPECS]
    return fmus + build_systems(out / "ssp", out / "fmus") + build_native(out)
