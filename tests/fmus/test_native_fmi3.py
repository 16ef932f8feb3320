"""The FMI 3.0 builds of the native FMUs: the FMI 2.0 FMUs' results, through FMI 3.0.

References: (1) the native FMI 2.0 FMUs, built from the same model files and the same shared
glue: every FMI 3.0 archive must give our master the CSV of the FMI 2.0
archive byte for byte, both schemes; (2) the FMI 3.0 description must declare the FMI 2.0
one's variables (the one parameter declaration's) and nothing else but FMI 3.0's ``time``;
(3) FMPy's own validation. The Model Exchange plant's CVODE agreement is in
test_native_model_exchange.py, run on both versions (docs/hosting.md, "FMI 3.0").
"""

from __future__ import annotations

import ctypes
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi3 import FMU3Slave
from fmpy.validation import validate_fmu

from flexcosim import api
from flexcosim.packaging.fmus import sensed_archive_names

MODELS = ("FlexibleLinkPlant", "NesoAtsmcController", "ReferenceGenerator", "SensorModel")


@pytest.fixture(scope="module")
def fmi3_build(built: Path) -> Path:
    """The FMI 3.0 native FMUs' folder, or a skip if this machine has no C compiler."""
    folder = built / "fmus" / "native" / "fmi3"
    if not folder.is_dir():
        pytest.skip("no native FMUs: the build found no C compiler")
    return folder


def test_fmi3_fmus_validate_and_declare_the_fmi2_variables(built: Path, fmi3_build: Path) -> None:
    for model in MODELS:
        path = fmi3_build / f"{model}.fmu"
        assert validate_fmu(str(path)) == [], model
        md3 = read_model_description(str(path))
        md2 = read_model_description(str(built / "fmus" / "native" / f"{model}.fmu"))
        assert md3.fmiVersion == "3.0" and md3.coSimulation is not None
        assert (md3.modelExchange is not None) == (md2.modelExchange is not None), model
        fmi2 = {v.name: (v.valueReference, v.causality, v.variability, v.start, v.unit)
                for v in md2.modelVariables}
        fmi3 = {v.name: (v.valueReference, v.causality, v.variability, v.start, v.unit)
                for v in md3.modelVariables if v.name != "time"}
        assert fmi3 == fmi2, model
        time = next(v for v in md3.modelVariables if v.name == "time")
        assert (time.causality, time.valueReference) == ("independent", len(fmi2))
        types = {v.name: v.type for v in md3.modelVariables}
        assert types["theta" if model == "FlexibleLinkPlant" else "time"] == "Float64"
        if model == "ReferenceGenerator":
            assert types["shape"] == "Enumeration"  # the reference's shape is declared one


def test_fmi3_sources_compile_alone(fmi3_build: Path, tmp_path: Path) -> None:
    """Every .c file of the plant's sources/ and FMPy's FMI 3.0 headers build its binary
    without a warning (glue_common.c alone is empty), exporting the FMI 3.0 functions."""
    from flexcosim.c_toolchain import c_compiler, fmi_headers

    folder = Path(extract(str(fmi3_build / "FlexibleLinkPlant.fmu"), str(tmp_path / "unzipped")))
    binary = tmp_path / "plant.so"
    done = subprocess.run([c_compiler(), "-std=c99", "-O2", "-ffp-contract=off", "-shared", "-fPIC",
                           "-Wall", "-Wextra", "-Werror", f"-I{folder / 'sources'}",
                           f"-I{fmi_headers()}", *map(str, (folder / "sources").glob("*.c")),
                           "-o", str(binary), "-lm"], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    symbols = set(subprocess.run(["nm", "-D", "--defined-only", str(binary)], check=True,
                                 capture_output=True, text=True).stdout.split())
    assert {"fmi3InstantiateCoSimulation", "fmi3DoStep", "fmi3SerializeFMUState",
            "fmi3GetContinuousStateDerivatives", "fmi3Reset"} <= symbols


ARCHIVES = tuple(f"example{n}-{law}{variant}.ssp" for n in (1, 2)
                 for law in ("atsmc", "cf-atsmc", "astsmc", "ladrc", "pid")
                 for variant in ("", "-robust") if variant == "" or law in ("atsmc", "cf-atsmc"))
#: Of the archives with the sensor, the rig's law 2 runs through both versions too.
SENSED = ("rig-cf-atsmc.ssp",)


def _run(archive: Path, csv: Path, algorithm: str, **options) -> bytes:
    api.run(archive, output=str(csv), algorithm=algorithm, stop_time=2.0, **options)
    return csv.read_bytes()


def test_every_fmi3_archive_gives_the_fmi2_results_bit_for_bit(built: Path, fmi3_build: Path,
                                                               tmp_path: Path) -> None:
    """2 s of every archive without the sensor and of one rig archive (the transient,
    saturation included), Gauss-Seidel and Jacobi; the FMI 2.0 runs go through the compiled
    core, the FMI 3.0 ones through the Python loop."""
    native = built / "ssp" / "native"
    assert sorted(p.name for p in (native / "fmi3").glob("*.ssp")) == sorted(
        ARCHIVES + tuple(sensed_archive_names()))
    for name in ARCHIVES + SENSED:
        for algorithm in ("gauss-seidel", "jacobi"):
            fmi2 = _run(native / name, tmp_path / "fmi2.csv", algorithm)
            fmi3 = _run(native / "fmi3" / name, tmp_path / "fmi3.csv", algorithm)
            assert fmi2.count(b"\n") == 2002
            assert fmi3 == fmi2, f"{name} ({algorithm}): the FMI 3.0 results differ"


def test_adaptive_rollback_through_fmi3_states_gives_the_fmi2_run(built: Path, fmi3_build: Path,
                                                                  tmp_path: Path) -> None:
    """Step doubling rolls every FMU back through fmi3Get/SetFMUState: the same steps."""
    native = built / "ssp" / "native"
    runs = [api.run(folder / "example1-ladrc.ssp", output=str(tmp_path / f"{k}.csv"),
                    stop_time=0.2, adaptive=True) for k, folder in enumerate((native, native / "fmi3"))]
    assert "rollbacks" in runs[0].summary
    assert (tmp_path / "1.csv").read_bytes() == (tmp_path / "0.csv").read_bytes()


def test_the_compiled_core_refuses_fmi3_fmus_in_one_line(built: Path, fmi3_build: Path,
                                                         tmp_path: Path) -> None:
    archive = built / "ssp" / "native" / "fmi3" / "example1-atsmc.ssp"
    with pytest.raises(api.FlexcosimError, match=r"FMI 2\.0 FMUs only") as refused:
        api.run(archive, output=str(tmp_path / "x.csv"), core="compiled", stop_time=0.01)
    assert "\n" not in str(refused.value) and "core 'auto' or 'python'" in str(refused.value)


class Fmi3Plant:
    """The FMI 3.0 plant driven through FMPy's FMU3Slave, its log kept."""

    def __init__(self, fmu: Path) -> None:
        self.md = read_model_description(str(fmu))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.log: list[str] = []
        self.slave = FMU3Slave(guid=self.md.guid, unzipDirectory=extract(str(fmu)),
                               modelIdentifier=self.md.coSimulation.modelIdentifier)
        self.slave.instantiate(loggingOn=True, logMessage=self._keep)

    def _keep(self, environment, status, category, message) -> None:
        self.log.append(message.decode())

    def start(self) -> None:
        self.slave.enterInitializationMode(startTime=0.0)
        self.slave.setFloat64([self.vr["tau"]], [12.0])
        self.slave.exitInitializationMode()

    def step(self, t: float, h: float) -> None:
        assert self.slave.doStep(t, h) == (False, False, False, t + h)

    def outputs(self) -> list[float]:
        return self.slave.getFloat64([self.vr[n] for n in ("theta", "dtheta", "tip_deflection")])


def test_fmi3_state_serialisation_and_reset_continue_bit_for_bit(fmi3_build: Path) -> None:
    plant = Fmi3Plant(fmi3_build / "FlexibleLinkPlant.fmu")
    plant.start()
    for k in range(5):
        plant.step(k * 1e-3, 1e-3)
    state = plant.slave.getFMUState()
    serialised = plant.slave.serializeFMUState(state)
    expected = []
    for k in range(5, 10):
        plant.step(k * 1e-3, 1e-3)
        expected.append(plant.outputs())
    for restore in (lambda: plant.slave.setFMUState(state),
                    lambda: plant.slave.setFMUState(plant.slave.deserializeFMUState(serialised))):
        restore()
        again = []
        for k in range(5, 10):
            plant.step(k * 1e-3, 1e-3)
            again.append(plant.outputs())
        assert again == expected
    plant.slave.freeFMUState(state)
    plant.slave.reset()
    plant.start()
    plant.step(0.0, 1e-3)
    first = plant.outputs()
    plant.slave.reset()
    plant.start()
    plant.step(0.0, 1e-3)
    assert plant.outputs() == first and first[1] > 0.0  # reset starts again, and it moved
    assert plant.slave.getFloat64([plant.vr["time"]]) == [1e-3]
    plant.slave.terminate()
    plant.slave.freeInstance()


def _refused(plant: Fmi3Plant, call, *args) -> str:
    """Call the FMI function ``call`` with ``args``: fmi3Error and one new log line, returned."""
    before = len(plant.log)
    assert plant.slave._functions[call](plant.slave.component, *args) == FMI3_ERROR
    assert len(plant.log) == before + 1
    return plant.log[-1]


FMI3_ERROR = 3


def test_fmi3_misuse_is_refused_with_a_line_and_the_instance_goes_on(fmi3_build: Path) -> None:
    plant = Fmi3Plant(fmi3_build / "FlexibleLinkPlant.fmu")
    answers = [ctypes.byref(ctypes.c_bool()) for _ in range(3)] + [ctypes.byref(ctypes.c_double())]
    assert "before initialisation" in _refused(plant, "fmi3DoStep", 0.0, 1e-3, True, *answers)
    plant.start()
    theta = (ctypes.c_uint32 * 1)(plant.vr["theta"])
    assert "every variable is a scalar" in _refused(plant, "fmi3GetFloat64", theta, 1,
                                                    (ctypes.c_double * 2)(), 2)
    assert "not of type Int32" in _refused(plant, "fmi3GetInt32", theta, 1, (ctypes.c_int32 * 1)(), 1)
    assert "co-simulation instance" in _refused(plant, "fmi3GetContinuousStateDerivatives",
                                                (ctypes.c_double * 8)(), 8)
    m_tip = (ctypes.c_uint32 * 1)(plant.vr["m_tip"])
    assert "is fixed" in _refused(plant, "fmi3SetFloat64", m_tip, 1, (ctypes.c_double * 1)(1.0), 1)
    assert "current time" in _refused(plant, "fmi3DoStep", 1.0, 1e-3, True, *answers)
    state = plant.slave.getFMUState()
    plant.slave.freeFMUState(state)  # FMPy passes its address: freed, and set to NULL
    assert state.value is None
    tag = ctypes.c_uint32(0x464C4358)  # what a host that passes the state itself would give
    assert "address of the host's state variable" in _refused(plant, "fmi3FreeFMUState",
                                                              ctypes.cast(ctypes.pointer(tag),
                                                                          ctypes.POINTER(ctypes.c_void_p)))
    assert "hasEventMode is false" in _refused(plant, "fmi3EnterStepMode")
    assert all(line.startswith("FlexibleLinkPlant '") for line in plant.log)
    plant.step(0.0, 1e-3)  # the instance goes on
    assert np.isfinite(plant.outputs()).all()
    wrong = FMU3Slave(guid="{not-this-one}", unzipDirectory=plant.slave.unzipDirectory,
                      modelIdentifier="FlexibleLinkPlant")
    with pytest.raises(Exception, match="nstantiate"):
        wrong.instantiate()
    plant.slave.terminate()
    plant.slave.freeInstance()


@pytest.mark.host("fmusim")
def test_fmusim_runs_the_fmi3_plant_me_and_cs(fmi3_build: Path, tmp_path: Path) -> None:
    """The Reference-FMUs' fmusim (FLEXCOSIM_FMUSIM names it): ME with its CVODE against CS
    with the adaptive Dormand-Prince at rtol 1e-11, a constant saturated torque over 1 s. The
    tolerance: CVODE at rtol 1e-10 gives a relative error of order 1e-9 (measured 5e-10 to
    1e-9); 1e-7 leaves two decades."""
    program = os.environ.get("FLEXCOSIM_FMUSIM")
    if not program:
        pytest.skip("FLEXCOSIM_FMUSIM does not name an fmusim program")
    plant = str(fmi3_build / "FlexibleLinkPlant.fmu")
    common = ["--stop-time", "1", "--output-interval", "0.01", "--start-value", "tau", "12"]
    runs = {"me": ["--interface-type", "me", "--solver", "cvode", "--tolerance", "1e-10"],
            "cs": ["--interface-type", "cs", "--start-value", "integrator", "2",
                   "--start-value", "rtol", "1e-11", "--start-value", "atol", "1e-13"]}
    data = {}
    for mode, options in runs.items():
        out = tmp_path / f"{mode}.csv"
        subprocess.run([program, *options, *common, "--output-file", str(out), plant],
                       check=True, capture_output=True, timeout=120)
        data[mode] = np.genfromtxt(out, delimiter=",", names=True)
    for name in ("theta", "dtheta", "tip_deflection"):
        cs = data["cs"][name]
        assert np.abs(data["me"][name] - cs).max() <= 1e-7 * np.abs(cs).max(), name
