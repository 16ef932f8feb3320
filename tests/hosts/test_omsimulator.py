"""The archives in OpenModelica's OMSimulator, as they are (docs/hosting.md#omsimulator).

OMSimulator has no package that installs here: these tests run where ``FLEXCOSIM_OMSIMULATOR``
names its program (``.ci/run`` sets it to the prebuilt one), are skipped, with the reason,
otherwise, and a run given it fails if one of them is skipped (tests/helpers/outside_hosts.py).
Every FMI 2.0 archive loads and runs with no algebraic loop at initialisation (the FMUs'
InitialUnknowns declare their dependencies); the law-2 archive of each kind (pythonfmu FMUs,
native FMUs) is run with its .ssv bindings changed (theta0 and the reference amplitude, which
the FMU copies inside do not start from), so a run that ignored the bindings would show it,
and over 20 s as shipped, against our Gauss-Seidel and Jacobi runs; so are the sensed archives
of laws 1 and 3, which OMSimulator's KINSOL failed to initialise while the InitialUnknowns
declared no dependencies. The FMI 3.0 archives fail on OMSimulator's reading of their
dependencies: held as the documented behaviour, with its cause.
"""

from __future__ import annotations

import csv
import io
import os
import re
import signal
import subprocess
import sysconfig
import zipfile
from pathlib import Path

import numpy as np
import pytest
from lxml import etree
from outside_hosts import host_program

from flexcosim.master.execution import Master
from flexcosim.packaging.fmus import archive_names
from flexcosim.system.ssp import read_system

pytestmark = pytest.mark.host("omsimulator")


@pytest.fixture(autouse=True)
def _needs_omsimulator() -> None:
    """Skip (with the reason) before any of our own runs when the host is not given."""
    host_program("omsimulator")

ARCHIVE = "example1-cf-atsmc.ssp"   # law 2: continuous, so hosts can be compared closely
STOP = 2.0
THETA0, AMPLITUDE = 0.5, 0.5        # the changed bindings (the archive's: 1.0 and 1.0)
KINDS = {"pythonfmu": "ssp", "native": "ssp/native"}


def _libpython() -> str:
    return os.path.join(sysconfig.get_config_var("LIBDIR"), sysconfig.get_config_var("LDLIBRARY"))


def _rebind(source: Path, target: Path) -> Path:
    """A copy of the archive whose plant and reference .ssv give theta0 and the amplitude."""
    with zipfile.ZipFile(source) as zin, zipfile.ZipFile(target, "w") as zout:
        for info in zin.infolist():
            data = zin.read(info)
            for suffix, name in (("-plant.ssv", b"theta0"), ("-reference.ssv", b"amplitude")):
                if info.filename.endswith(suffix):
                    data, count = re.subn(rb'(name="' + name + rb'">\s*<ssv:Real value=")[^"]*',
                                          rb"\g<1>0.5", data)
                    assert count == 1, info.filename
            zout.writestr(info, data)
    return target


def _run(archive: Path, folder: Path, stop: float) -> tuple[subprocess.CompletedProcess[str], Path]:
    """OMSimulator on ``archive`` in a folder of its own (it unzips there; two runs of one model
    in one folder at the same second collide on its temporary folder's name)."""
    folder.mkdir(parents=True, exist_ok=True)
    result = folder / "oms.csv"
    env = dict(os.environ, LD_PRELOAD=_libpython())   # pythonfmu FMUs in a C++ host
    done = subprocess.run([host_program("omsimulator"), str(archive), f"--stopTime={stop}",
                           f"--resultFile={result.name}", "--stripRoot=true"],
                          cwd=folder, env=env, capture_output=True, text=True, timeout=900)
    return done, result


def _read(result: Path) -> dict[str, np.ndarray]:
    with result.open() as stream:
        rows = list(csv.reader(stream))
    header = [name.strip().strip('"') for name in rows[0]]
    data = np.array([[float(v) for v in row] for row in rows[1:] if row])
    # two rows per point (before and after its exchange, --emitEvents): keep the last one
    last = np.append(np.diff(data[:, header.index("time")]) > 0.0, True)
    return {name: data[last, i] for i, name in enumerate(header)}


#: The archives OMSimulator's KINSOL failed to initialise while the FMUs' InitialUnknowns
#: declared no dependencies (every output then depends on every input in FMI 2.0's reading):
#: laws 1 and 3 with the sensor between plant and controller, whose initial "loop"
#: u -> sensor -> plant.tau -> tau_applied -> controller had five unknowns. With the
#: dependencies declared there is no loop (docs/hosting.md#omsimulator). Each with its figures
#: over 20 s against our Gauss-Seidel run (measured, both kinds): theta's largest difference,
#: the first time it exceeds 1e-9 rad, and the RMS tracking error over 5-20 s, OMSimulator's
#: and ours.
ONCE_KINSOL_FAILS = {
    "example1-atsmc-sensed.ssp": (1.12e-4, 0.198, 2.023e-5, 1.961e-5),
    "example1-astsmc-sensed.ssp": (1.78e-5, 3.458, 2.159e-4, 2.163e-4),
    "rig-atsmc.ssp": (1.08e-7, 5.849, 3.493e-2, 3.493e-2),
}


def _omsimulator(archive: Path, folder: Path, stop: float = STOP) -> dict[str, np.ndarray]:
    done, result = _run(archive, folder, stop)
    output = done.stdout + done.stderr
    assert done.returncode == 0, output
    assert not [line for line in output.splitlines() if line.startswith(("error", "warning"))], output
    assert "Alg. loop" not in output, output     # none at initialisation, none in the run
    return _read(result)


def _ours(archive: Path, algorithm: str, stop: float) -> dict[str, np.ndarray]:
    run = Master(read_system(archive), algorithm=algorithm,
                 record=["plant.theta", "reference.r"]).run(stop_time=stop)
    assert run.ok
    return run.data


def _rms_e(time: np.ndarray, theta: np.ndarray, r: np.ndarray) -> float:
    after = time >= 5.0 - 1e-9      # the transient window of docs/hosting.md's figures
    return float(np.sqrt(np.mean((theta[after] - r[after]) ** 2)))


def _archive(built: Path, kind: str, name: str = ARCHIVE) -> Path:
    archive = built / KINDS[kind] / name
    assert archive.is_file(), archive
    return archive


@pytest.mark.parametrize("kind", list(KINDS))
def test_omsimulator_loads_and_runs_every_fmi2_archive(built: Path, tmp_path: Path,
                                                       kind: str) -> None:
    archives = sorted((built / KINDS[kind]).glob("*.ssp"))
    assert sorted(a.name for a in archives) == sorted(archive_names())
    for archive in archives:
        oms = _omsimulator(archive, tmp_path / archive.stem, stop=0.1)
        assert len(oms["time"]) == 101 and np.isfinite(oms["plant.theta"]).all(), archive.name


@pytest.mark.parametrize("kind", list(KINDS))
def test_omsimulator_runs_the_archive_with_its_bindings_and_tracks(built: Path, tmp_path: Path,
                                                                    kind: str) -> None:
    archive = _rebind(_archive(built, kind), tmp_path / ARCHIVE)
    oms = _omsimulator(archive, tmp_path / "run")
    time, theta, r = oms["time"], oms["plant.theta"], oms["reference.r"]
    assert time[0] == 0.0 and time[-1] == pytest.approx(STOP)
    assert theta[0] == THETA0                       # the .ssv binding, not the FMU's start (1.0)
    assert np.max(np.abs(r)) == pytest.approx(AMPLITUDE * np.max(np.abs(np.sin(time))), rel=1e-9)
    ours = _ours(archive, "gauss-seidel", STOP)
    # OMSimulator's oms-ma exchanges as our Gauss-Seidel does (docs/hosting.md#omsimulator);
    # it passes time as a running sum t += h (off by ~1e-13 s after 2,000 steps), which the
    # continuous law 2 carries into theta at about that size; its CSV prints 12 significant
    # digits (%.12g: 5e-13 rad at |theta| <= 1). Measured: 5e-12 rad over 20 s, both kinds.
    # 1e-9 rad leaves a wide margin over both and is far below the 1e-3 rad by which a Jacobi
    # exchange (one step late) or unapplied bindings (theta0 1.0) would differ.
    assert np.max(np.abs(theta - np.interp(time, ours["time"], ours["plant.theta"]))) <= 1e-9


@pytest.mark.parametrize("kind", [pytest.param("pythonfmu", marks=pytest.mark.slow), "native"])
def test_omsimulator_over_20_s_is_our_gauss_seidel_not_our_jacobi(built: Path, tmp_path: Path,
                                                                  kind: str) -> None:
    """docs/hosting.md's figures: 20,001 points, RMS e over 5-20 s 8.70e-5 rad, theta 5e-12 rad
    from our Gauss-Seidel run and 2.9e-3 rad from our Jacobi run (measured, both kinds)."""
    archive = _archive(built, kind)
    oms = _omsimulator(archive, tmp_path, stop=20.0)
    time, theta = oms["time"], oms["plant.theta"]
    assert len(time) == 20_001
    assert _rms_e(time, theta, oms["reference.r"]) == pytest.approx(8.70e-5, abs=0.005e-5)
    gauss_seidel, jacobi = (_ours(archive, algorithm, 20.0) for algorithm in ("gauss-seidel", "jacobi"))
    off = {name: np.max(np.abs(theta - np.interp(time, run["time"], run["plant.theta"])))
           for name, run in (("gauss-seidel", gauss_seidel), ("jacobi", jacobi))}
    assert off["gauss-seidel"] <= 1e-9              # the margin of the 2 s test above
    assert 1e-3 <= off["jacobi"] <= 1e-2            # measured 2.9e-3 rad


@pytest.mark.parametrize("kind", [pytest.param("pythonfmu", marks=pytest.mark.slow), "native"])
def test_omsimulator_runs_the_sensed_archives_its_kinsol_failed_as_our_gauss_seidel(
        built: Path, tmp_path: Path, kind: str) -> None:
    """docs/hosting.md#omsimulator: ONCE_KINSOL_FAILS initialise with no loop and run 20 s,
    20,001 points, within 5e-4 rad of our Gauss-Seidel run and at least 5e-3 rad from our
    Jacobi run (measured 1.0e-2 to 0.16 rad), RMS tracking error within 5 % of ours. Laws 1
    and 3 switch on the sign of s, so the 1e-13 s of OMSimulator's running-sum time grows
    (law 1: from 0.2 s on; law 3: 5e-12 rad up to 2 s, then up to the figure of the table;
    the test below shows the same growth in our own runs)."""
    for name, (theta_off, first, rms_oms, rms_ours) in ONCE_KINSOL_FAILS.items():
        archive = _archive(built, kind, name)
        oms = _omsimulator(archive, tmp_path / name, stop=20.0)
        time, theta = oms["time"], oms["plant.theta"]
        assert len(time) == 20_001, name
        gauss_seidel, jacobi = (_ours(archive, algorithm, 20.0)
                                for algorithm in ("gauss-seidel", "jacobi"))
        difference = {label: np.abs(theta - np.interp(time, run["time"], run["plant.theta"]))
                      for label, run in (("gauss-seidel", gauss_seidel), ("jacobi", jacobi))}
        off = {label: np.max(values) for label, values in difference.items()}
        assert off["gauss-seidel"] == pytest.approx(theta_off, rel=0.01), name
        assert time[np.argmax(difference["gauss-seidel"] > 1e-9)] == pytest.approx(first), name
        assert off["gauss-seidel"] <= 5e-4 and off["jacobi"] >= 5e-3, (name, off)
        assert _rms_e(time, theta, oms["reference.r"]) == pytest.approx(rms_oms, rel=1e-3)
        ours = _rms_e(gauss_seidel["time"], gauss_seidel["plant.theta"], gauss_seidel["reference.r"])
        assert ours == pytest.approx(rms_ours, rel=1e-3) and ours == pytest.approx(rms_oms, rel=0.05)


def test_omsimulator_the_transparent_sensor_changes_nothing(built: Path, tmp_path: Path) -> None:
    """docs/hosting.md#omsimulator: the sensed archives of laws 1 and 3 give OMSimulator's
    theta of the archives without the sensor, bit for bit (so the sensor is not why they
    differ from our runs by more than law 2)."""
    for law in ("atsmc", "astsmc"):
        plain, sensed = (_omsimulator(_archive(built, "native", f"example1-{law}{tail}.ssp"),
                                      tmp_path / f"{law}{tail}", stop=20.0)
                         for tail in ("", "-sensed"))
        assert np.array_equal(plain["plant.theta"], sensed["plant.theta"]), law


def test_law_1_over_20_s_is_fixed_to_1e_4_rad_only_by_its_start(built: Path) -> None:
    """Why law 1 is compared at 5e-4 rad and law 2 at 1e-9 (docs/hosting.md#omsimulator): in
    our own Gauss-Seidel runs a start angle one ulp (2.2e-16 rad) up moves law 1's theta by
    1.1e-4 rad over 20 s (1.8e-14 rad up to 2 s), law 2's by 1e-15 rad."""
    def theta(name: str, up: bool) -> np.ndarray:
        system = read_system(_archive(built, "native", name))
        plant = system.components["plant"].parameters
        plant["theta0"] = np.nextafter(plant["theta0"], 2.0) if up else plant["theta0"]
        run = Master(system, algorithm="gauss-seidel", record=["plant.theta"]).run(stop_time=20.0)
        return run.data["plant.theta"]

    moved = {name: np.abs(theta(name, True) - theta(name, False))
             for name in ("example1-atsmc-sensed.ssp", "example1-cf-atsmc-sensed.ssp")}
    assert moved["example1-atsmc-sensed.ssp"].max() == pytest.approx(1.13e-4, rel=0.01)
    assert moved["example1-atsmc-sensed.ssp"][:2001].max() <= 1e-13
    assert moved["example1-cf-atsmc-sensed.ssp"].max() <= 1e-14


SSD = "{http://ssp-standard.org/SSP1/SystemStructureDescription}"


def _altered(source: Path, target: Path, how: str) -> Path:
    """A copy of the archive with the power bonds' annotation at the root (where archives had
    it before), without OMSimulator's annotation, or with the names not identifiers."""
    with zipfile.ZipFile(source) as zin, zipfile.ZipFile(target, "w") as zout:
        for info in zin.infolist():
            data = zin.read(info)
            if info.filename == "SystemStructure.ssd":
                root = etree.fromstring(data)
                system = root.find(f"{SSD}System")
                annotations = system.find(f"{SSD}Annotations")
                if how == "bonds at the root":
                    etree.SubElement(root, f"{SSD}Annotations").append(annotations[1])
                elif how == "no OMSimulator annotation":
                    annotations.remove(annotations[0])
                else:
                    for element in (root, system):
                        element.set("name", "example1-cf-atsmc")
                data = etree.tostring(root)
            zout.writestr(info, data)
    return target


@pytest.mark.parametrize(("how", "errors"), [
    ("bonds at the root", ["[importFromSnapshot] wrong xml schema detected"]),
    ("no OMSimulator annotation", ["[NewSystem] internal error",
                                   '[importFromSnapshot] Unable to add System "example1_cf_atsmc"']),
    ("names not identifiers", ['[NewModel] "example1-cf-atsmc" is not a valid ident']),
])
def test_omsimulator_refuses_what_the_writer_avoids(built: Path, tmp_path: Path, how: str,
                                                    errors: list[str]) -> None:
    """docs/hosting.md#omsimulator: each form the writer avoids makes the import fail, and the
    program then aborts without a result (docs/cosimulation.md#annotations, #power-bonds)."""
    archive = _altered(_archive(built, "native"), tmp_path / ARCHIVE, how)
    done, result = _run(archive, tmp_path / "run", STOP)
    output = done.stdout + done.stderr
    assert done.returncode == -signal.SIGABRT and not result.exists(), output
    for error in errors:
        assert error in output


def _rewrite_dependencies(source: Path, target: Path, as_indices: bool,
                          no_initial_dependency: bool = False) -> Path:
    """A copy of an FMI 3.0 archive whose FMUs' Output and InitialUnknown dependencies are
    dropped, or rewritten as the 1-based ModelVariables indices FMI 2.0 uses (which is how
    OMSimulator reads the Outputs'); with ``no_initial_dependency`` the InitialUnknowns
    declare none (an empty list)."""
    def description(xml: bytes) -> bytes:
        root = etree.fromstring(xml)
        index = {v.get("valueReference"): i + 1 for i, v in enumerate(root.find("ModelVariables"))}
        for output in root.find("ModelStructure").iter("Output", "InitialUnknown"):
            if no_initial_dependency and output.tag == "InitialUnknown":
                output.set("dependencies", "")
                output.set("dependenciesKind", "")
            elif as_indices:
                references = output.get("dependencies").split()
                output.set("dependencies", " ".join(str(index[d]) for d in references))
            else:
                for name in ("dependencies", "dependenciesKind"):
                    output.attrib.pop(name)
        return etree.tostring(root, xml_declaration=True, encoding="UTF-8")

    def fmu(data: bytes) -> bytes:
        buffer = io.BytesIO()
        with zipfile.ZipFile(io.BytesIO(data)) as zin, zipfile.ZipFile(buffer, "w") as zout:
            for info in zin.infolist():
                entry = zin.read(info)
                zout.writestr(info, description(entry) if info.filename == "modelDescription.xml" else entry)
        return buffer.getvalue()

    with zipfile.ZipFile(source) as zin, zipfile.ZipFile(target, "w") as zout:
        for info in zin.infolist():
            entry = zin.read(info)
            zout.writestr(info, fmu(entry) if info.filename.endswith(".fmu") else entry)
    return target


def test_omsimulator_fmi3_refuses_the_archives_on_their_dependencies(built: Path,
                                                                     tmp_path: Path) -> None:
    """The known behaviour (docs/hosting.md#omsimulator): it reads FMI 3.0 ``dependencies``
    (value references) as FMI 2.0 indices (1-based), so value reference 0 is no index and the
    controller is refused; the import fails and the program aborts, no result. Every archive."""
    archives = sorted((built / "ssp" / "native" / "fmi3").glob("*.ssp"))
    assert sorted(a.name for a in archives) == sorted(archive_names())
    for archive in archives:
        done, result = _run(archive, tmp_path / archive.stem, STOP)
        output = done.stdout + done.stderr
        assert done.returncode == -signal.SIGABRT and not result.exists(), output
        assert "Output u has bad dependency on variable with index 0 which couldn't be resolved" in output
        assert ("[initializeDependencyGraph_outputs] controller: erroneous dependencies detected in "
                "modelDescription.xml") in output


def test_omsimulator_fmi3_cause_indices_run_and_no_dependencies_need_derivatives(
        built: Path, tmp_path: Path) -> None:
    """The cause, shown both ways: the same dependencies written as FMI 2.0 indices run the
    FMI 3.0 archive as our Gauss-Seidel (5e-12 rad, as the FMI 2.0 archive), with the loop at
    initialisation reported all the same; without the attribute (every output depends on
    every input) its loop solver, KINSOL, asks the plant for directional derivatives at every
    point and fails, the run goes on with the loop unsolved (exit status 0, 2.9e-3 rad off)
    -- measured, 2 s."""
    archive = built / "ssp" / "native" / "fmi3" / ARCHIVE
    ours = _ours(archive, "gauss-seidel", STOP)
    done, result = _run(_rewrite_dependencies(archive, tmp_path / "indices.ssp", True),
                        tmp_path / "indices", STOP)
    assert np.max(np.abs(_read(result)["plant.theta"] - ours["plant.theta"])) <= 1e-9
    # its FMI 3.0 import ignores the InitialUnknowns' dependencies: the initial loop
    # tau -> tau_applied -> u, which the FMI 2.0 archive does not show, is reported with them
    # as indices and with none declared at all
    assert "info:    Alg. loop (size 3/7)" in done.stdout + done.stderr
    done, _ = _run(_rewrite_dependencies(archive, tmp_path / "empty.ssp", True, True),
                   tmp_path / "empty", STOP)
    assert "info:    Alg. loop (size 3/7)" in done.stdout + done.stderr
    sensed = built / "ssp" / "native" / "fmi3" / "example1-atsmc-sensed.ssp"
    done, _ = _run(_rewrite_dependencies(sensed, tmp_path / "sensed.ssp", True),
                   tmp_path / "sensed", 0.1)    # so the sensed law 1 meets KINSOL again
    assert "info:    Alg. loop (size 5/13)" in done.stdout + done.stderr
    assert "doesn't support directional derivatives" in done.stdout + done.stderr
    done, result = _run(_rewrite_dependencies(archive, tmp_path / "none.ssp", False),
                        tmp_path / "none", STOP)
    output = done.stdout + done.stderr
    assert done.returncode == 0, output
    assert output.count("doesn't support directional derivatives "
                        "(providesDirectionalDerivative = false in modelDescription.xml)") == 2001
    assert output.count("KINSol failed with flag = -11") == 2001
    unsolved = _read(result)
    assert np.max(np.abs(unsolved["plant.theta"] - ours["plant.theta"])) >= 1e-3
