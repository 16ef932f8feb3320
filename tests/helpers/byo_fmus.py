"""Controller FMUs for the bring-your-own-controller tests, built for real with pythonfmu.

``pd_controller_fmu(folder)`` builds tests/helpers/pd_controller_fmu.py (the PD law of
tests/helpers/pd_law.py shipped inside), patched as ``flexcosim build`` patches the
project's FMUs, with NesoAtsmcController's units declared on its connectors (pythonfmu
writes none), its outputs exact at start and depending on no input (they are computed in
the step, as an in-process component's: flexcosim.master.python_component). ``unit`` and
``rename`` make the faulty variants the refusals are tested with: a connector of another
unit, a connector missing.
"""

from __future__ import annotations

import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

HERE = Path(__file__).resolve().parent

#: NesoAtsmcController's units of the connectors (docs/fmus.md)
UNITS = {"y": "rad", "r": "rad", "dr": "rad/s", "ddr": "rad/s2", "tau_applied": "N.m",
         "u": "N.m", "e": "rad"}


def _described(xml: bytes, units: dict[str, str], rename: dict[str, str]) -> bytes:
    """modelDescription.xml with units (and their UnitDefinitions), outputs exact at 0 with
    no direct dependency, and the variables of ``rename`` under other names."""
    root = ET.fromstring(xml)
    definitions = ET.Element("UnitDefinitions")
    for unit in sorted(set(units.values())):
        ET.SubElement(definitions, "Unit", name=unit)
    root.insert(list(root).index(root.find("CoSimulation")) + 1, definitions)
    for variable in root.find("ModelVariables"):
        name = variable.get("name")
        real = variable.find("Real")
        if name in units:
            real.set("unit", units[name])
        if variable.get("causality") == "output":
            variable.set("initial", "exact")
            real.set("start", "0.0")
        if name in rename:
            variable.set("name", rename[name])
    for unknown in root.find("ModelStructure").find("Outputs"):
        unknown.set("dependencies", "")
    return ET.tostring(root, xml_declaration=True, encoding="UTF-8")


def pd_controller_fmu(folder: Path, unit: dict[str, str] | None = None,
                      rename: dict[str, str] | None = None) -> Path:
    """Build the PD controller FMU into ``folder`` (``unit``: connector units to change,
    ``rename``: connectors to give another name); returns its path."""
    from pythonfmu.builder import FmuBuilder

    from flexcosim.packaging.pythonfmu_patch import patch_fmu_entries

    folder.mkdir(parents=True, exist_ok=True)
    built = Path(FmuBuilder.build_FMU(HERE / "pd_controller_fmu.py", dest=folder / "raw",
                                      project_files=[HERE / "pd_law.py"]))
    fmu = folder / built.name
    units = {**UNITS, **(unit or {})}
    with zipfile.ZipFile(built) as source:
        entries = [(info, source.read(info.filename)) for info in source.infolist()]
    with zipfile.ZipFile(fmu, "w") as target:
        for info, payload in patch_fmu_entries(entries, built.stem):
            if info.filename == "modelDescription.xml":
                payload = _described(payload, units, rename or {})
            target.writestr(info, payload)
    return fmu
