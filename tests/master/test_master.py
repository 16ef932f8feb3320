"""The master algorithms (flexcosim.master.execution) on the real FMUs, through FMI, no mocks.

Example 1's closed loop throughout: reference -> controller <-> plant with the connections
r, dr, ddr -> controller; plant.theta -> controller.y; plant.tau_applied ->
controller.tau_applied; controller.u -> plant.tau. The default controller law 1 switches
(sgn s) and turns one-ulp differences into different switching sequences, so comparisons
between two hosts use law 2 (continuous u) unless the same floating-point operations are
promised.

What each test checks, and where its number comes from:

- libcosim (OSP's C++ master) runs our .ssp (flexcosim.system.ssp.write_ssp) with its fixed-step
  algorithm; our Jacobi gives the same rows to 1e-9 of each signal's largest value
  (measured over 5 s, law 2: 2e-15 on theta, 5e-13 on u, 7e-13 on Omega_hat; law 1 at
  0.5 ms, whose switching amplifies more: 2e-13 on theta, 2.8e-10 on u). libcosim's time is
  integer nanoseconds, so its communication points differ from t0 + k h by an ulp, which the
  loop carries to that level.
- A monolithic Python loop of the same pure modules with a zero-order hold reproduces our
  Gauss-Seidel and (with the delay written out) Jacobi runs to 1e-12 (measured: 0, bit for
  bit: the FMUs run the same Python code with the same arguments).
- Convergence with the macro step to a 0.0625 ms solution: observed order 1.02 for
  Gauss-Seidel (8 .. 1 ms), 1.71 for Jacobi (2 .. 0.25 ms), each asserted to +-0.1.
- Multi-rate (controller 5 ms over a 1 ms plant) equals a 5 ms run whose plant substeps 1 ms
  to 1e-12 rad (measured 3e-15).
- Bad input through the command line: one line on stderr, exit status 1, nothing written.
- A run that fails mid-way: the error names component, call and time; rows kept; an
  instance that returned fmi2Error is only freed (fmi2FreeInstance, no fmi2Terminate), and
  failed runs in a row leave the interpreter sound.
- Time as an integer counter: exact communication points, no drift.
"""

from __future__ import annotations

import itertools
import math
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import flexlink_dynamics as dyn
import neso_atsmc_laws as laws
import numpy as np
import pytest
import reference_trajectories as traj

from flexcosim.master.execution import Master
from flexcosim.master.result_files import read_csv
from flexcosim.system import ssp
from flexcosim.system.model import System, SystemDefinitionError

REPO_ROOT = Path(__file__).resolve().parents[2]
EXAMPLE1_CONNECTIONS = (
    ("reference.r", "controller.r"),
    ("reference.dr", "controller.dr"),
    ("reference.ddr", "controller.ddr"),
    ("plant.theta", "controller.y"),
    ("plant.tau_applied", "controller.tau_applied"),
    ("controller.u", "plant.tau"),
)
#: default max_internal_step of the plant FMU (fmus/plant/flexlink_plant_fmu.py)
PLANT_MAX_INTERNAL_STEP = 2e-3


@pytest.fixture(scope="module")
def fmus(built: Path) -> dict[str, Path]:
    return {name: built / "fmus" / f"{fmu}.fmu" for name, fmu in
            (("reference", "ReferenceGenerator"), ("controller", "NesoAtsmcController"),
             ("plant", "FlexibleLinkPlant"))}


def example1(fmus: dict[str, Path], law: int = 2, step: float = 1e-3, stop: float = 5.0,
             reference: dict | None = None, plant: dict | None = None) -> System:
    """Example 1's closed loop, built with the System API."""
    system = System("example1")
    system.add_component("reference", fmus["reference"], reference or {})
    system.add_component("controller", fmus["controller"], {"law": law})
    system.add_component("plant", fmus["plant"], plant or {})
    for start, end in EXAMPLE1_CONNECTIONS:
        system.connect(start, end)
    system.step_size, system.stop_time = step, stop
    return system


# --------------------------------------------------------------------------------------------
# 1. Jacobi is libcosim's fixed-step algorithm
# --------------------------------------------------------------------------------------------

LIBCOSIM_COLUMNS = ("plant.theta", "plant.dtheta", "plant.tau_applied", "plant.tip_deflection",
                    "controller.u", "controller.e", "controller.x2_hat", "controller.Omega_hat",
                    "reference.r")


def run_libcosim(archive: Path, n_steps: int, columns) -> tuple[np.ndarray, np.ndarray]:
    """Step libcosim one base step at a time; after step k (time t_k) read the last values.

    libcosim's slave reads its outputs right after fmi2DoStep and sets the connected inputs
    only at its next step, so the value it observes after step k is the output at t_k under
    the inputs of [t_{k-1}, t_k]: our Jacobi row t_k (read before the new inputs are written).
    """
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.WARNING)
    execution = CosimExecution.from_ssp_file(str(archive))  # base step: the OSP annotation
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    plan = []
    for column in columns:
        component, variable = column.split(".")
        index = execution.slave_index_from_instance_name(component)
        refs = {v.name.decode(): v.reference for v in execution.slave_variables(index)}
        plan.append((index, refs[variable]))
    times = np.empty(n_steps, dtype=np.int64)
    values = np.empty((n_steps, len(columns)))
    for k in range(n_steps):
        assert execution.step()
        times[k] = execution.status().current_time
        for j, (index, ref) in enumerate(plan):
            values[k, j] = observer.last_real_values(index, [ref])[0]
    return times, values


@pytest.mark.parametrize("law, step, controller_multiple", [
    (2, 1e-3, 1),
    (2, 1e-3, 2),
    (1, 0.5e-3, 1),
], ids=["law2-1ms", "law2-1ms-controller-2ms", "law1-0.5ms"])
def test_jacobi_gives_libcosims_trajectories(fmus: dict[str, Path], tmp_path: Path, law: int,
                                             step: float, controller_multiple: int) -> None:
    """5 s of law 2 at 1 ms, also with the controller every 2 base steps (through the OSP
    step-size hint the writer adds), and of law 1 at 0.5 ms (law 1 diverges under Jacobi at
    1 ms)."""
    pytest.importorskip("libcosimpy")
    stop = 5.0
    system = example1(fmus, law=law, step=step, stop=stop)
    system.components["controller"].step_multiple = controller_multiple
    archive = ssp.write_ssp(system, tmp_path / "example1.ssp")
    n_steps = round(stop / step)
    times, theirs = run_libcosim(archive, n_steps, LIBCOSIM_COLUMNS)

    result = Master(system, algorithm="jacobi", record=list(LIBCOSIM_COLUMNS)).run()
    assert result.ok, result.error
    ours = result.data[1:]  # row 0 is t0, before any step
    assert len(ours) == n_steps
    # the same communication points: libcosim's integer nanoseconds are our t0 + k h
    assert np.array_equal(times, np.round(ours["time"] * 1e9).astype(np.int64))
    deviations = {}
    for j, column in enumerate(LIBCOSIM_COLUMNS):
        scale = max(1.0, float(np.max(np.abs(theirs[:, j]))))
        deviations[column] = float(np.max(np.abs(ours[column] - theirs[:, j]))) / scale
    print(f"libcosim vs jacobi, law {law}, h = {step}, controller every {controller_multiple} "
          f"steps: {deviations}")
    assert max(deviations.values()) <= 1e-9, deviations
    # the comparison does discriminate the alignment: one row off is far outside 1e-9
    shifted = np.max(np.abs(result.data["plant.theta"][:-1] - theirs[:, 0]))
    assert shifted > 1e-5
    assert np.all(np.abs(ours["plant.theta"]) < 2.0)  # a converged run, not a diverged one


# --------------------------------------------------------------------------------------------
# 2. The monolithic reference: the same pure modules, coupled by hand
# --------------------------------------------------------------------------------------------

def zero_order_hold_loop(law: int, h: float, n_steps: int, algorithm: str) -> np.ndarray:
    """Example 1 as one Python loop of the pure modules; rows (t_k, theta_k, u_k, tau_applied_k).

    Time as the master keeps it: t_k = k h, and each step lasts t_{k+1} - t_k (which differs
    from h by an ulp at some k). The plant integrates with the FMU's default
    max_internal_step. The controller's advance integrates across the step with the u of
    the inputs it holds when it steps (its observer is fed that u).

    gauss-seidel, at each t_k: y_k = theta(t_k); u_k = output(t_k, y_k, r_k, ...); the plant
    steps [t_k, t_{k+1}] with u_k held; the controller advances from (y_k, r_k, ...) with
    tau_measured = sat(u_k) (the plant's tau_applied, read after its new input).

    jacobi, at each t_k every output is read with the inputs written at t_{k-1}: u_k =
    output(t_k, y_{k-1}, r_{k-1}, ...) from the state at t_k, tau_applied_k = sat(u_{k-1});
    then the inputs become y_k, r_k, ..., tau_applied_k (controller) and u_k (plant), and
    both step: the plant with u_k, the controller from (y_k, r_k, ...), whose own u differs
    from u_k (the coupling error of Jacobi with direct feedthrough). At t0 the
    initialisation has settled every input to the values of t0.
    """
    plant = dyn.FlexibleLinkModel(dict(dyn.DEFAULT_PARAMETERS))
    x = plant.initial_state()
    controller = laws.NesoAtsmcModel({"law": law})
    ref_parameters = dict(traj.DEFAULT_PARAMETERS)

    def theta(t: float, state: list[float], tau: float) -> float:
        return plant.outputs(t, state, tau, 0.0)["theta"]

    controller.initialize(0.0, theta(0.0, x, 0.0))
    rows = np.empty((n_steps + 1, 4))
    if algorithm == "gauss-seidel":
        for k in range(n_steps + 1):
            t = k * h
            y = theta(t, x, 0.0)
            r, dr, ddr = traj.reference(t, ref_parameters)
            u = controller.output(t, y, r, dr, ddr, 0.0)[0]
            rows[k] = t, y, u, plant.saturate(u)  # the row shows the torque applied from t_k
            if k == n_steps:
                break
            step = (k + 1) * h - t
            controller.advance(t, step, y, r, dr, ddr, plant.saturate(u))
            x = dyn.rk4_advance(plant, t, x, step, u, 0.0, PLANT_MAX_INTERNAL_STEP)
        return rows
    # jacobi
    held = (theta(0.0, x, 0.0), *traj.reference(0.0, ref_parameters))  # y, r, dr, ddr
    tau = controller.output(0.0, *held, 0.0)[0]                          # plant input
    tau_measured = plant.saturate(tau)                                  # controller input
    for k in range(n_steps + 1):
        t = k * h
        y = theta(t, x, tau)
        reference = traj.reference(t, ref_parameters)
        u = controller.output(t, *held, tau_measured)[0]
        tau_applied = plant.saturate(tau)
        rows[k] = t, y, u, tau_applied  # read before the new u is written
        if k == n_steps:
            break
        held, tau_measured, tau = (y, *reference), tau_applied, u
        step = (k + 1) * h - t
        controller.advance(t, step, *held, tau_measured)
        x = dyn.rk4_advance(plant, t, x, step, tau, 0.0, PLANT_MAX_INTERNAL_STEP)
    return rows


@pytest.mark.parametrize("algorithm, law, step", [
    ("gauss-seidel", 2, 1e-3),
    ("gauss-seidel", 1, 1e-3),
    ("jacobi", 2, 1e-3),
    ("jacobi", 1, 0.5e-3),
])
def test_master_is_the_monolithic_zero_order_hold_loop(fmus: dict[str, Path], algorithm: str,
                                                       law: int, step: float) -> None:
    """Tolerance 1e-12 (rad, N.m); measured 0: the FMUs run the same Python with the same
    arguments. Law 1 switches, so it also checks that the master passes exactly
    t_{k+1} - t_k as the step: a loop stepping h instead differs by 1.2e-5 rad over 2 s
    (measured; law 2: 2e-15 rad).
    The recorded tau_applied checks what a row means: under Gauss-Seidel the torque applied
    from t_k (the plant is read again after its new input), under Jacobi the one of the
    step that ended at t_k."""
    stop = 2.0
    n_steps = round(stop / step)
    expected = zero_order_hold_loop(law, step, n_steps, algorithm)
    result = Master(example1(fmus, law=law, step=step, stop=stop), algorithm=algorithm,
                    record=["plant.theta", "controller.u", "plant.tau_applied"]).run()
    assert result.ok, result.error
    data = result.data
    assert np.array_equal(data["time"], expected[:, 0])
    assert np.max(np.abs(data["plant.theta"] - expected[:, 1])) <= 1e-12
    assert np.max(np.abs(data["controller.u"] - expected[:, 2])) <= 1e-12
    assert np.max(np.abs(data["plant.tau_applied"] - expected[:, 3])) <= 1e-12


def fitted_order(steps: list[float], errors: list[float]) -> float:
    return float(np.polyfit(np.log(steps), np.log(errors), 1)[0])


@pytest.mark.slow
def test_jacobi_and_gauss_seidel_converge_with_the_step(fmus: dict[str, Path]) -> None:
    """Law 2, 5 s, max |theta - theta_ref| at the common points against Gauss-Seidel at
    0.0625 ms (same limit for both: the continuous closed loop).

    Measured (rad):
      gauss-seidel h = 8, 4, 2, 1 ms:      5.03e-3, 2.53e-3, 1.25e-3, 6.09e-4  -> order 1.02
      jacobi       h = 2, 1, 0.5, 0.25 ms: 1.10e-2, 2.94e-3, 9.20e-4, 3.14e-4  -> order 1.71
    Gauss-Seidel is a sampled-data loop with a zero-order hold: first order, cleanly (local
    slopes 0.99, 1.01, 1.04). Jacobi is unstable at 4 and 8 ms (|theta| up to 2.3 and 5.1 rad in
    5 s) and converges at 2 ms and below, pre-asymptotically: its local slope falls from
    1.90 (2 -> 1 ms) through 1.68 and 1.55 (measured against a 1/64 ms reference down to
    0.0625 ms: 1.40, 1.27), towards the first order of its one-step delay, under a large
    second-order term (the plant gets u of y_{k-1} while the controller integrates the u of
    y_k). Bands: +-0.1 around the measured fitted orders; the reference's own first-order
    error (1/16 of the 1 ms error) bends the GS slope by < 0.05.
    """
    stop, fine = 5.0, 0.0625e-3

    def theta(algorithm: str, step: float) -> np.ndarray:
        result = Master(example1(fmus, law=2, step=step, stop=stop), algorithm=algorithm,
                        record=["plant.theta"]).run()
        assert result.ok, result.error
        return result.data["plant.theta"]

    reference = theta("gauss-seidel", fine)
    orders = {}
    for algorithm, steps in (("gauss-seidel", [8e-3, 4e-3, 2e-3, 1e-3]),
                             ("jacobi", [2e-3, 1e-3, 0.5e-3, 0.25e-3])):
        errors = []
        for step in steps:
            stride = round(step / fine)
            errors.append(float(np.max(np.abs(theta(algorithm, step) - reference[::stride]))))
        assert all(a > b for a, b in itertools.pairwise(errors)), (algorithm, errors)
        orders[algorithm] = fitted_order(steps, errors)
        print(f"{algorithm}: h = {steps}, max|theta error| = {errors}, "
              f"order {orders[algorithm]:.3f}")
    assert 0.92 <= orders["gauss-seidel"] <= 1.12, orders
    assert 1.61 <= orders["jacobi"] <= 1.81, orders


# --------------------------------------------------------------------------------------------
# 3. Multi-rate
# --------------------------------------------------------------------------------------------

@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
def test_multirate_controller_equals_a_substepping_plant(fmus: dict[str, Path],
                                                         algorithm: str) -> None:
    """Controller every 5 ms over a plant stepped every 1 ms, against a 5 ms macro step whose
    plant takes five 1 ms RK4 substeps (max_internal_step = 1e-3): the same computation, as
    the plant's input is held across the controller's 5 ms in both runs. The reference is
    stepped every 1 ms in the first run, but read by the controller at its 5 ms points only.

    Law 4 (ADRC): stable at a 5 ms controller step under both algorithms (law 2 diverges
    under Jacobi at 5 ms: |theta| reaches 5.9 rad in 5 s, measured).
    They differ by round-off alone: the plant's substeps start at t + k (h / 5) in one run
    and at the host's t0 + k h (with steps t_{k+1} - t_k) in the other, one ulp apart at
    times (2e-16 rad on theta at the first differing point, measured); over 5 s the closed
    loop carries that to 3e-15 rad (Jacobi) and 9e-16 rad (Gauss-Seidel), measured.
    Tolerance 1e-12 rad: far above round-off, far below any real difference (a one-step
    shift of the controller's points changes theta by ~1e-3 rad).
    Holds for both algorithms: in the multi-rate run the controller's inputs are written only
    at its points, from the values read there, exactly as in the 5 ms run.
    """
    stop = 5.0
    multirate = example1(fmus, law=4, step=1e-3, stop=stop)
    multirate.components["controller"].step_multiple = 5
    substepping = example1(fmus, law=4, step=5e-3, stop=stop, plant={"max_internal_step": 1e-3})
    record = ["plant.theta", "controller.u"]
    fast = Master(multirate, algorithm=algorithm, record=record).run()
    slow = Master(substepping, algorithm=algorithm, record=record).run()
    assert fast.ok and slow.ok, (fast.error, slow.error)
    assert fast.n_steps == 5000 and slow.n_steps == 1000
    common = fast.data[::5]
    assert np.array_equal(common["time"], slow.data["time"])
    assert np.max(np.abs(common["plant.theta"] - slow.data["plant.theta"])) <= 1e-12
    # the controller's u is held between its points (rows 5j .. 5j + 4 show u(t_5j)), and
    # equals the 5 ms run's u to round-off (measured 4e-13 N.m and 6e-13 N.m)
    u = fast.data["controller.u"][:-1].reshape(-1, 5)
    assert np.all(u == u[:, :1])
    assert np.max(np.abs(u[:, 0] - slow.data["controller.u"][:-1])) <= 1e-9
    # a run that tracks (max |theta - sin t| after 2 s: 0.054 and 0.013 rad, measured)
    tracking = slow.data["plant.theta"] - np.sin(slow.data["time"])
    assert np.max(np.abs(tracking[slow.data["time"] >= 2.0])) < 0.1


# --------------------------------------------------------------------------------------------
# 4. Bad input through the command line
# --------------------------------------------------------------------------------------------

def flexcosim_run(args: list[str], cache: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ, FLEXCOSIM_CACHE_DIR=str(cache))
    return subprocess.run([sys.executable, "-m", "flexcosim", "run", *args], cwd=REPO_ROOT,
                          env=env, capture_output=True, text=True, timeout=300)


@pytest.fixture(scope="module")
def cli_inputs(fmus: dict[str, Path], tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """A good archive, and unpacked folders (.ssd next to the FMUs) with one defect each."""
    root = tmp_path_factory.mktemp("cli")
    good = root / "good"
    good.mkdir()
    local = {name: Path(shutil.copy(path, good)) for name, path in fmus.items()}
    system = example1(local, law=2, step=1e-3, stop=2.0)
    ssp.write_ssd(system, good / "SystemStructure.ssd")
    paths = {"archive": ssp.write_ssp(system, root / "example1.ssp"), "good": good,
             "cache": root / "cache"}
    text = (good / "SystemStructure.ssd").read_text()

    def variant(name: str, new_text: str | None = None) -> None:
        folder = root / name
        shutil.copytree(good, folder)
        if new_text is not None:
            assert new_text != text
            (folder / "SystemStructure.ssd").write_text(new_text)
        paths[name] = folder

    variant("missing-fmu")
    (paths["missing-fmu"] / "FlexibleLinkPlant.fmu").unlink()
    variant("unknown-connector", text.replace('endConnector="y"', 'endConnector="yy"'))
    variant("unknown-variable", text.replace('endConnector="y"', 'endConnector="yy"').replace(
        '<ssd:Connector name="y" kind="input">', '<ssd:Connector name="yy" kind="input">'))
    variant("unknown-parameter", text.replace('<ssv:Parameter name="law">',
                                              '<ssv:Parameter name="nope">'))
    variant("malformed", text[:len(text) // 2])
    return paths


BAD_INPUTS = {
    # case: (input, extra arguments, words the one line must contain)
    "missing FMU": ("missing-fmu", [], ["component 'plant'", "FlexibleLinkPlant.fmu", "not found"]),
    "connection to an undeclared connector": ("unknown-connector", [], ["controller.yy"]),
    "connection to a variable the FMU lacks": ("unknown-variable", [],
                                               ["controller.yy", "has no variable 'yy'"]),
    "unknown parameter in the .ssd": ("unknown-parameter", [],
                                      ["controller.nope", "has no variable 'nope'"]),
    "unknown parameter in --set": ("archive", ["--set", "plant.nope=1"],
                                   ["plant.nope", "has no variable 'nope'"]),
    "malformed .ssd": ("malformed", [], ["SystemStructure.ssd, line", "malformed XML"]),
    "step larger than the stop time": ("archive", ["--step", "1", "--stop-time", "0.5"],
                                       ["step size 1.0", "larger than the simulated time 0.5"]),
    "unknown component in --set": ("archive", ["--set", "robot.m_tip=1"],
                                   ["robot.m_tip", "unknown component 'robot'"]),
    "no such file": ("nowhere", [], ["no such file"]),
    "step multiple 0": ("archive", ["--component-step", "controller=0"],
                        ["--component-step controller=0", "positive integer"]),
    "infinite stop time": ("archive", ["--stop-time", "inf"], ["stop time inf"]),
}


@pytest.mark.parametrize("case", list(BAD_INPUTS))
def test_bad_input_is_one_line_on_stderr(cli_inputs: dict[str, Path], tmp_path: Path,
                                         case: str) -> None:
    source, extra, words = BAD_INPUTS[case]
    path = cli_inputs.get(source, tmp_path / "nowhere.ssp")
    output = tmp_path / "out.csv"
    completed = flexcosim_run([str(path), *extra, "--output", str(output)], cli_inputs["cache"])
    lines = completed.stderr.splitlines()
    assert completed.returncode == 1, completed.stderr
    assert len(lines) == 1, completed.stderr
    assert lines[0].startswith("flexcosim run: error: ")
    for word in words:
        assert word in lines[0], lines[0]
    assert not output.exists()  # refused before running, nothing written


def test_bad_connection_and_parameter_through_the_system_api(fmus: dict[str, Path]) -> None:
    """What the SSP reader catches for files, the master catches for systems built in code."""
    system = example1(fmus)
    system.connect("plant.theta", "reference.nope")
    with pytest.raises(SystemDefinitionError, match=r"ReferenceGenerator.fmu \('reference'\) has "
                                                    r"no variable 'nope'"):
        Master(system).run()
    system = example1(fmus)
    system.set_parameter("plant.nope", 1.0)
    with pytest.raises(SystemDefinitionError, match=r"parameter 'plant\.nope': FlexibleLinkPlant"):
        Master(system).run()
    system = example1(fmus)
    system.components["controller"].step_multiple = 0
    with pytest.raises(SystemDefinitionError, match="step_multiple 0"):
        Master(system)


# --------------------------------------------------------------------------------------------
# 5. A run that fails mid-way
# --------------------------------------------------------------------------------------------

#: The observer's disturbance estimate starts at 1e308 (Omega_hat0 declares no bound; the
#: reference's parameters are bounded so that it cannot overflow): the controller's u becomes
#: NaN at 0.06 s (measured, under both algorithms).
EXPLODING_CONTROLLER = {"law": 2, "Omega_hat0": 1e308}


@pytest.mark.parametrize("algorithm, component, call, variable", [
    # both: the master's check of the recorded values stops at the controller's u, where the
    # NaN appears (the FMUs check their inputs when they step, and the plant would fail the
    # next doStep: the run ends before)
    ("gauss-seidel", "controller", "output check", "u = nan"),
    ("jacobi", "controller", "output check", "u = nan"),
])
def test_failure_mid_way_names_component_call_and_time(fmus: dict[str, Path], algorithm: str,
                                                       component: str, call: str,
                                                       variable: str) -> None:
    step = 1e-3
    system = example1(fmus, step=step, stop=3.0)
    system.components["controller"].parameters.update(EXPLODING_CONTROLLER)
    result = Master(system, algorithm=algorithm).run()
    error = result.error
    assert not result.ok and error is not None
    assert (error.component, error.call) == (component, call)
    assert 0.05 < error.time < 0.1
    message = str(error)
    assert message.startswith(f"{component}: {call} failed at t = {error.time:.9g} s")
    assert variable in message
    # the rows up to the last complete communication point before the failure
    data = result.data
    assert len(data) == round(error.time / step)
    assert data["time"][-1] == (len(data) - 1) * step
    assert data["time"][-1] < error.time
    assert all(np.all(np.isfinite(data[name])) for name in data.dtype.names)
    assert result.n_steps == 3000


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_failure_mid_way_through_the_cli_keeps_the_csv(cli_inputs: dict[str, Path], tmp_path: Path,
                                                       algorithm: str) -> None:
    """Exit status 1, not a crash (status 139 when pythonfmu's fmi2Fatal and the master's
    teardown released the objects twice, see test_failed_instances_are_freed_without_harm).
    One line on stderr: the FMU's own
    print of the message (fmu_glue writes it to stderr for hosts that do not log) is held
    back, the master's error carries it."""
    output = tmp_path / "failed.csv"
    args = [str(cli_inputs["archive"]), "--algorithm", algorithm, "--output", str(output)]
    for name, value in EXPLODING_CONTROLLER.items():
        args += ["--set", f"controller.{name}={value}"]
    completed = flexcosim_run(args, cli_inputs["cache"])
    assert completed.returncode == 1, completed.stderr
    lines = completed.stderr.splitlines()
    assert len(lines) == 1, completed.stderr
    match = re.fullmatch(r"flexcosim run: error: (\w+): (.+) failed at t = ([0-9.]+) s: .*"
                         r"\(the (\d+) rows recorded up to then are in (.+)\)", lines[0])
    assert match, lines[0]
    assert match.group(1) == "controller"
    assert Path(match.group(5)) == output
    rows = read_csv(output)
    assert len(rows) == int(match.group(4)) > 50
    assert rows["time"][-1] < float(match.group(3))


FAILED_RUNS_THEN_GC = f"CONNECTIONS = {EXAMPLE1_CONNECTIONS!r}\n" + """
import gc, sys
from flexcosim.master.execution import Master
from flexcosim.system.model import System
fmus = dict(arg.split("=", 1) for arg in sys.argv[1:])
system = System("failing")
system.add_component("reference", fmus["reference"], {"shape": 2, "t_start": 1.0})
system.add_component("controller", fmus["controller"], {"law": 2, "Omega_hat0": 1e308})
system.add_component("plant", fmus["plant"])
for start, end in CONNECTIONS:
    system.connect(start, end)
for _ in range(3):
    result = Master(system, 1e-3, "gauss-seidel", record=["plant.theta"]).run(1.1)
    # an observer started at 1e308 (no declared bound) makes a NaN torque; only theta is
    # recorded, so it reaches the plant and the controller (through tau_applied), whose doStep
    # input check raises: fmi2Error from the patched pythonfmu
    assert result.error is not None and result.error.call == "fmi2DoStep", result.error
    del result
    gc.collect()
print("clean")
"""


def test_failed_instances_are_freed_without_harm(fmus: dict[str, Path]) -> None:
    """Three runs in a row that end on an FMU error, then gc.collect(). pythonfmu 0.7.0 as
    shipped released an instance's Python objects when a call failed (fmi2Fatal) and again in
    fmi2FreeInstance: this script then crashed in gc.collect() 7 times out of 8 (measured,
    SIGSEGV) unless the master called nothing after the failure. The build's patch
    (flexcosim.packaging.pythonfmu_patch) makes the failure an fmi2Error with the objects intact, and
    the master frees the failed instance (fmi2FreeInstance only). In a subprocess, so that a
    regression cannot take the test session down."""
    completed = subprocess.run(
        [sys.executable, "-c", FAILED_RUNS_THEN_GC, *(f"{k}={v}" for k, v in fmus.items())],
        cwd=REPO_ROOT, capture_output=True, text=True, timeout=300)
    assert completed.returncode == 0, (completed.returncode, completed.stderr[-2000:])
    assert completed.stdout.strip() == "clean"


def _recorded_teardown(instance) -> list[str]:
    """The teardown calls ``instance`` makes to its (real) FMU, recorded as they pass."""
    calls: list[str] = []
    for name in ("fmi2Terminate", "fmi2FreeInstance"):
        function = instance._functions[name]
        instance._functions[name] = lambda c, f=function, n=name: (calls.append(n), f(c))[1]
    return calls


def test_after_fmi2error_the_instance_is_only_freed(fmus: dict[str, Path]) -> None:
    """FMI 2.0 (2.1.3): after fmi2Error only fmi2FreeInstance (or fmi2Reset) may follow; the
    master once called fmi2Terminate first. A healthy instance is terminated, then freed."""
    from flexcosim.master.fmu_instance import CosimError, FmuCache, FmuInstance
    from flexcosim.system.model import Component

    cache = FmuCache()
    healthy = FmuInstance(Component("ok", fmus["plant"]), cache)
    failing = FmuInstance(Component("bad", fmus["plant"]), cache)
    healthy_calls, failing_calls = _recorded_teardown(healthy), _recorded_teardown(failing)
    try:
        for instance in (healthy, failing):
            instance.instantiate(0.0, 1.0)
            instance.enter_initialization_mode()
        failing.set_start_value("tau_min", 20.0)  # tau_min < tau_max fails at initialisation
        with pytest.raises(CosimError, match=r"fmi2Error: .*tau_min < tau_max"):
            failing.exit_initialization_mode()
            failing.get_real(["theta"])
        healthy.exit_initialization_mode()
        assert failing.failed and not failing.fatal and not healthy.failed
    finally:
        healthy.terminate()
        failing.terminate()
        cache.cleanup()
    assert healthy_calls == ["fmi2Terminate", "fmi2FreeInstance"]
    assert failing_calls == ["fmi2FreeInstance"]


# --------------------------------------------------------------------------------------------
# 6. Time is an integer counter
# --------------------------------------------------------------------------------------------

@pytest.mark.parametrize("start", [0.0, 0.3])
def test_stop_time_between_communication_points(fmus: dict[str, Path], start: float) -> None:
    """Stop 1.0025 s after the start with h = 1 ms: 1002 full steps and a 0.5 ms last step,
    1003 steps, 1004 rows; row k at exactly t0 + k h, the last at exactly the stop time."""
    step = 1e-3
    system = example1(fmus, step=step)
    system.start_time = start
    result = Master(system, algorithm="gauss-seidel", record=["plant.theta"]).run(
        stop_time=start + 1.0025)
    assert result.ok, result.error
    times = result.data["time"]
    assert result.n_steps == 1003 and len(times) == 1004
    assert times[-1] == start + 1.0025
    assert all(times[k] == start + k * step for k in range(1003))
    # with an output interval: every 5th point, and the stop time
    result = Master(system, algorithm="jacobi", record=["plant.theta"],
                    output_interval=5 * step).run(stop_time=start + 1.0025)
    times = result.data["time"]
    assert len(times) == 202 and times[-1] == start + 1.0025
    assert all(times[j] == start + 5 * j * step for j in range(201))


def test_no_drift_over_100000_steps(fmus: dict[str, Path]) -> None:
    """The reference generator alone, 100000 steps of 1 ms from t0 = 0.3 s: every row at
    exactly t0 + k h, the last at exactly 100.3 s, and the FMU saw those times too (r =
    sin t bit for bit). A master summing the steps would be 1.1e-10 s off by then (measured).
    """
    t0, step, n_steps = 0.3, 1e-3, 100_000
    system = System("reference")
    system.add_component("reference", fmus["reference"])
    system.start_time = t0
    result = Master(system, step_size=step, algorithm="jacobi").run(stop_time=t0 + n_steps * step)
    assert result.ok, result.error
    assert result.n_steps == n_steps
    times = result.data["time"]
    assert np.array_equal(times, t0 + np.arange(n_steps + 1) * step)
    assert times[-1] == 100.3
    assert all(r == math.sin(t) for r, t in zip(result.data["reference.r"], times))
    summed = t0
    for _ in range(n_steps):
        summed += step
    assert abs(summed - times[-1]) > 1e-11  # what the counter avoids


# --------------------------------------------------------------------------------------------
# The CSV written by `flexcosim run`
# --------------------------------------------------------------------------------------------

def test_cli_csv_follows_interfaces_md_and_fmpy_reads_it(cli_inputs: dict[str, Path],
                                                         fmus: dict[str, Path],
                                                         tmp_path: Path) -> None:
    """A quoted header, time first, component.variable columns; FMPy's reader reads it back
    to the same values as an in-process run (full precision: repr of each double)."""
    from fmpy.util import read_csv as fmpy_read_csv

    output = tmp_path / "run.csv"
    completed = flexcosim_run([str(cli_inputs["archive"]), "--stop-time", "0.05",
                               "--algorithm", "gauss-seidel", "--output", str(output)],
                              cli_inputs["cache"])
    assert completed.returncode == 0, completed.stderr
    assert completed.stderr == ""
    header = output.read_text().splitlines()[0].split(",")
    assert all(re.fullmatch(r'"[^"]+"', name) for name in header)
    names = [name.strip('"') for name in header]
    assert names[0] == "time"
    assert all(re.fullmatch(r"(reference|controller|plant)\.\w+", name) for name in names[1:])
    assert {"plant.theta", "controller.u", "reference.r"} <= set(names)

    theirs = fmpy_read_csv(str(output))
    assert list(theirs.dtype.names) == names
    ours = Master(example1(fmus, law=2, step=1e-3, stop=0.05), algorithm="gauss-seidel").run().data
    assert len(theirs) == len(ours) == 51
    for name in names:
        assert np.array_equal(theirs[name], ours[name]), name
