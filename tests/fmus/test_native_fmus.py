"""The native (C) FMUs: equal to the pythonfmu FMUs, FMI-conformant, loadable without Python.

The reference is the pythonfmu build of the same models: every archive of ``ssp/native`` must
give our master the CSV of the pythonfmu archive byte for byte (bit-identical doubles, over
20 s, both coupling schemes). The native binaries must hold no Python symbol and run in hosts
that have no Python at all: a C host compiled here and the ecos program without LD_PRELOAD.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

import numpy as np
import other_tools as tools
import pytest
from fmpy import extract, read_model_description
from fmpy.validation import validate_fmu
from fmu_driver import DrivenFmu, run_failing_in_subprocess

from flexcosim.packaging.native_me import MODEL_EXCHANGE_MODELS, added_locals

REPO_ROOT = Path(__file__).resolve().parents[2]
MODELS = ("FlexibleLinkPlant", "NesoAtsmcController", "ReferenceGenerator", "SensorModel")
ARCHIVES = tuple(f"example{n}-{law}.ssp" for n in (1, 2)
                 for law in ("atsmc", "cf-atsmc", "astsmc", "ladrc", "pid"))


@pytest.fixture(scope="module")
def native(built: Path) -> Path:
    """The native build folder, or a skip if this machine has no C compiler."""
    folder = built / "fmus" / "native"
    if not folder.is_dir():
        pytest.skip("no native FMUs: the build found no C compiler")
    return folder


def _run_master(archive: Path, csv: Path, *options: str) -> bytes:
    subprocess.run([sys.executable, "-m", "flexcosim", "run", str(archive), "--output",
                    str(csv), *options], check=True, capture_output=True, text=True, cwd=REPO_ROOT)
    return csv.read_bytes()


# -- equal results ---------------------------------------------------------------------------

@pytest.mark.parametrize("name", ARCHIVES)
def test_native_archive_gives_the_pythonfmu_results_bit_for_bit(built: Path, native: Path,
                                                                tmp_path: Path, name: str) -> None:
    """20 s of each archive, Gauss-Seidel and Jacobi: the two CSVs are byte-identical."""
    for algorithm in ("gauss-seidel", "jacobi"):
        options = ("--algorithm", algorithm, "--stop-time", "20")
        python = _run_master(built / "ssp" / name, tmp_path / f"python-{algorithm}.csv", *options)
        compiled = _run_master(built / "ssp" / "native" / name, tmp_path / f"native-{algorithm}.csv",
                               *options)
        assert python.count(b"\n") == 20002
        assert compiled == python, f"{name} ({algorithm}): the native results differ"


@pytest.mark.parametrize("name", [f"example{n}-{law}-robust.ssp" for n in (1, 2)
                                  for law in ("atsmc", "cf-atsmc")])
def test_native_safeguards_give_the_pythonfmu_results_bit_for_bit(built: Path, native: Path,
                                                                  tmp_path: Path, name: str) -> None:
    """The robust archives where their safeguards act (a payload and a 0.2 x actuator: the
    torque saturates, anti-windup and projection engage), 5 s under each scheme (Jacobi: the
    torque paired one step late, the outputs predicted, an initial observer error restarted):
    byte-identical CSVs."""
    options = ("--stop-time", "5", "--set", "plant.m_tip=0.05", "--set", "plant.tau_max=0.4",
               "--set", "plant.tau_min=-0.5")
    for algorithm, more in (("gauss-seidel", ()), ("jacobi", ("--set", "controller.x1_hat0_error=1"))):
        python = _run_master(built / "ssp" / name, tmp_path / "python.csv", *options,
                             "--algorithm", algorithm, *more)
        compiled = _run_master(built / "ssp" / "native" / name, tmp_path / "native.csv", *options,
                               "--algorithm", algorithm, *more)
        assert compiled == python, f"{name} ({algorithm}): the native results differ"


def test_native_multirate_run_is_bit_identical(built: Path, native: Path, tmp_path: Path) -> None:
    options = ("--algorithm", "jacobi", "--step", "0.0005", "--component-step", "controller=2",
               "--output-interval", "0.001", "--stop-time", "10")
    name = "example1-cf-atsmc.ssp"
    python = _run_master(built / "ssp" / name, tmp_path / "python.csv", *options)
    assert _run_master(built / "ssp" / "native" / name, tmp_path / "native.csv", *options) == python


def test_native_archives_differ_from_the_pythonfmu_ones_only_in_the_fmus(built: Path,
                                                                        native: Path) -> None:
    for name in ARCHIVES:
        with zipfile.ZipFile(built / "ssp" / name) as python, \
                zipfile.ZipFile(built / "ssp" / "native" / name) as compiled:
            assert python.namelist() == compiled.namelist()
            for member in python.namelist():
                same = python.read(member) == compiled.read(member)
                assert same != member.endswith(".fmu"), f"{name}!/{member}"
                if member.endswith(".fmu"):  # the same variables, start values included
                    assert _variables(python.read(member)) == _variables(compiled.read(member))


def _variables(fmu: bytes) -> list[tuple]:
    import io

    with zipfile.ZipFile(io.BytesIO(fmu)) as archive:
        root = ET.fromstring(archive.read("modelDescription.xml"))
    added = {local.name for local in added_locals()}  # Model Exchange's locals and attributes
    return [(v.attrib, v[0].tag, {k: x for k, x in v[0].attrib.items()
                                  if k not in ("derivative", "nominal")})
            for v in root.iter("ScalarVariable") if v.get("name") not in added]


# -- the model description -------------------------------------------------------------------

@pytest.mark.parametrize("model", MODELS)
def test_model_description_is_the_pythonfmu_one_with_its_own_guid(built: Path, native: Path,
                                                                  model: str) -> None:
    python = read_model_description(str(built / "fmus" / f"{model}.fmu"))
    compiled = read_model_description(str(native / f"{model}.fmu"))
    assert compiled.guid != python.guid
    assert compiled.modelName == python.modelName == model
    assert compiled.description == python.description
    fields = ("name", "valueReference", "causality", "variability", "type", "unit", "start",
              "description", "min", "max", "initial")
    added = compiled.modelVariables[len(python.modelVariables):]  # the ME plant's modal states
    assert [v.name for v in added] == [v.name for v in added_locals()] * (model in MODEL_EXCHANGE_MODELS)
    for ours, theirs in zip(compiled.modelVariables, python.modelVariables):
        for field in fields:
            assert getattr(ours, field) == getattr(theirs, field), f"{model}.{ours.name}.{field}"
    units = {u.name for u in compiled.unitDefinitions}
    python_units = {u.name for u in python.unitDefinitions}
    assert python_units <= units and units - python_units <= {v.unit for v in added} <= units
    cs = compiled.coSimulation
    assert not cs.needsExecutionTool
    assert cs.canGetAndSetFMUstate and cs.canSerializeFMUstate
    assert cs.canHandleVariableCommunicationStepSize


@pytest.mark.parametrize("model", MODELS)
def test_fmpy_validate_is_clean(native: Path, model: str) -> None:
    assert validate_fmu(str(native / f"{model}.fmu")) == []


@pytest.mark.parametrize("model", MODELS)
def test_fmutool_check_is_clean(native: Path, model: str) -> None:
    fmutool = shutil.which("fmutool") or str(Path(sys.executable).parent / "fmutool")
    if not Path(fmutool).exists():
        pytest.skip("fmutool (fmu-manipulation-toolbox) is not installed")
    done = subprocess.run([fmutool, "-input", str(native / f"{model}.fmu"), "-check"],
                          capture_output=True, text=True, timeout=120)
    report = done.stdout + done.stderr
    assert done.returncode == 0, report
    assert "This FMU seems to be compliant with FMI-2.0." in report
    assert "No semantic error against the FMI-2 standard." in report


# -- no Python inside ------------------------------------------------------------------------

@pytest.mark.parametrize("model", MODELS)
def test_binary_holds_no_python_symbol(native: Path, tmp_path: Path, model: str) -> None:
    with zipfile.ZipFile(native / f"{model}.fmu") as archive:
        names = archive.namelist()
        binary = tmp_path / f"{model}.so"
        binary.write_bytes(archive.read(f"binaries/linux64/{model}.so"))
    assert not [n for n in names if n.endswith(".py")]
    symbols = subprocess.run(["nm", "-D", str(binary)], check=True, capture_output=True,
                             text=True).stdout
    assert "fmi2DoStep" in symbols
    assert [line for line in symbols.splitlines() if "Py" in line or "python" in line.lower()] == []
    needed = subprocess.run(["ldd", str(binary)], check=True, capture_output=True, text=True).stdout
    assert "python" not in needed.lower()


@pytest.mark.parametrize("model", MODELS)
def test_shipped_sources_compile_alone(native: Path, tmp_path: Path, model: str) -> None:
    """sources/ and the FMI headers are all a user needs to build the binary elsewhere; the
    sources compile without a warning."""
    from flexcosim.c_toolchain import c_compiler, fmi_headers

    fmu = native / f"{model}.fmu"
    folder = Path(extract(str(fmu), str(tmp_path / "unzipped")))
    md = read_model_description(str(fmu))
    listed = md.buildConfigurations[0].sourceFileSets[0].sourceFiles  # SourceFiles of the XML
    files = [str(folder / "sources" / name) for name in listed]
    binary = tmp_path / f"{model}.so"
    done = subprocess.run([c_compiler(), "-std=c99", "-O2", "-ffp-contract=off", "-shared", "-fPIC",
                           "-Wall", "-Wextra", "-Werror", f"-I{folder / 'sources'}",
                           f"-I{fmi_headers()}", *files, "-o", str(binary), "-lm"],
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    symbols = subprocess.run(["nm", "-D", "--defined-only", str(binary)], check=True,
                             capture_output=True, text=True).stdout
    assert {"fmi2Instantiate", "fmi2DoStep", "fmi2SerializeFMUstate"} <= set(symbols.split())
    assert ("fmi2GetDerivatives" in symbols.split()) == (model in MODEL_EXCHANGE_MODELS)


# -- state, reset, errors --------------------------------------------------------------------

PLANT_OUTPUTS = ["theta", "dtheta", "ddtheta", "tip_deflection", "energy"]


def _plant_step(driven: DrivenFmu, t: float) -> list[float]:
    """Set a torque, read the outputs at t, step 1 ms."""
    driven.set("tau", 2.0 * np.sin(7.0 * t))
    row = driven.get_many(PLANT_OUTPUTS)
    driven.step(t, 1e-3)
    return row


def _plant_run(driven: DrivenFmu, start: float, steps: int) -> list[list[float]]:
    return [_plant_step(driven, start + k * 1e-3) for k in range(steps)]


@pytest.mark.parametrize("integrator", [1, 2])
def test_plant_state_restores_and_deserialises_bit_for_bit(native: Path, integrator: int) -> None:
    driven = DrivenFmu(native / "FlexibleLinkPlant.fmu", start_values={"integrator": integrator})
    _plant_run(driven, 0.0, 100)
    state = driven.fmu.getFMUstate()
    serialised = driven.fmu.serializeFMUstate(state)
    first = _plant_run(driven, 0.1, 200)
    driven.fmu.setFMUstate(state)
    assert _plant_run(driven, 0.1, 200) == first
    restored = driven.fmu.deSerializeFMUstate(serialised)
    driven.fmu.setFMUstate(restored)
    assert _plant_run(driven, 0.1, 200) == first
    driven.fmu.freeFMUstate(state)
    driven.fmu.freeFMUstate(restored)
    driven.close()


def test_plant_equals_the_pythonfmu_plant_with_both_integrators(built: Path, native: Path) -> None:
    for integrator in (1, 2):
        values = {"integrator": integrator, "m_tip": 0.1, "n_modes": 3, "b_hub": 0.01}
        compiled = DrivenFmu(native / "FlexibleLinkPlant.fmu", start_values=values)
        python = DrivenFmu(built / "fmus" / "FlexibleLinkPlant.fmu", start_values=values)
        assert _plant_run(compiled, 0.0, 300) == _plant_run(python, 0.0, 300)
        compiled.close()


CONTROLLER_INPUTS = ["y", "r", "dr", "ddr", "tau_applied"]
CONTROLLER_OUTPUTS = ["u", "e", "s", "x1_hat", "x2_hat", "Omega_hat", "theta_hat"]


def _controller_run(driven: DrivenFmu, steps: int, h: float, start: int = 0) -> list[list[float]]:
    """Synthetic inputs at t = (start + k) h, the outputs read there, a step of h."""
    rows = []
    vr_in = [driven.vr[n] for n in CONTROLLER_INPUTS]
    for k in range(start, start + steps):
        t = k * h
        r = np.sin(t)
        y = 1.0 - t + 0.9 * r + 1e-3 * np.sin(40.0 * t)
        driven.fmu.setReal(vr_in, [y, r, np.cos(t), -r, 2.0 * np.cos(5.0 * t)])
        rows.append(driven.get_many(CONTROLLER_OUTPUTS))
        driven.step(t, h)
    return rows


@pytest.mark.parametrize("law", [1, 2, 3, 4, 5])
def test_controller_equals_the_pythonfmu_controller_for_every_observer(built: Path, native: Path,
                                                                       law: int) -> None:
    """Every observer kind and discretisation, commanded and measured torque: bit for bit."""
    for observer in (1, 2, 3):
        for discretization in (1, 2):
            values = {"law": law, "observer": observer, "obs_discretization": discretization,
                      "use_measured_torque": observer == 2}
            runs = [_controller_run(DrivenFmu(folder / "NesoAtsmcController.fmu",
                                              start_values=values), 200, 2e-3)
                    for folder in (native, built / "fmus")]
            assert runs[0] == runs[1], values


@pytest.mark.parametrize("h", [1e-200, 1e-170, 1e-17])
def test_controller_equals_the_pythonfmu_controller_at_vanishing_steps(built: Path, native: Path,
                                                                       h: float) -> None:
    """Macro steps so small that the sampled observer's pole rounds to 1 (h / delta below
    1e-16) and h * h underflows (below 1.5e-162): the gains' limit 0 on both builds, a finite
    torque (the native build once gave u = nan with fmi2OK there)."""
    for law in (1, 2):
        for observer in (1, 2, 3):
            values = {"law": law, "observer": observer, "obs_discretization": 1}
            runs = [_controller_run(DrivenFmu(folder / "NesoAtsmcController.fmu",
                                              start_values=values), 5, h)
                    for folder in (native, built / "fmus")]
            assert np.isfinite(runs[1]).all(), values
            assert runs[0] == runs[1], values


def _jacobi_controller_run(driven: DrivenFmu, steps: int, h: float) -> list[list[float]]:
    """The exchange of a Jacobi host: the outputs read with the last step's inputs still set,
    then the new inputs, the measured torque the previous command clipped to +-0.3 N.m (a
    saturating actuator, one step late), then a step; the hub starts 1 rad away from y = 0."""
    rows = []
    vr_in = [driven.vr[n] for n in CONTROLLER_INPUTS]
    command = 0.0
    for k in range(steps):
        t = k * h
        r = np.sin(t)
        y = 1.0 - t + 0.9 * r + 1e-3 * np.sin(40.0 * t) if k else 0.0
        outputs = driven.get_many(CONTROLLER_OUTPUTS)
        rows.append(outputs)
        tau = max(-0.3, min(0.3, command))
        driven.fmu.setReal(vr_in, [y, r, np.cos(t), -r, tau])
        command = outputs[0]
        driven.step(t, h)
    return rows


@pytest.mark.parametrize("law", [1, 2])
def test_controller_pairing_and_prediction_equal_the_pythonfmu_ones(built: Path, native: Path,
                                                                    law: int) -> None:
    """The measured-torque safeguards under a Jacobi exchange (pairing one step late, the
    observer's step redone, predicted outputs, anti-windup, a restart after a first y = 0, an
    initial observer error, the prescribed transient and its end): bit for bit."""
    values = {"law": law, "use_measured_torque": True, "anti_windup": True,
              "predict_held_inputs": True, "restart_innovation": 0.25, "x1_hat0_error": 0.1,
              "theta_hat_max": 20.0, "transient_time": 0.2}
    runs = [_jacobi_controller_run(DrivenFmu(folder / "NesoAtsmcController.fmu",
                                             start_values=values), 300, 1e-3)
            for folder in (native, built / "fmus")]
    assert runs[0] == runs[1]
    assert len({row[0] for row in runs[0]}) > 100


@pytest.mark.parametrize("law", [4, 5])
def test_continuous_reading_equals_the_pythonfmu_controller(built: Path, native: Path,
                                                            law: int) -> None:
    """reading = 2 (the continuous law, RK4 within the step): every observer, commanded and
    measured torque, a step of 2 ms (several substeps) and of 0.1 ms: bit for bit."""
    for observer in (1, 2, 3):
        for h in (2e-3, 1e-4):
            values = {"law": law, "observer": observer, "reading": 2,
                      "use_measured_torque": observer == 3}
            runs = [_controller_run(DrivenFmu(folder / "NesoAtsmcController.fmu",
                                              start_values=values), 100, h)
                    for folder in (native, built / "fmus")]
            assert runs[0] == runs[1], values


@pytest.mark.parametrize(("law", "reading"), [(1, 1), (2, 1), (3, 1), (5, 1), (5, 2)])
def test_controller_state_restores_and_deserialises_bit_for_bit(native: Path, law: int,
                                                                reading: int) -> None:
    driven = DrivenFmu(native / "NesoAtsmcController.fmu",
                       start_values={"law": law, "reading": reading})
    _controller_run(driven, 50, 1e-3)
    state = driven.fmu.getFMUstate()
    serialised = driven.fmu.serializeFMUstate(state)
    first = _controller_run(driven, 100, 1e-3, start=50)
    driven.fmu.setFMUstate(driven.fmu.deSerializeFMUstate(serialised))
    assert _controller_run(driven, 100, 1e-3, start=50) == first
    driven.fmu.setFMUstate(state)
    assert _controller_run(driven, 100, 1e-3, start=50) == first
    driven.close()


@pytest.mark.parametrize("shape", [1, 2, 3, 4])
def test_reference_equals_the_pythonfmu_reference(built: Path, native: Path, shape: int) -> None:
    values = {"shape": shape, "amplitude": 0.7, "omega": 2.0, "phase": 0.3, "offset": 0.1,
              "t_start": 0.5, "duration": 0.3, "dwell": 0.45}
    runs = []
    for folder in (native, built / "fmus"):
        driven = DrivenFmu(folder / "ReferenceGenerator.fmu", start_values=values)
        rows = []
        for k in range(2500):
            rows.append(driven.get_many(["r", "dr", "ddr"]))
            driven.step(k * 1e-3, 1e-3)
        runs.append(rows)
    assert runs[0] == runs[1]


def test_reset_starts_again_from_the_start_values(native: Path) -> None:
    driven = DrivenFmu(native / "FlexibleLinkPlant.fmu")
    first = _plant_run(driven, 0.0, 50)
    driven.fmu.reset()
    driven.fmu.setupExperiment(startTime=0.0)
    driven.fmu.enterInitializationMode()
    driven.fmu.exitInitializationMode()
    assert _plant_run(driven, 0.0, 50) == first
    driven.close()


def _error_line(done: subprocess.CompletedProcess) -> str:
    """The FMU's first line in the FMI log (FMPy prints it on stdout as "[ERROR] line")."""
    lines = [line for line in done.stdout.splitlines() if "'instance': " in line]
    assert lines, done.stdout + done.stderr
    return lines[0]


BAD_VALUES = [
    ("FlexibleLinkPlant", "J_hub", -1.0, "parameter"),
    ("FlexibleLinkPlant", "tau_min", 20.0, "parameter"),
    ("FlexibleLinkPlant", "n_modes", 4, "parameter"),
    ("FlexibleLinkPlant", "rtol", float("nan"), "parameter"),
    ("FlexibleLinkPlant", "max_internal_step", 0.0, "parameter"),
    ("FlexibleLinkPlant", "max_internal_step", 0.1, "parameter"),
    ("FlexibleLinkPlant", "zeta", 2.0, "parameter"),
    ("NesoAtsmcController", "use_measured_torque", 2, "parameter"),
    ("FlexibleLinkPlant", "tau", float("inf"), "input"),
    ("NesoAtsmcController", "g0", -2.5e-7, "parameter"),
    ("NesoAtsmcController", "q", 11, "parameter"),
    ("NesoAtsmcController", "st_q", 1, "parameter"),
    ("NesoAtsmcController", "alpha", 1.0, "parameter"),
    ("NesoAtsmcController", "law", 6, "parameter"),
    ("NesoAtsmcController", "reading", 2, "parameter"),   # with law 1: a switching law
    ("NesoAtsmcController", "reading", 3, "parameter"),
    ("NesoAtsmcController", "y", float("nan"), "input"),
    ("ReferenceGenerator", "duration", 0.0, "parameter"),
    ("ReferenceGenerator", "shape", 7, "parameter"),
    ("ReferenceGenerator", "amplitude", 2e300, "parameter"),
    ("SensorModel", "delay_samples", 1001, "parameter"),
    ("SensorModel", "noise_std", -0.1, "parameter"),
    ("SensorModel", "counts_per_revolution", 2.5, "parameter"),
    ("SensorModel", "theta", float("nan"), "input"),
]


@pytest.mark.parametrize(("model", "name", "value", "mode"), BAD_VALUES)
def test_bad_input_gives_the_pythonfmu_message(built: Path, native: Path, model: str, name: str,
                                               value: float, mode: str) -> None:
    python = run_failing_in_subprocess(built / "fmus" / f"{model}.fmu", name, value, mode, True)
    compiled = run_failing_in_subprocess(native / f"{model}.fmu", name, value, mode, True)
    assert compiled.returncode == 0, compiled.stderr
    if "NO ERROR" in python.stdout:  # a value this version of the Python model accepts
        assert "NO ERROR" in compiled.stdout, compiled.stdout + compiled.stderr
        return
    assert "FMI ERROR" in compiled.stdout and "status 3 (error)" in compiled.stdout
    assert _error_line(compiled) == _error_line(python)
    assert "'instance': " not in compiled.stderr  # reported through the logger only


def test_do_step_misuse_is_refused_with_an_error(native: Path) -> None:
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(str(native / "ReferenceGenerator.fmu"))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(native / "ReferenceGenerator.fmu")),
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="instance")
    fmu.instantiate()
    with pytest.raises(FMICallException):
        fmu.doStep(0.0, 1e-3)  # before initialisation
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    for time, step in ((0.0, 0.0), (0.0, -1e-3), (0.0, float("nan")), (0.5, 1e-3),
                       (float("nan"), 1e-3), (1e20, 1.0)):
        with pytest.raises(FMICallException):
            fmu.doStep(time, step)
    fmu.doStep(0.0, 1e-3)
    with pytest.raises(FMICallException):
        fmu.doStep(0.0, 1e-3)  # the FMU is at t = 1 ms now
    fmu.terminate()
    fmu.freeInstance()


def test_variable_misuse_is_refused_and_the_instance_goes_on(native: Path) -> None:
    from fmpy.fmi1 import FMICallException

    driven = DrivenFmu(native / "FlexibleLinkPlant.fmu")
    misuse = [lambda: driven.fmu.setReal([driven.vr["theta"]], [1.0]),   # an output
              lambda: driven.fmu.getReal([999]),                         # no such variable
              lambda: driven.fmu.getInteger([driven.vr["J_hub"]]),       # a Real
              lambda: driven.fmu.setReal([driven.vr["J_hub"]], [0.2])]   # fixed, after init
    for call in misuse:
        with pytest.raises(FMICallException):
            call()
    assert driven.get("J_hub") == 0.1
    assert _plant_run(driven, 0.0, 10) == _plant_run(DrivenFmu(native / "FlexibleLinkPlant.fmu"), 0.0, 10)
    driven.close()


def test_two_instances_in_one_process_stay_independent(native: Path) -> None:
    fmu = native / "FlexibleLinkPlant.fmu"
    alone = [_plant_run(DrivenFmu(fmu, start_values={"m_tip": m}), 0.0, 100) for m in (0.0, 0.2)]
    both = [DrivenFmu(fmu, f"plant{m}", start_values={"m_tip": m}) for m in (0.0, 0.2)]
    rows: list[list] = [[], []]
    for k in range(100):
        for i, driven in enumerate(both):
            rows[i].append(_plant_step(driven, 0.0 + k * 1e-3))
    assert rows == alone


# -- hosts without Python --------------------------------------------------------------------

C_HOST = r"""
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include "fmi2Functions.h"

static void logger(fmi2ComponentEnvironment e, fmi2String name, fmi2Status s, fmi2String c,
                   fmi2String message, ...) {
    va_list args;
    va_start(args, message);
    vfprintf(stderr, message, args);
    va_end(args);
    fputc('\n', stderr);
}

#define LOAD(f) f##TYPE *f = (f##TYPE *)dlsym(library, #f); if (!f) return 2;

int main(int argc, char **argv) {
    void *library = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!library) { fprintf(stderr, "%s\n", dlerror()); return 1; }
    LOAD(fmi2Instantiate) LOAD(fmi2SetupExperiment) LOAD(fmi2EnterInitializationMode)
    LOAD(fmi2ExitInitializationMode) LOAD(fmi2SetReal) LOAD(fmi2GetReal) LOAD(fmi2DoStep)
    LOAD(fmi2Terminate) LOAD(fmi2FreeInstance)
    fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
    fmi2Component c = fmi2Instantiate("instance", fmi2CoSimulation, argv[2], argv[3], &callbacks,
                                      fmi2False, fmi2False);
    if (!c) return 3;
    fmi2ValueReference tau = atoi(argv[4]), theta = atoi(argv[5]);
    if (fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0) != fmi2OK) return 4;
    if (fmi2EnterInitializationMode(c) != fmi2OK || fmi2ExitInitializationMode(c) != fmi2OK) return 5;
    for (int k = 0; k < 1000; k++) {
        fmi2Real t = k * 1e-3, u = 0.5, y;
        if (fmi2SetReal(c, &tau, 1, &u) != fmi2OK || fmi2GetReal(c, &theta, 1, &y) != fmi2OK) return 6;
        printf("%.17g\n", y);
        if (fmi2DoStep(c, t, 1e-3, fmi2True) != fmi2OK) return 7;
    }
    fmi2Terminate(c);
    fmi2FreeInstance(c);
    return 0;
}
"""


def test_a_c_host_runs_the_native_plant_like_fmpy_runs_the_pythonfmu_one(
        built: Path, native: Path, tmp_path: Path) -> None:
    from flexcosim.c_toolchain import c_compiler, fmi_headers

    source = tmp_path / "host.c"
    source.write_text(C_HOST)
    host = tmp_path / "host"
    subprocess.run([c_compiler(), "-std=c99", "-D_POSIX_C_SOURCE=200809L", f"-I{fmi_headers()}",
                    str(source), "-o", str(host), "-ldl"], check=True, capture_output=True)
    fmu = native / "FlexibleLinkPlant.fmu"
    md = read_model_description(str(fmu))
    folder = Path(extract(str(fmu)))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    done = subprocess.run([str(host), str(folder / "binaries/linux64/FlexibleLinkPlant.so"), md.guid,
                           (folder / "resources").as_uri(), str(vr["tau"]), str(vr["theta"])],
                          capture_output=True, text=True, timeout=60, env={"PATH": "/usr/bin:/bin"})
    assert done.returncode == 0, done.stderr
    theta = [float(line) for line in done.stdout.split()]
    python = DrivenFmu(built / "fmus" / "FlexibleLinkPlant.fmu")
    expected = []
    for k in range(1000):
        python.set("tau", 0.5)
        expected.append(python.get("theta"))
        python.step(k * 1e-3, 1e-3)
    assert theta == expected


def test_libcosim_gives_the_same_results_with_native_and_pythonfmu_fmus(built: Path,
                                                                        native: Path) -> None:
    pytest.importorskip("libcosimpy")  # in the test extra; not in fmu-tests (other interpreters)
    variables = ["plant.theta", "controller.u", "controller.Omega_hat"]
    name = "example1-atsmc.ssp"
    python = tools.run_libcosim(built / "ssp" / name, 2.0, variables)
    compiled = tools.run_libcosim(built / "ssp" / "native" / name, 2.0, variables)
    for variable in variables:
        assert np.array_equal(compiled[variable][1:], python[variable][1:]), variable


def _ecos_csv(archive: Path, folder: Path, preload: bool) -> str:
    import os

    program = tools.ecos_program()
    if program is None:
        pytest.skip("the ecos program (ecospy's Scripts/ecos) is not installed")
    folder.mkdir(parents=True, exist_ok=True)
    executable = tools.executable_copy(program, folder / "bin")
    config = tools.write_ecos_csv_config(folder / "csv-config.xml", ["plant.theta", "plant.tau"])
    env = {k: v for k, v in os.environ.items() if k != "LD_PRELOAD"}
    if preload:
        env["LD_PRELOAD"] = tools.libpython()
    done = subprocess.run([str(executable), "simulate", "--path", str(archive), "--stopTime",
                           repr(1.0 + tools.STEP / 2), "--stepSize", repr(tools.STEP),
                           "--parameterSet", tools.PARAMETER_SET, "--csvConfig", str(config),
                           "-l", "warn"], cwd=folder, env=env, capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, f"ecos exit status {done.returncode}: {done.stderr[-2000:]}"
    return (folder / f"{archive.stem}.csv").read_text()


def test_ecos_runs_the_native_archive_without_ld_preload(built: Path, native: Path,
                                                         tmp_path: Path) -> None:
    name = "example1-cf-atsmc.ssp"
    compiled = _ecos_csv(built / "ssp" / "native" / name, tmp_path / "native", preload=False)
    python = _ecos_csv(built / "ssp" / name, tmp_path / "python", preload=True)
    assert compiled.count("\n") >= 1001
    assert compiled == python


def test_without_a_c_compiler_the_build_says_so_in_one_line(tmp_path: Path, capsys,
                                                            monkeypatch: pytest.MonkeyPatch) -> None:
    from flexcosim.packaging.native import build_native

    monkeypatch.setenv("CC", str(tmp_path / "no-such-cc"))
    assert build_native(tmp_path) == []
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 1 and "no C compiler" in lines[0] and "no-such-cc" in lines[0]
    assert not (tmp_path / "fmus" / "native").exists()


# -- studies and sweeps on the native archives ----------------------------------------------

def _results_without_timing(out: Path, table_name: str = "results.csv") -> list[list[str]]:
    """The table of a study, sweep or map without the columns that differ by nature: the run's
    wall time and its key (a hash of the archive's content)."""
    import csv

    with open(out / table_name, newline="") as table:
        rows = list(csv.reader(table))
    dropped = {rows[0].index(name) for name in ("wall_time", "key") if name in rows[0]}
    return [[cell for i, cell in enumerate(row) if i not in dropped] for row in rows]


@pytest.mark.parametrize("command", [
    ["study", "--steps", "2e-3", "4e-3", "--algorithms", "jacobi", "gauss-seidel"],
    ["sweep", "--vary", "plant.m_tip=0:0.2", "--samples", "2", "--algorithm", "jacobi"],
])
def test_study_and_sweep_with_native_give_the_pythonfmu_results(built: Path, native: Path,
                                                                tmp_path: Path, command: list[str]) -> None:
    archive = built / "ssp" / "example1-atsmc.ssp"
    for option, out in (([], tmp_path / "python"), (["--native"], tmp_path / "native")):
        subprocess.run([sys.executable, "-m", "flexcosim", command[0], str(archive), *command[1:],
                        "--stop-time", "2", "--workers", "1", "--no-plots", "--out", str(out), *option],
                       check=True, capture_output=True, text=True, cwd=REPO_ROOT)
    python, compiled = (_results_without_timing(tmp_path / kind) for kind in ("python", "native"))
    assert len(python) == len(compiled) > 2
    assert compiled == python


def test_robustness_map_with_native_gives_the_pythonfmu_map(built: Path, native: Path,
                                                            tmp_path: Path) -> None:
    archive = built / "ssp" / "example1-atsmc.ssp"
    for option, out in (([], tmp_path / "python"), (["--native"], tmp_path / "native")):
        subprocess.run([sys.executable, "-m", "flexcosim", "robustness", str(archive),
                        "--axis", "plant.m_tip=0:0.05:2", "--resolution", "0.5", "--stop-time", "2",
                        "--workers", "1", "--no-plots", "--out", str(out), *option],
                       check=True, capture_output=True, text=True, cwd=REPO_ROOT)
    for table in ("robustness.csv", "boundaries.csv"):
        python, compiled = (_results_without_timing(tmp_path / kind, table)
                            for kind in ("python", "native"))
        assert len(python) == len(compiled) >= 2
        assert compiled == python, table


def test_native_without_a_twin_is_one_line_naming_the_missing_archive(built: Path, tmp_path: Path) -> None:
    lonely = tmp_path / "example1-atsmc.ssp"
    shutil.copy(built / "ssp" / "example1-atsmc.ssp", lonely)
    done = subprocess.run([sys.executable, "-m", "flexcosim", "study", str(lonely), "--steps", "1e-3",
                           "--native", "--out", str(tmp_path / "out")],
                          capture_output=True, text=True, cwd=REPO_ROOT)
    assert done.returncode == 1
    assert done.stderr.count("\n") == 1
    assert "--native" in done.stderr and str(tmp_path / "native" / "example1-atsmc.ssp") in done.stderr
    assert not (tmp_path / "out").exists()


def test_paper_example_with_native_gives_the_pythonfmu_data(built: Path, native: Path) -> None:
    from flexcosim.paper.examples import run_example

    python, compiled = (run_example(1, built, laws=(1, 4), stop_time=2.0, native=flag)
                        for flag in (False, True))
    for p, c in zip(python.runs, compiled.runs):
        assert c.error is None and len(c.data) == 2001
        assert c.data.tobytes() == p.data.tobytes()


# -- the C rules and tables generated from the Python declarations ---------------------------

def _rule_points(parameters: dict, rule, count: int, seed: int) -> list[dict[str, float]]:
    """``count`` points of the rule's parameters, each value valid on its own (the rules are
    only asked of those): the default scaled by factors around 1, a few fixed values, the
    ends of the range and numbers near overflow, or every allowed integer, so that the points
    straddle every rule's boundary."""
    rng = np.random.default_rng(seed)
    candidates = {}
    for name in rule.names:
        p = parameters[name]
        if p.integral:
            low = max(p.minimum, -3.0)
            values = [float(v) for v in range(int(low), int(min(p.maximum, 9.0)) + 1)]
        else:
            values = [p.default * f for f in (-2.0, -1.0, 0.0, 0.3, 0.5, 1.0, 1.5, 2.0, 5.0, 1e3)]
            values += [1e-4, 0.02, 0.5, 1.0, 3.0, 1e299, -1e301, p.minimum, p.maximum]
        candidates[name] = [v for v in values if p.problem(v) is None]
    return [{name: float(rng.choice(candidates[name])) for name in rule.names}
            for _ in range(count)]


@pytest.mark.parametrize("model", MODELS)
def test_c_cross_rules_are_the_python_ones(built: Path, native: Path, tmp_path: Path,
                                           model: str) -> None:
    """Every cross-parameter rule, compiled from the header the build generates, gives the
    Python declaration's verdict at 300 points per rule straddling its boundary: a rule
    written in one build only, or translated wrongly, fails here."""
    from flexcosim.models import cross_rules, parameter_declarations
    from flexcosim.packaging.native import (
        MODEL_FILES,
        _description,
        c_compiler,
        config_header,
        native_model_description,
    )

    xml, guid = native_model_description(_description(built / "fmus" / f"{model}.fmu")[0],
                                         MODEL_FILES[model])
    (tmp_path / "model_config.h").write_text(config_header(xml, guid))
    parameters = {p.name: p for p in parameter_declarations(model)[0]}
    rules = cross_rules(model)
    if not rules:
        pytest.skip(f"{model} declares no cross-parameter rule")
    cases = [(rule, point) for seed, rule in enumerate(rules)
             for point in _rule_points(parameters, rule, 300, seed)]
    rows = [f"    {{{', '.join(f'[VR_{n}] = {v.hex()}' for n, v in point.items())}}}"
            for _, point in cases]
    firsts = ", ".join(f"VR_{rule.names[0]}" for rule, _ in cases)
    (tmp_path / "rules.c").write_text(
        '#include <stdio.h>\n#include "model_config.h"\n'
        f"static const double POINTS[][N_VARIABLES] = {{\n{', '.join(rows)}}};\n"
        f"static const int FIRST[] = {{{firsts}}};\n"
        "int main(void) {\n    for (size_t i = 0; i < sizeof FIRST / sizeof FIRST[0]; i++)\n"
        '        printf("%d\\n", generated_cross_rule_holds(FIRST[i], POINTS[i]));\n'
        "    return 0;\n}\n")
    binary = tmp_path / "rules"
    subprocess.run([c_compiler(), "-std=c99", "-O2", "-ffp-contract=off", "-Wall", "-Werror",
                    f"-I{tmp_path}", str(tmp_path / "rules.c"), "-o", str(binary), "-lm"],
                   check=True, capture_output=True, text=True)
    answers = subprocess.run([str(binary)], check=True, capture_output=True,
                             text=True).stdout.split()
    expected = [str(int(rule.check(*point.values()))) for rule, point in cases]
    assert answers == expected
    for rule in rules:  # the points reach both sides of every rule
        verdicts = {e for (r, _), e in zip(cases, expected) if r is rule}
        assert verdicts == {"0", "1"}, rule.expression


def test_the_law_tables_follow_the_python_registry(built: Path, native: Path,
                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    """N_LAWS and the law functions come from neso_control_laws.LAWS, as the ``law``
    parameter's range does; a law added in Python without its C functions stops the native
    build at compile time instead of indexing past the C tables."""
    from types import SimpleNamespace

    from flexcosim.packaging import native as native_build
    from flexcosim.packaging.fmus import BuildError

    laws = native_build.source_module("controller", "neso_control_laws").LAWS
    law = {p.name: p for p in native_build.parameter_declarations("NesoAtsmcController")[0]}["law"]
    tables = native_build.law_tables("NesoAtsmcController")
    assert tables[0] == f"#define N_LAWS {len(laws)}" and law.maximum == len(laws)
    real = native_build.source_module
    sixth = SimpleNamespace(number=len(laws) + 1)
    monkeypatch.setattr(native_build, "source_module", lambda folder, name: SimpleNamespace(
        LAWS=(*laws, sixth)) if name == "neso_control_laws" else real(folder, name))
    assert native_build.law_tables("NesoAtsmcController")[0] == f"#define N_LAWS {len(laws) + 1}"
    description = native_build._description(built / "fmus" / "NesoAtsmcController.fmu")
    with pytest.raises(BuildError, match=f"law{len(laws) + 1}"):
        native_build.native_fmu.__wrapped__(native_build.c_compiler(), "NesoAtsmcController",
                                            *description)
