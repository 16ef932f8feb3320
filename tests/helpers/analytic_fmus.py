"""Test FMUs with a known co-simulation order, built for real with pythonfmu.

``oscillator_ssp`` builds tests/helpers/oscillator_position_fmu.py and
tests/helpers/oscillator_velocity_fmu.py
(patched as ``flexcosim build`` patches the project's FMUs), declares their outputs' direct
dependencies (pythonfmu writes none, and FMI's default "all inputs" would make the loop an
algebraic one for Gauss-Seidel) and wires them into an .ssp: plant.theta -> controller.y,
controller.u -> plant.velocity. The exact solution is theta0 cos(omega t).
"""

from __future__ import annotations

import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

HERE = Path(__file__).resolve().parent

#: per test FMU: each output and the inputs it depends on directly
DEPENDENCIES = {
    "oscillator_position_fmu": {"theta": (), "dtheta": ("velocity",), "tip_deflection": (), "r": ()},
    "oscillator_velocity_fmu": {"u": (), "e": ("y",)},
}


def _declare_dependencies(xml: bytes, outputs: dict[str, tuple[str, ...]]) -> bytes:
    """modelDescription.xml with ModelStructure/Outputs and InitialUnknowns declared."""
    root = ET.fromstring(xml)
    variables = root.find("ModelVariables")
    index = {v.get("name"): str(i + 1) for i, v in enumerate(variables)}
    for variable in variables:
        if variable.get("causality") == "output":  # initial=exact: no InitialUnknowns needed
            variable.set("initial", "exact")
            variable.find("Real").set("start", "0.0")
    structure = root.find("ModelStructure")
    for child in list(structure):
        structure.remove(child)
    listed = ET.SubElement(structure, "Outputs")
    for name, deps in outputs.items():
        ET.SubElement(listed, "Unknown", index=index[name],
                      dependencies=" ".join(index[d] for d in deps))
    return ET.tostring(root, xml_declaration=True, encoding="UTF-8")


def build(script: str, folder: Path) -> Path:
    """Build tests/<script>.py into ``folder``, patched, with its dependencies declared."""
    from pythonfmu.builder import FmuBuilder

    from flexcosim.packaging.pythonfmu_patch import patch_fmu_entries

    built = Path(FmuBuilder.build_FMU(HERE / f"{script}.py", dest=folder / "raw"))
    fmu = folder / built.name
    with zipfile.ZipFile(built) as source:
        entries = [(info, source.read(info.filename)) for info in source.infolist()]
    with zipfile.ZipFile(fmu, "w") as target:
        for info, payload in patch_fmu_entries(entries, built.stem):
            if info.filename == "modelDescription.xml":
                payload = _declare_dependencies(payload, DEPENDENCIES[script])
            target.writestr(info, payload)
    return fmu


def oscillator_ssp(folder: Path, omega: float = 6.283185307179586, stop_time: float = 1.0) -> Path:
    """The split oscillator as an .ssp archive in ``folder`` (components plant, controller)."""
    from flexcosim.system.model import System
    from flexcosim.system.ssp import write_ssp

    system = System(name="oscillator", stop_time=stop_time, step_size=1e-3)
    system.add_component("plant", build("oscillator_position_fmu", folder),
                         {"omega": omega, "theta0": 1.0})
    system.add_component("controller", build("oscillator_velocity_fmu", folder),
                         {"omega": omega, "theta0": 1.0, "u0": 0.0})
    system.connect("plant.theta", "controller.y")
    system.connect("controller.u", "plant.velocity")
    return write_ssp(system, folder / "oscillator.ssp")
