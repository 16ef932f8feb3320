"""What every flexcosim FMU must do, checked on each built FMU through FMPy.

`fmpy validate` and `fmutool -check` clean; a unit (or the unit in the description) and a
description on every variable; min/max, types, license, documentation/index.html and
model.png as declared; whole-state get/set and serialisation, bit exact; fmi2Reset; non-finite
inputs fail the step with a message naming the FMU, the variable and the time; a bad
parameter fails initialisation naming it and its range; misuse (a fixed parameter set after
initialisation, a doStep at another communication point or too small to advance time) is an
FMI error with a message; module names shipped in the FMUs unique across all FMUs.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu
from fmu_driver import (
    DrivenFmu,
    run_failing_in_subprocess,
    run_misuse_in_subprocess,
)
from paths import HELPERS

STEP = 1e-3

#: FMU -> (inputs driven by test signals, outputs to compare, bad parameter cases
#: (name, value, words the message must contain)).
#: FMU -> (a Real parameter, its default; an Integer or Enumeration parameter, its default).
FIXED_PARAMETERS = {
    "FlexibleLinkPlant": (("L", 1.0), ("n_modes", 2)),
    "NesoAtsmcController": (("kp", 15.0), ("law", 1)),
    "ReferenceGenerator": (("omega", 1.0), ("shape", 1)),
    "SensorModel": (("noise_std", 0.0), ("delay_samples", 0)),
}

FMUS = {
    "FlexibleLinkPlant": (
        ["tau", "tau_ext"], ["theta", "dtheta", "tip_deflection", "Omega", "energy"],
        [("n_modes", 5, "n_modes must be an integer in 1..3"), ("EI", -1.0, "EI must be > 0"),
         ("zeta", 1e6, "zeta must be in [0, 1]"),  # theta ~ 1e31 after two steps otherwise
         ("max_internal_step", 0.1, "RK4 (integrator 1) needs max_internal_step")],
    ),
    "NesoAtsmcController": (
        ["y", "r", "dr", "ddr", "tau_applied"],
        ["u", "e", "s", "x1_hat", "x2_hat", "Omega_hat", "theta_hat"],
        [("q", 2, "q and p must be positive odd integers with q < p"),
         ("p", 4, "q and p must be positive odd integers with q < p"),
         ("q", 11, "q and p must be positive odd integers with q < p"),
         ("alpha", 1.5, "alpha must be in (0, 1)"), ("delta", 0.0, "delta must be in [1e-05, 1000]"),
         ("law", 6, "law must be one of 1 (atsmc), 2 (cf-atsmc), 3 (astsmc), 4 (ladrc), 5 (pid)"),
         ("K", -1.0, "K must be > 0"),
         ("g0", float("inf"), "not finite")],
    ),
    "ReferenceGenerator": (
        [], ["r", "dr", "ddr"],
        [("shape", 9, "shape must be one of 1 (sine), 2 (move), 3 (constant)"), ("duration", 0.0, "duration"),
         ("omega", float("nan"), "not finite"),
         ("omega", 1e300, "omega must be in [-1000, 1000]"),  # ddr = inf otherwise
         ("amplitude", 1e305, "a sine (shape 1) needs |amplitude| max(1, omega^2) <= 1e300")],
    ),
    "SensorModel": (
        ["theta", "u"], ["y_measured", "tau_commanded"],
        [("delay_samples", 1001, "delay_samples must be an integer in 0..1000"),
         ("counts_per_revolution", -1, "counts_per_revolution must be an integer in 0..2147483647"),
         ("noise_std", -1e-3, "noise_std must be >= 0"), ("torque_time_constant", -1.0, ">= 0"),
         ("bias", float("inf"), "not finite")],
    ),
}


def fmu_path(built: Path, name: str) -> Path:
    return built / "fmus" / f"{name}.fmu"


def signal(k: int, i: int) -> float:
    """A deterministic, non-trivial test input: input i at step k."""
    return 0.3 * math.sin(0.01 * k * (i + 1)) + 0.1 * math.cos(0.037 * k)


@pytest.mark.parametrize("name", sorted(FMUS))
def test_validate_units_and_descriptions(built: Path, name: str) -> None:
    path = fmu_path(built, name)
    assert validate_fmu(str(path)) == []
    result = subprocess.run([sys.executable, "-m", "fmpy", "validate", str(path)],
                            capture_output=True, text=True)
    assert result.returncode == 0 and "No problems found" in result.stdout
    md = read_model_description(str(path))
    units = {u.name for u in md.unitDefinitions}
    for variable in md.modelVariables:
        assert variable.description, variable.name
        if variable.type == "Real":  # a unit FMI can express, or the unit in the description
            assert variable.unit in units or "[unit: " in variable.description, variable.name
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
    assert md.defaultExperiment is not None and md.defaultExperiment.stopTime == "20.0"


def test_model_description_declares_ranges_types_and_license(built: Path) -> None:
    """min/max from the parameter declarations (an open end is the nearest double inside),
    selectors as Integers with their range, flags as Booleans, license and copyright."""
    for name in FMUS:
        md = read_model_description(str(fmu_path(built, name)))
        assert md.license == "MIT" and "flexcosim" in md.copyright
    controller = {v.name: v for v in read_model_description(
        str(fmu_path(built, "NesoAtsmcController"))).modelVariables}
    assert controller["use_measured_torque"].type == "Boolean"
    assert (controller["law"].type, controller["law"].min, controller["law"].max) == ("Integer", "1", "5")
    assert "5 = PID" in controller["law"].description
    assert 0.0 < float(controller["alpha"].min) < 1e-300
    assert float(controller["alpha"].max) == math.nextafter(1.0, 0.0)
    assert (controller["delta"].min, controller["delta"].max) == ("1e-05", "1000.0")
    assert controller["kp"].max is None
    plant = {v.name: v for v in read_model_description(
        str(fmu_path(built, "FlexibleLinkPlant"))).modelVariables}
    assert (plant["zeta"].min, plant["zeta"].max) == ("0.0", "1.0")
    assert (plant["n_modes"].min, plant["n_modes"].max) == ("1", "3")


@pytest.mark.parametrize("name", sorted(FMUS))
def test_fmu_carries_its_documentation_and_icon(built: Path, name: str) -> None:
    """documentation/index.html lists every variable with its range; model.png is a PNG."""
    with zipfile.ZipFile(fmu_path(built, name)) as archive:
        page = archive.read("documentation/index.html").decode("utf-8")
        icon = archive.read("model.png")
    assert icon.startswith(b"\x89PNG")
    for variable in read_model_description(str(fmu_path(built, name))).modelVariables:
        assert f"<td>{variable.name}</td>" in page, variable.name
    assert "How to host it" in page and "must be" in page


@pytest.mark.parametrize("name", sorted(FMUS))
def test_fmu_manipulation_toolbox_finds_no_error(built: Path, name: str) -> None:
    """``fmutool -input X.fmu -check``: the schema and semantic checks of the FMU
    Manipulation Toolbox (another reader of modelDescription.xml than FMPy)."""
    import shutil

    fmutool = shutil.which("fmutool") or str(Path(sys.executable).parent / "fmutool")
    if not Path(fmutool).exists():
        pytest.skip("fmu-manipulation-toolbox is not installed")
    result = subprocess.run([fmutool, "-input", str(fmu_path(built, name)), "-check"],
                            capture_output=True, text=True, timeout=120)
    output = result.stdout + result.stderr
    assert result.returncode == 0, output
    assert "compliant with FMI-2.0" in output and "No semantic error" in output, output


def test_module_names_are_unique_across_fmus(built: Path) -> None:
    """pythonfmu FMUs share one interpreter: a module or package name shipped twice would
    collide (docs/hosting.md). Each FMU ships its own, suffixed copy of pythonfmu's package."""
    owners: dict[str, str] = {}
    for name in FMUS:
        with zipfile.ZipFile(fmu_path(built, name)) as archive:
            tops = {entry.split("/")[1].removesuffix(".py") for entry in archive.namelist()
                    if entry.startswith("resources/") and entry.endswith(".py")}
        for module in tops:
            assert module not in owners, f"{module} in {owners.get(module)} and {name}"
            owners[module] = name


def _drive(fmu: DrivenFmu, inputs: list[str], outputs: list[str], k_from: int, k_to: int) -> list:
    trace = []
    for k in range(k_from, k_to):
        for i, input_name in enumerate(inputs):
            fmu.set(input_name, signal(k, i))
        trace.extend(fmu.get_many(outputs))
        fmu.step(k * STEP, STEP)
        trace.extend(fmu.get_many(outputs))
    return trace


@pytest.mark.parametrize("name", sorted(FMUS))
def test_state_round_trip_and_reset(built: Path, name: str) -> None:
    """Get the state at 0.5 s, run 0.5 s, set it back, run again, and through serialisation:
    bit-identical outputs. Reset then re-initialisation repeats the first run."""
    inputs, outputs, _ = FMUS[name]
    fmu = DrivenFmu(fmu_path(built, name))
    first_half = _drive(fmu, inputs, outputs, 0, 500)
    saved = fmu.fmu.getFMUstate()
    run_a = _drive(fmu, inputs, outputs, 500, 1000)
    fmu.fmu.setFMUstate(saved)
    run_b = _drive(fmu, inputs, outputs, 500, 1000)
    fmu.fmu.setFMUstate(fmu.fmu.deSerializeFMUstate(fmu.fmu.serializeFMUstate(saved)))
    run_c = _drive(fmu, inputs, outputs, 500, 1000)
    fmu.fmu.freeFMUstate(saved)
    assert run_a == run_b == run_c
    fmu.fmu.reset()
    fmu.fmu.setupExperiment(startTime=0.0)
    fmu.fmu.enterInitializationMode()
    fmu.fmu.exitInitializationMode()
    assert _drive(fmu, inputs, outputs, 0, 500) == first_half
    fmu.close()


_DAMAGED_STATE = """
    import json, sys
    sys.path.insert(0, sys.argv[2])
    from fmu_driver import DrivenFmu
    from fmpy.fmi1 import FMICallException
    victim, clean = (DrivenFmu(sys.argv[1], instance_name=n, logging_on=True) for n in ("victim", "clean"))
    outputs = [v.name for v in victim.md.modelVariables if v.causality == "output" and v.type == "Real"]
    for k in range(3):
        victim.step(k * 1e-3, 1e-3)
        clean.step(k * 1e-3, 1e-3)
    raw = bytes(victim.fmu.serializeFMUstate(victim.fmu.getFMUstate()))
    damaged = {"truncated": raw[:len(raw) // 2], "last byte flipped": raw[:-1] + bytes([raw[-1] ^ 1]),
               "garbled": bytes(b ^ 0x5A for b in raw), "another layout": b'{"variables": {}}'}
    if raw.startswith(b"{") and json.loads(raw)["model"]:  # pythonfmu: JSON, a model part
        state = json.loads(raw)
        state["model"] = {key: "junk" for key in state["model"]}
        damaged["a model part of another layout"] = json.dumps(state).encode()
    statuses = {}
    for label, data in damaged.items():
        try:
            victim.fmu.setFMUstate(victim.fmu.deSerializeFMUstate(data))
            statuses[label] = "OK"
        except FMICallException as error:
            statuses[label] = error.status
    victim.step(3e-3, 1e-3)
    clean.step(3e-3, 1e-3)
    untouched = victim.get_many(outputs) == clean.get_many(outputs)
    print(json.dumps({"statuses": statuses, "untouched": untouched}))
"""


@pytest.mark.parametrize("native", [False, True], ids=["pythonfmu", "native"])
@pytest.mark.parametrize("name", sorted(FMUS))
def test_a_damaged_state_is_refused_with_a_message_and_changes_nothing(built: Path, name: str,
                                                                        native: bool) -> None:
    """A truncated, bit-flipped, garbled or foreign serialised state: fmi2DeSerializeFMUstate
    (native: the size, header and checksum) or fmi2SetFMUstate (pythonfmu: its JSON, the
    layout of this FMU's state, then the model's part as it is restored) returns fmi2Error,
    with one line naming the FMU and the instance in the FMI log (FMPy prints it on stdout; the
    pythonfmu build also on stderr); the instance then steps exactly as a twin that was never given it."""
    path = built / "fmus" / ("native" if native else "") / f"{name}.fmu"
    if not path.is_file():
        pytest.skip("no native FMUs: the build found no C compiler")
    done = subprocess.run([sys.executable, "-c", textwrap.dedent(_DAMAGED_STATE), str(path),
                           str(HELPERS)], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    report = json.loads(done.stdout.splitlines()[-1])
    assert set(report["statuses"].values()) == {3} and report["untouched"], report
    # the FMI log, which FMPy prints on stdout; pythonfmu's glue prints each line on stderr too,
    # the native FMU reports through the logger only (it was given one, logging on)
    refusals = [line for line in done.stdout.splitlines() if f"{name} 'victim': fmi2" in line]
    assert len(refusals) == len(report["statuses"]) and all("state" in line for line in refusals), \
        done.stdout
    printed = [line for line in done.stderr.splitlines() if f"{name} 'victim': fmi2" in line]
    assert len(printed) == (0 if native else len(refusals)), done.stderr
    assert all(line in " ".join(refusals) for line in printed), done.stderr


NON_FINITE_CASES = [(name, input_name, value) for name, (inputs, _, _) in sorted(FMUS.items())
                    for input_name in inputs for value in (float("nan"), float("inf"))]


@pytest.mark.parametrize(("name", "input_name", "value"), NON_FINITE_CASES)
def test_non_finite_input_fails_the_step(built: Path, name: str, input_name: str, value: float) -> None:
    result = run_failing_in_subprocess(fmu_path(built, name), input_name, value, "input", True)
    assert result.returncode == 0, result.stderr
    assert "FMI ERROR" in result.stdout and "fmi2DoStep" in result.stdout
    expected = f"{name} 'instance': input {input_name} = {value} is not finite at t = 0.001 s"
    assert f"[ERROR] {expected}" in result.stdout and expected in result.stderr


BAD_PARAMETER_CASES = [(name, *case) for name, (_, _, cases) in sorted(FMUS.items()) for case in cases]


@pytest.mark.parametrize(("name", "parameter", "value", "words"), BAD_PARAMETER_CASES)
def test_bad_parameter_fails_initialisation(built: Path, name: str, parameter: str, value: float,
                                            words: str) -> None:
    result = run_failing_in_subprocess(fmu_path(built, name), parameter, value, "parameter", True)
    assert result.returncode == 0, result.stderr
    assert "FMI ERROR" in result.stdout and "fmi2ExitInitializationMode" in result.stdout
    expected = f"{name} 'instance': parameter {parameter} = "
    assert f"[ERROR] {expected}" in result.stdout and words in result.stderr, result.stderr


# -- misuse: an FMI error with a message, the instance's values unchanged -----------------------

def _assert_refused(result: subprocess.CompletedProcess, call: str, words: str) -> None:
    assert result.returncode == 0, result.stderr
    assert "FMI ERROR" in result.stdout and call in result.stdout, result.stdout
    assert "[ERROR]" in result.stdout and words in result.stderr, result.stderr


FIXED_CASES = [(name, parameter, default) for name, pairs in sorted(FIXED_PARAMETERS.items())
               for parameter, default in pairs]


@pytest.mark.parametrize(("name", "parameter", "default"), FIXED_CASES)
def test_fixed_parameter_set_after_initialisation_is_refused(built: Path, name: str,
                                                             parameter: str, default: float) -> None:
    result = run_misuse_in_subprocess(fmu_path(built, name), f"driven.set({parameter!r}, 3)",
                                      f"print('VALUE', driven.get({parameter!r}))")
    call = "fmi2SetReal" if isinstance(default, float) else "fmi2SetInteger"
    _assert_refused(result, call, f"parameter {parameter} is fixed")
    assert f"VALUE {default}" in result.stdout, result.stdout


#: doStep calls at a communication point other than the FMU's time (1 ms after one step).
WRONG_POINTS = {"jump forward": "driven.step(0.5, 0.001)", "step back": "driven.step(0.0, 0.001)",
                "NaN": "driven.step(float('nan'), 0.001)"}


@pytest.mark.parametrize("name", sorted(FMUS))
@pytest.mark.parametrize("case", sorted(WRONG_POINTS))
def test_step_at_another_communication_point_is_refused(built: Path, name: str, case: str) -> None:
    result = run_misuse_in_subprocess(fmu_path(built, name), WRONG_POINTS[case])
    _assert_refused(result, "fmi2DoStep", "the communication point must be the FMU's current time")


@pytest.mark.parametrize("name", sorted(FMUS))
def test_step_too_small_to_advance_time_is_refused(built: Path, name: str) -> None:
    """At t = 1e6 s a step of 1e-12 s leaves t + h == t (the spacing of doubles is 1.2e-10)."""
    result = run_misuse_in_subprocess(fmu_path(built, name), "driven.step(1e6 + 0.001, 1e-12)",
                                      start_time=1e6)
    _assert_refused(result, "fmi2DoStep", "is too small to advance the time")


def test_controller_takes_a_tiny_step_that_advances_time(built: Path) -> None:
    """At t = 0 a step of 1e-170 s advances time: it is taken, and the outputs stay finite
    (the sampled observer's gains tend to 0 with h). (At t = 1 ms it would be refused.)"""
    controller = DrivenFmu(fmu_path(built, "NesoAtsmcController"))
    controller.step(0.0, 1e-170)
    controller.step(1e-170, 1e-3)
    assert all(math.isfinite(v) for v in controller.get_many(["u", "x2_hat", "Omega_hat"]))
    controller.close()
