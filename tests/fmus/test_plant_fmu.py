"""FlexibleLinkPlant.fmu through real FMI hosts: FMPy (library and command line) and libcosim.

Every check here loads the built FMU; the numbers it is compared with come from scipy's
solve_ivp on an independent numpy form of the equations, from conservation laws, or from
another FMI master.
"""

from __future__ import annotations

import csv
import math
import subprocess
import sys
import textwrap
from pathlib import Path

import flexlink_dynamics as dyn
import numpy as np
import pytest
from fmu_driver import DrivenFmu, run_failing_in_subprocess
from plant_reference import ReferencePlant

STEP = 1e-3
FMPY_CLI = [sys.executable, "-m", "fmpy"]  # the `fmpy` command of this environment


def chirp(t: float, duration: float = 10.0, f0: float = 0.1, f1: float = 10.0,
          amplitude: float = 0.5) -> float:
    """A torque sweeping 0.1-10 Hz over 10 s: it excites both flexible modes (1.6, 7.9 Hz)."""
    return amplitude * math.sin(2 * math.pi * (f0 + (f1 - f0) * t / (2 * duration)) * t)


def test_model_description_declares_units_structure_and_capabilities(plant_fmu: Path) -> None:
    from fmpy import read_model_description

    md = read_model_description(str(plant_fmu))
    variables = {v.name: v for v in md.modelVariables}
    assert {u.name for u in md.unitDefinitions} >= {"rad", "rad/s", "N.m", "J", "m"}
    for v in md.modelVariables:
        assert v.description, v.name
        if v.type == "Real":
            assert v.unit, v.name
    assert variables["theta"].unit == "rad" and variables["tau"].unit == "N.m"
    assert variables["g0"].causality == "calculatedParameter"
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
    assert md.coSimulation.canHandleVariableCommunicationStepSize
    assert md.defaultExperiment.stopTime == "20.0"
    deps = {u.variable.name: {d.name for d in u.dependencies} for u in md.outputs}
    assert deps["theta"] == set() and deps["dtheta"] == set()
    assert deps["ddtheta"] == {"tau", "tau_ext"} and deps["tau_applied"] == {"tau"}


@pytest.fixture(scope="module")
def chirp_reference() -> np.ndarray:
    """solve_ivp (DOP853, rtol 1e-12, atol 1e-13) of the dense reference, torque held per 1 ms."""
    return ReferencePlant().simulate_zoh(chirp, STEP, 10_000)


@pytest.mark.slow
def test_fmu_matches_solve_ivp_under_a_chirp(plant_fmu: Path, chirp_reference: np.ndarray) -> None:
    """FMPy steps the FMU (default settings) at 1 ms for 10 s: max |theta error| < 1e-6 rad.
    Measured: 1.8e-9 rad, so the default internal step leaves a wide margin."""
    plant = DrivenFmu(plant_fmu)
    theta = np.empty(10_001)
    tip = np.empty(10_001)
    theta[0], tip[0] = plant.get_many(["theta", "tip_deflection"])
    for k in range(10_000):
        t = k * STEP
        plant.set("tau", chirp(t))
        plant.step(t, STEP)
        theta[k + 1], tip[k + 1] = plant.get_many(["theta", "tip_deflection"])
    plant.close()
    error = np.max(np.abs(theta - chirp_reference[:, 0]))
    assert error < 1e-6
    tip_reference = chirp_reference[:, 2:4] @ np.array([2.0, -2.0])
    assert np.max(np.abs(tip - tip_reference)) < 1e-6


def test_energy_conserved_through_the_fmu_with_the_adaptive_integrator(plant_fmu: Path) -> None:
    """Undamped, no torque, no disturbance, 10 s at 1 ms: relative energy drift < 1e-9 with the
    Dormand-Prince integrator at rtol 1e-12. The modes are excited by the initial
    hub velocity's interaction with the link (theta'(0) = 1 rad/s)."""
    plant = DrivenFmu(plant_fmu, start_values={
        "zeta": 0.0, "b_hub": 0.0, "d_cos": 0.0, "d_sin": 0.0, "integrator": 2,
        "rtol": 1e-12, "atol": 1e-14, "dtheta0": 3.0})
    plant.set("tau", 0.5)  # a torque pulse over the first 10 ms sets the link vibrating
    e_start = None
    for k in range(10_010):
        t = k * STEP
        if k == 10:
            plant.set("tau", 0.0)
            e_start = plant.get("energy")
        plant.step(t, STEP)
    e_end = plant.get("energy")
    plant.close()
    assert abs(e_end - e_start) / e_start < 1e-9


def test_energy_rate_matches_power_balance_with_torque_and_damping(plant_fmu: Path) -> None:
    """E(T) - E(0) = int (dtheta tau_total - power_dissipated) dt, the integral taken by the
    trapezoidal rule over each 1 ms interval with the held torque (O(h^2): agreement to 1e-6
    of the energy exchanged)."""
    plant = DrivenFmu(plant_fmu, start_values={"zeta": 0.05, "b_hub": 0.02, "m_tip": 0.05})
    names = ["dtheta", "tau_total", "power_dissipated"]
    e0 = plant.get("energy")
    work = 0.0
    exchanged = 0.0
    for k in range(5000):
        t = k * STEP
        plant.set("tau", chirp(t, duration=5.0))
        w0, tt0, p0 = plant.get_many(names)
        plant.step(t, STEP)
        w1, tt1, p1 = plant.get_many(names)
        work += 0.5 * STEP * ((w0 * tt0 - p0) + (w1 * tt1 - p1))
        exchanged += 0.5 * STEP * (abs(w0 * tt0) + abs(w1 * tt1))
    e_end = plant.get("energy")
    plant.close()
    assert e_end - e0 == pytest.approx(work, abs=1e-6 * exchanged)


def test_saturation_and_omega_through_the_fmu(plant_fmu: Path) -> None:
    plant = DrivenFmu(plant_fmu)
    g0 = plant.get("g0")
    assert g0 == pytest.approx(9.9694536535, rel=1e-9)
    for k in range(2000):
        t = k * STEP
        plant.set("tau", 30.0 * math.sin(3.0 * t))
        tau_applied, omega, ddtheta = plant.get_many(["tau_applied", "Omega", "ddtheta"])
        assert -10.5 <= tau_applied <= 10.0
        assert omega == pytest.approx(ddtheta - g0 * tau_applied, abs=1e-12)
        plant.step(t, STEP)
    plant.close()


def test_fmpy_simulate_command_matches_the_pure_module(plant_fmu: Path, tmp_path: Path) -> None:
    """`fmpy simulate` from the shell writes a CSV equal (to the printed digits) to stepping
    the pure module with RK4 at the same 1 ms step."""
    csv_path = tmp_path / "plant.csv"
    subprocess.run(
        [*FMPY_CLI, "simulate", str(plant_fmu),
         "--stop-time", "2", "--output-interval", "0.001", "--output-file", str(csv_path)],
        check=True, capture_output=True, text=True)
    with open(csv_path) as handle:
        rows = list(csv.DictReader(handle))
    model = dyn.FlexibleLinkModel()
    x = model.initial_state()
    assert len(rows) == 2001
    for k, row in enumerate(rows):
        assert float(row["time"]) == pytest.approx(k * STEP, abs=1e-12)
        assert float(row["theta"]) == pytest.approx(x[0], rel=1e-13, abs=1e-15)
        assert float(row["tip_deflection"]) == pytest.approx(model.tip_deflection(x), abs=1e-15)
        x = dyn.rk4_advance(model, k * STEP, x, STEP, 0.0, 0.0, 2e-3)


def test_libcosim_gives_the_fmpy_trajectory(plant_fmu: Path) -> None:
    """libcosim (OSP's C++ master) loads the FMU and, under the same chirp input applied by
    its override manipulator, gives FMPy's trajectory (to 1e-12 rad: same binary, same
    inputs, so only the hosts differ)."""
    pytest.importorskip("libcosimpy")  # in the test extra; not in fmu-tests
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimManipulator import CosimManipulator
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.WARNING)
    n_steps = 2000
    execution = CosimExecution.from_step_size(step_size=int(STEP * 1e9))
    index = execution.add_local_slave(CosimLocalSlave(fmu_path=str(plant_fmu), instance_name="plant"))
    variables = {v.name.decode(): v.reference for v in execution.slave_variables(index)}
    manipulator = CosimManipulator.create_override()
    observer = CosimObserver.create_last_value()
    execution.add_manipulator(manipulator)
    execution.add_observer(observer)
    theta_cosim = []
    manipulator.slave_real_values(index, [variables["tau"]], [chirp(0.0)])
    for k in range(n_steps):
        manipulator.slave_real_values(index, [variables["tau"]], [chirp(k * STEP)])
        assert execution.step()
        theta_cosim.append(observer.last_real_values(index, [variables["theta"]])[0])
    plant = DrivenFmu(plant_fmu)
    theta_fmpy = []
    for k in range(n_steps):
        plant.set("tau", chirp(k * STEP))
        plant.step(k * STEP, STEP)
        theta_fmpy.append(plant.get("theta"))
    plant.close()
    assert np.max(np.abs(np.array(theta_cosim) - np.array(theta_fmpy))) < 1e-12
    assert CosimVariableType.REAL is not None


@pytest.mark.parametrize("integrator", [1, 2])
def test_state_round_trip_is_bit_exact(plant_fmu: Path, integrator: int) -> None:
    """Get the state at 3 s, run to 6 s, set it back, run to 6 s again: identical bits."""
    plant = DrivenFmu(plant_fmu, start_values={"integrator": integrator, "m_tip": 0.02})

    def run(k_from: int, k_to: int) -> list[float]:
        trace = []
        for k in range(k_from, k_to):
            plant.set("tau", chirp(k * STEP))
            plant.step(k * STEP, STEP)
            trace.extend(plant.get_many(["theta", "dtheta", "tip_deflection", "energy"]))
        return trace

    run(0, 3000)
    saved = plant.fmu.getFMUstate()
    first = run(3000, 6000)
    plant.fmu.setFMUstate(saved)
    second = run(3000, 6000)
    # and through serialisation
    serialized = plant.fmu.serializeFMUstate(saved)
    plant.fmu.setFMUstate(plant.fmu.deSerializeFMUstate(serialized))
    third = run(3000, 6000)
    plant.fmu.freeFMUstate(saved)
    plant.close()
    assert first == second == third


def test_two_instances_stay_independent(plant_fmu: Path) -> None:
    """Two instances in one process, stepped interleaved, equal the same runs done alone."""
    params_a = {"m_tip": 0.0}
    params_b = {"m_tip": 0.1, "n_modes": 3, "theta0": -0.5}

    def alone(params: dict) -> list[float]:
        plant = DrivenFmu(plant_fmu, start_values=params)
        out = []
        for k in range(500):
            plant.set("tau", chirp(k * STEP))
            plant.step(k * STEP, STEP)
            out.append(plant.get("theta"))
        plant.close()
        return out

    a_alone, b_alone = alone(params_a), alone(params_b)
    a = DrivenFmu(plant_fmu, "a", params_a)
    b = DrivenFmu(plant_fmu, "b", params_b)
    a_trace, b_trace = [], []
    for k in range(500):
        a.set("tau", chirp(k * STEP))
        b.set("tau", chirp(k * STEP))
        a.step(k * STEP, STEP)
        b.step(k * STEP, STEP)
        a_trace.append(a.get("theta"))
        b_trace.append(b.get("theta"))
    a.close()
    b.close()
    assert a_trace == a_alone and b_trace == b_alone


def test_reset_returns_to_the_initial_state(plant_fmu: Path) -> None:
    plant = DrivenFmu(plant_fmu)
    first = []
    for k in range(300):
        plant.set("tau", chirp(k * STEP))
        plant.step(k * STEP, STEP)
        first.append(plant.get("theta"))
    plant.fmu.reset()
    plant.fmu.setupExperiment(startTime=0.0)
    plant.fmu.enterInitializationMode()
    plant.fmu.exitInitializationMode()
    assert plant.get("theta") == 1.0
    second = []
    for k in range(300):
        plant.set("tau", chirp(k * STEP))
        plant.step(k * STEP, STEP)
        second.append(plant.get("theta"))
    plant.close()
    assert first == second


@pytest.mark.slow
def test_time_does_not_drift_over_a_million_steps(plant_fmu: Path) -> None:
    """The FMU takes time from the host at every step (t_k + h, never accumulated): after
    10^6 steps of 1 ms its internal time equals the host's integer-counter time 1000 s to
    1e-12 s, where summing 0.001 a million times would be off by about 1e-10 s."""
    plant = DrivenFmu(plant_fmu, start_values={"n_modes": 1})
    n = 1_000_000
    do_step = plant.fmu.fmi2DoStep
    component = plant.fmu.component
    for k in range(n):
        status = do_step(component, k * STEP, STEP, 1)
        assert status == 0
    internal_time = plant.serialized_state()["time"]
    plant.close()
    assert abs(internal_time - n * STEP) < 1e-12
    accumulated = 0.0
    for _ in range(n):
        accumulated += STEP
    assert abs(accumulated - n * STEP) > 1e-11  # the drift the design avoids


BAD_PARAMETERS = [
    ("n_modes", 0, "n_modes must be an integer in 1..3"),
    ("n_modes", 4, "n_modes must be an integer in 1..3"),
    ("L", 0.0, "L must be > 0"),
    ("rho", -1.0, "rho must be > 0"),
    ("EI", 0.0, "EI must be > 0"),
    ("J_hub", -0.1, "J_hub must be > 0"),
    ("zeta", -0.01, "zeta must be in [0, 1]"),
    ("tau_min", 20.0, "tau_min < tau_max"),
    ("d_cos", float("nan"), "not finite"),
    ("theta0", float("inf"), "not finite"),
    ("max_internal_step", 0.0, "max_internal_step"),
]

@pytest.mark.parametrize(("name", "value", "allowed"), BAD_PARAMETERS)
def test_bad_parameter_fails_initialisation_with_a_clear_message(
        plant_fmu: Path, name: str, value: float, allowed: str) -> None:
    """In a subprocess: exitInitializationMode fails, the FMI log (at fmi2Error, when the host
    turned logging on) and standard error (always) name the parameter and its range, and the
    host process does not crash (exit code 0 after catching the FMI error)."""
    expected = f"FlexibleLinkPlant 'instance': parameter {name} = "
    for logging_on in (True, False):
        result = run_failing_in_subprocess(plant_fmu, name, value, "parameter", logging_on)
        assert result.returncode == 0, result.stderr
        assert "FMI ERROR" in result.stdout and "fmi2ExitInitializationMode" in result.stdout
        assert expected in result.stderr and allowed in result.stderr, result.stderr
        if logging_on:
            assert f"[ERROR] {expected}" in result.stdout, result.stdout


@pytest.mark.slow
def test_host_that_unloads_the_binary_exits_cleanly(plant_fmu: Path, tmp_path: Path) -> None:
    """FMPy's simulate_fmu unloads the FMU's binary after the run. With pythonfmu's binary as
    it ships, this very script (the demo's open-loop run and plot) aborted at exit with
    'corrupted double-linked list' (exit status 134) three times out of three: the binary
    released its interpreter state twice (flexcosim.packaging.fmus.patch_pythonfmu_binary)."""
    script = textwrap.dedent(f"""
        import numpy as np
        from fmpy import simulate_fmu
        from fmpy.util import write_csv
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        torque = np.array([(0.0, 1.0), (0.5, 1.0), (0.5, 0.0), (5.0, 0.0)],
                          dtype=[("time", float), ("tau", float)])
        result = simulate_fmu({str(plant_fmu)!r}, stop_time=5.0, output_interval=1e-3, input=torque,
                              start_values={{"theta0": 0.0, "dtheta0": 0.0, "d_cos": 0.0, "d_sin": 0.0}})
        write_csv({str(tmp_path / 'out.csv')!r}, result)
        fig, axes = plt.subplots(3, 1, sharex=True)
        for axis, name in zip(axes, ["theta", "tip_deflection", "energy"]):
            axis.plot(result["time"], result[name])
        fig.tight_layout()
        fig.savefig({str(tmp_path / 'out.png')!r}, dpi=120)
    """)
    for _ in range(2):
        result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                                timeout=120)
        assert result.returncode == 0, result.stderr[-2000:]
