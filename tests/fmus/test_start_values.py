"""Every FMU copy of every archive runs from its declared start values in FMPy's simulate_fmu.

A user who unzips an archive and runs one of its FMUs with ``fmpy simulate`` gets FMPy's own
extraction, which unpacks only binaries/ and resources/: the values an FMU uses when nobody
sets them must still be the starts its modelDescription.xml declares (the archive's values in
its copies). The pythonfmu FMUs read them from resources/start_values.json, the native ones
have them compiled in (docs/hosting.md#parameters-the-archives-carry). A missing or damaged
file fails fmi2Instantiate with the reason.
"""

from __future__ import annotations

import zipfile
from pathlib import Path

import pytest
from flexcosim_parameters import parse_start
from fmpy import read_model_description, simulate_fmu

from flexcosim.packaging.fmus import (
    EXAMPLE_PARAMETER_SETS,
    archive_variants,
    scenario_variants,
    sensed_archive_names,
    ssp_name,
)

#: One communication step of the FMUs' DefaultExperiment: the parameters are read back at
#: the first output point, so a step is enough (and keeps 84 runs fast).
STEP = 1e-3

ARCHIVES = ([ssp_name(example, law, robust) for example in EXAMPLE_PARAMETER_SETS
              for law, robust in archive_variants()]
             + [ssp_name(example, law, scenario=scenario) for example in EXAMPLE_PARAMETER_SETS
                for law, scenario in scenario_variants()]
             + sensed_archive_names())

#: build -> the folder of its archives in the build
BUILDS = {"pythonfmu": Path("ssp"), "native": Path("ssp", "native")}


def _archive(built: Path, build: str, archive: str) -> Path:
    path = built / BUILDS[build] / archive
    if build == "native" and not path.parent.is_dir():
        pytest.skip("no native archives (the build found no C compiler)")
    return path


def _copies(archive: Path, folder: Path) -> list[Path]:
    """The FMU files of an .ssp archive, unzipped as a user would."""
    with zipfile.ZipFile(archive) as ssp:
        names = [n for n in ssp.namelist() if n.endswith(".fmu")]
        ssp.extractall(folder, members=names)
    return [folder / n for n in sorted(names)]


def _read_back(fmu: Path) -> list[str]:
    """simulate_fmu the FMU for one step, nothing set; one line per parameter whose value
    differs from the start its modelDescription.xml declares."""
    parameters = [v for v in read_model_description(str(fmu)).modelVariables
                  if v.causality == "parameter"]
    result = simulate_fmu(str(fmu), stop_time=STEP, output_interval=STEP,
                          output=[v.name for v in parameters])
    convert = {"Real": float, "Integer": int, "Enumeration": int, "Boolean": bool}
    wrong = []
    for v in parameters:
        declared = parse_start(v.start, v.type)
        value = convert[v.type](result[v.name][0])
        if value != declared or type(value) is not type(declared):
            wrong.append(f"{fmu.name} {v.name} = {value!r}, declared start {declared!r}")
    return wrong


def test_the_build_writes_these_archives(built: Path) -> None:
    for build, folder in BUILDS.items():
        if (built / folder).is_dir() or build == "pythonfmu":
            assert sorted(p.name for p in (built / folder).glob("*.ssp")) == sorted(ARCHIVES)


@pytest.mark.parametrize("archive", ARCHIVES)
@pytest.mark.parametrize("build", BUILDS)
def test_every_fmu_copy_uses_its_declared_starts_in_simulate_fmu(
        built: Path, tmp_path: Path, build: str, archive: str) -> None:
    copies = _copies(_archive(built, build, archive), tmp_path)
    sensor = ["SensorModel"] if archive in sensed_archive_names() else []
    assert [c.stem for c in copies] == ["FlexibleLinkPlant", "NesoAtsmcController",
                                        "ReferenceGenerator", *sensor]
    assert [line for fmu in copies for line in _read_back(fmu)] == []


def test_the_copies_declare_the_archives_values(built: Path, tmp_path: Path) -> None:
    """What the read-back above holds apart: Example 2's copies declare the law the archive
    selects and Example 2's actuator, not the FMUs' defaults (Example 1, law 1)."""
    copies = {c.stem: c for c in _copies(built / "ssp" / "example2-cf-atsmc.ssp", tmp_path)}

    def start(fmu: Path, name: str) -> str:
        return next(v.start for v in read_model_description(str(fmu)).modelVariables
                    if v.name == name)

    bare = built / "fmus"
    assert (start(copies["NesoAtsmcController"], "law"),
            start(bare / "NesoAtsmcController.fmu", "law")) == ("2", "1")
    assert (start(copies["FlexibleLinkPlant"], "tau_max"),
            start(bare / "FlexibleLinkPlant.fmu", "tau_max")) == ("2.0", "10.0")


def _damaged(fmu: Path, target: Path, payload: bytes | None) -> Path:
    """A copy of ``fmu`` whose resources/start_values.json is ``payload`` (None: left out)."""
    with zipfile.ZipFile(fmu) as source, zipfile.ZipFile(target, "w") as copy:
        for info in source.infolist():
            if info.filename != "resources/start_values.json":
                copy.writestr(info, source.read(info.filename))
            elif payload is not None:
                copy.writestr(info, payload)
    return target


@pytest.mark.parametrize(("payload", "reason"), [
    (None, "No such file or directory"),
    (b"{not json", "not JSON"),
    (b'{"law": "2"}', "no start for "),
    (b'{"law": "two"}', "start of law is 'two', not a Integer value"),
])
def test_a_missing_or_damaged_start_file_fails_instantiate(
        built: Path, tmp_path: Path, capsys: pytest.CaptureFixture, payload: bytes | None,
        reason: str) -> None:
    """No silent fallback to the defaults: fmi2Instantiate fails, on standard error and in the
    log of a host that turned logging on, with the file and what is wrong."""
    fmu = _damaged(built / "fmus" / "NesoAtsmcController.fmu", tmp_path / "c.fmu", payload)
    logged = []

    def logger(environment: object, instance: bytes, status: int, category: bytes,
               message: bytes) -> None:
        logged.append(message.decode())

    with pytest.raises(Exception, match="Failed to instantiate"):
        simulate_fmu(str(fmu), stop_time=STEP, debug_logging=True, logger=logger)
    line = capsys.readouterr().err.strip().splitlines()[-1]
    assert "NesoAtsmcController 'NesoAtsmcController': fmi2Instantiate: the parameters' start " \
           "values cannot be read from " in line
    assert "resources/start_values.json: " in line and reason in line
    assert any(reason in message for message in logged)
