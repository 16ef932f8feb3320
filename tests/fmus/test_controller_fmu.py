"""NesoAtsmcController.fmu through real FMI hosts: closed loops with the real plant FMU.

Every check loads the built FMUs (conftest's ``built``) and drives them through FMI: FMPy's
FMU2Slave by hand (tests/fmu_driver.DrivenFmu) and libcosim. No mocks, and no master of
orchestrator/: the loops are written out here so that what they check is the FMUs alone.

The FMUs are used as they are: their defaults are the paper's Example 1 (plant: disturbance
0.1 cos t + 0.3 sin theta, saturation [-10.5, 10] N m, theta(0) = theta'(0) = 1; controller:
Table 1 with lambda = 2, see neso_atsmc_laws), r = sin t, one communication step h = 1 ms.

Initialisation, as every FMI master does it (flexcosim/master/execution.py, libcosim): the connected
inputs of the controller are set in initialisation mode from the plant's outputs at t0, so
that the controller starts its observer at x1_hat(0) = y(0) = theta(0). (A host that skips it
leaves y at its start value 0 while theta(0) = 1: measured, law 1 then commands |u| up to
950 N m in the first steps and law 4 diverges.)

Where the numbers come from: "measured" values are those of these very loops with the
current defaults at the time of writing; they agree with the pure-model runs of the same
loop quoted in docs/controller.md (law 1 RMS e = 2.0e-5, law 2 8.7e-5 rad). The
bounds are the measured value times about 1.5 (as in test_controller_pure), so that a
regression shows at once, and never above the project's tracking goal (RMS e < 5e-3 rad).
"""

from __future__ import annotations

import math
import subprocess
import sys
from functools import cache
from pathlib import Path

import numpy as np
import pytest
from fmu_driver import DrivenFmu

STEP = 1e-3
TAU_MIN, TAU_MAX = -10.5, 10.0  # the plant's default saturation (Example 1, eq. 41)
CONTROLLER_INPUTS = ("y", "r", "dr", "ddr", "tau_applied")
CONTROLLER_OUTPUTS = ("u", "e", "s", "x1_hat", "x2_hat", "Omega_hat", "theta_hat")


def reference(t: float) -> tuple[float, float, float]:
    """r = sin t and its derivatives (Example 1)."""
    return math.sin(t), math.cos(t), -math.sin(t)


def open_loop(built: Path, law: int, plant_start: dict | None = None,
              controller_start: dict | None = None,
              inputs_in_initialisation: bool = True) -> tuple[DrivenFmu, DrivenFmu]:
    """Plant and controller instances, the controller's inputs set in initialisation mode
    from the plant's outputs at t = 0 and r(0) (see the module docstring), or not at all."""
    plant = DrivenFmu(built / "fmus" / "FlexibleLinkPlant.fmu", "plant", plant_start)
    theta, tau_applied = plant.get_many(["theta", "tau_applied"])
    r, dr, ddr = reference(0.0)
    start = {"law": law, **(controller_start or {})}
    if inputs_in_initialisation:
        start.update(y=theta, r=r, dr=dr, ddr=ddr, tau_applied=tau_applied)
    controller = DrivenFmu(built / "fmus" / "NesoAtsmcController.fmu", "controller", start)
    return plant, controller


def gauss_seidel_loop(built: Path, law: int, stop: float = 20.0, h: float = STEP,
                      inputs_in_initialisation: bool = True) -> dict:
    """The controller in the loop, zero delay: at each point t_k read plant theta and
    tau_applied, set the controller's y, r, dr, ddr, tau_applied, read u (direct
    feedthrough), set the plant's tau = u, read the plant's Omega and tau_applied for the
    record, then step both across [t_k, t_k + h]. Returns the series at the points t_k."""
    plant, controller = open_loop(built, law, inputs_in_initialisation=inputs_in_initialisation)
    c_in = [controller.vr[n] for n in CONTROLLER_INPUTS]
    c_out = [controller.vr[n] for n in ("u", "e", "Omega_hat")]
    p_feedback = [plant.vr[n] for n in ("theta", "tau_applied")]
    p_record = [plant.vr[n] for n in ("Omega", "tau_applied")]
    p_tau = [plant.vr["tau"]]
    n = round(stop / h)
    rows = np.empty((n, 6))
    for k in range(n):
        t = k * h
        theta, tau_applied = plant.fmu.getReal(p_feedback)
        controller.fmu.setReal(c_in, [theta, *reference(t), tau_applied])
        u, e, omega_hat = controller.fmu.getReal(c_out)
        plant.fmu.setReal(p_tau, [u])
        omega, tau_applied = plant.fmu.getReal(p_record)
        rows[k] = (t, e, u, omega_hat, omega, tau_applied)
        controller.step(t, h)
        plant.step(t, h)
    controller.close()
    plant.close()
    return dict(zip(("t", "e", "u", "Omega_hat", "Omega", "tau_applied"), rows.T))


def jacobi_loop(built: Path, law: int, stop: float, h: float = STEP,
                inputs_in_initialisation: bool = True) -> dict:
    """The loop as a Jacobi host runs it: at each t_k read every output (u from the inputs
    of t_(k-1)), then set every input, then step both. Without inputs in initialisation
    mode the host sets the controller's inputs once after exitInitializationMode, before it
    reads anything. Returns the series at the points t_k."""
    plant, controller = open_loop(built, law, inputs_in_initialisation=inputs_in_initialisation)
    c_in = [controller.vr[n] for n in CONTROLLER_INPUTS]
    c_out = [controller.vr[n] for n in ("u", "e", "x1_hat")]
    p_out = [plant.vr[n] for n in ("theta", "tau_applied")]
    p_tau = [plant.vr["tau"]]
    if not inputs_in_initialisation:
        theta, tau_applied = plant.fmu.getReal(p_out)
        controller.fmu.setReal(c_in, [theta, *reference(0.0), tau_applied])
    n = round(stop / h)
    rows = np.empty((n, 5))
    for k in range(n):
        t = k * h
        theta, tau_applied = plant.fmu.getReal(p_out)
        u, e, x1_hat = controller.fmu.getReal(c_out)
        controller.fmu.setReal(c_in, [theta, *reference(t), tau_applied])
        plant.fmu.setReal(p_tau, [u])
        rows[k] = (t, e, u, x1_hat, theta)
        controller.step(t, h)
        plant.step(t, h)
    controller.close()
    plant.close()
    return dict(zip(("t", "e", "u", "x1_hat", "theta"), rows.T))


@cache
def _example1(build_dir: str, law: int) -> dict:
    return gauss_seidel_loop(Path(build_dir), law)


def rms(values: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(values))))


def tail(run: dict, name: str, t_from: float = 5.0) -> np.ndarray:
    return run[name][run["t"] >= t_from]


# -- 1. Example 1 in closed loop with the plant FMU ------------------------------------------------

#: Laws 1 and 2 over 5-20 s: RMS e [rad] and RMS (Omega_hat - Omega) [rad/s2], (bound, measured).
PAPER_LAW_BOUNDS = {
    1: {"rms_e": (3.0e-5, 2.02e-5), "rms_omega_error": (2.2, 1.45)},
    2: {"rms_e": (1.3e-4, 8.70e-5), "rms_omega_error": (0.56, 0.374)},
}


@pytest.mark.parametrize("law", [1, 2])
def test_paper_laws_track_example1_with_the_plant_fmu(built: Path, law: int) -> None:
    """Laws 1 (ATSMC, eq. 17) and 2 (chattering-free integral ATSMC, eq. 28) on Example 1,
    20 s at 1 ms, zero-delay loop through FMI.

    - RMS e over 5-20 s below the goal of 5e-3 rad and below the bound of PAPER_LAW_BOUNDS
      (measured 2.02e-5 and 8.70e-5 rad, equal to the pure-model loop's 2.0e-5 and 8.7e-5).
    - tau_applied within the saturation [-10.5, 10] N m at every point (it is the plant's
      output after saturation; measured -5.6..5.0 N m for law 1, -1.2..6.1 for law 2: neither
      law reaches the saturation).
    - RMS of Omega_hat - Omega over 5-20 s below the bound (measured 1.45 rad/s2 for law 1,
      0.374 for law 2). Omega is the plant's own lumped disturbance ddtheta - g0 tau_applied
      (the extended state the observer estimates), dominated by the flexible modes' reaction on
      the hub: its RMS over 5-20 s is 11.7 rad/s2 under law 1 (whose switching u excites the
      modes) and 3.30 under law 2. The error is what the observer, with its poles at
      -1/delta = -200 rad/s, cannot follow of that fast content: about 12 % and 11 % of it.
    """
    run = _example1(str(built), law)
    bounds = PAPER_LAW_BOUNDS[law]
    assert np.all(np.isfinite(np.column_stack(list(run.values()))))
    rms_e = rms(tail(run, "e"))
    assert rms_e < 5e-3, f"law {law}: RMS e = {rms_e:.3g} rad"
    assert rms_e < bounds["rms_e"][0], f"law {law}: RMS e = {rms_e:.3g} rad"
    assert np.all(run["tau_applied"] >= TAU_MIN) and np.all(run["tau_applied"] <= TAU_MAX)
    omega_error = rms(tail(run, "Omega_hat") - tail(run, "Omega"))
    assert omega_error < bounds["rms_omega_error"][0], (
        f"law {law}: RMS(Omega_hat - Omega) = {omega_error:.3g} rad/s2 "
        f"(RMS Omega = {rms(tail(run, 'Omega')):.3g})")


#: Laws 3-5 over 5-20 s: RMS e and max |e| [rad], and max |u| over the run [N m]:
#: (bound, measured). Both start 1 rad off r (theta(0) = 1, r(0) = 0): law 4 commands
#: wc^2 e / g0 = 40 N m at t = 0 and |u| up to 64 N m, saturated until t = 0.22 s; law 5's PID
#: starts at pid_kp e = 30 N m, its largest |u|.
OTHER_LAW_BOUNDS = {
    3: {"rms_e": (3.3e-4, 2.16e-4), "max_e": (7.0e-4, 4.61e-4), "max_u": (1.5, 1.0)},
    4: {"rms_e": (6.9e-3, 4.57e-3), "max_e": (1.4e-2, 9.21e-3), "max_u": (95.0, 63.6)},
    5: {"rms_e": (2.5e-2, 1.66e-2), "max_e": (8.4e-2, 5.58e-2), "max_u": (45.0, 30.0)},
}


@pytest.mark.parametrize("law", [3, 4, 5])
def test_comparison_laws_stay_bounded_and_track(built: Path, law: int) -> None:
    """Laws 3 (adaptive super-twisting TSMC, reconstructed), 4 (linear ADRC) and 5 (PID),
    the same loop, once each: every value finite, tau_applied within the saturation, |u| and
    the tracking error after 5 s bounded (OTHER_LAW_BOUNDS: measured values x 1.5). The
    measured RMS e agree with docs/controller.md (law 3: 2.2e-4, law 4: 4.6e-3 rad);
    the PID, without feedforward or disturbance estimate, tracks within 0.06 rad."""
    run = _example1(str(built), law)
    bounds = OTHER_LAW_BOUNDS[law]
    assert np.all(np.isfinite(np.column_stack(list(run.values()))))
    assert np.all(run["tau_applied"] >= TAU_MIN) and np.all(run["tau_applied"] <= TAU_MAX)
    measured = {
        "rms_e": rms(tail(run, "e")),
        "max_e": float(np.max(np.abs(tail(run, "e")))),
        "max_u": float(np.max(np.abs(run["u"]))),
    }
    for name, value in measured.items():
        assert value < bounds[name][0], f"law {law}: {name} = {value:.3g}, bound {bounds[name][0]}"


# -- 2. libcosim gives the same trajectory --------------------------------------------------------

JACOBI_STOP = 10.0
JACOBI_RECORD_CONTROLLER = ("u", "e", "x2_hat", "Omega_hat")
JACOBI_RECORD_PLANT = ("theta", "tau_applied")


def jacobi_hand_loop(built: Path, law: int, stop: float, h: float = STEP) -> np.ndarray:
    """libcosim's fixed-step algorithm written out with FMPy: step every FMU across
    [t_k, t_k + h], read every output at t_k + h (the row recorded), then set every input
    from them. The controller's u at t_k + h is thus computed from y(t_k), r(t_k): the one-step
    delay through the feedthrough that a Jacobi master adds."""
    plant, controller = open_loop(built, law)
    c_in = [controller.vr[n] for n in CONTROLLER_INPUTS]
    c_out = [controller.vr[n] for n in JACOBI_RECORD_CONTROLLER]
    p_out = [plant.vr[n] for n in JACOBI_RECORD_PLANT]
    p_tau = [plant.vr["tau"]]
    plant.fmu.setReal(p_tau, [controller.get("u")])
    n = round(stop / h)
    rows = np.empty((n, len(c_out) + len(p_out)))
    for k in range(n):
        controller.step(k * h, h)
        plant.step(k * h, h)
        c_values = controller.fmu.getReal(c_out)
        theta, tau_applied = p_values = plant.fmu.getReal(p_out)
        rows[k] = (*c_values, *p_values)
        controller.fmu.setReal(c_in, [theta, *reference((k + 1) * h), tau_applied])
        plant.fmu.setReal(p_tau, [c_values[0]])
    controller.close()
    plant.close()
    return rows


def libcosim_loop(built: Path, law: int, stop: float, h: float = STEP) -> np.ndarray:
    """The same closed loop in libcosim (OSP's C++ master, fixed-step = Jacobi): reference,
    controller and plant FMUs, five connections, law set as an initial value; the rows are
    the last-value observer's values after each step, in jacobi_hand_loop's columns. r comes
    from ReferenceGenerator.fmu (its default is r = sin t, exact: 0 + 1 sin(1 t + 0))."""
    pytest.importorskip("libcosimpy")  # in the test extra; not in fmu-tests
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.WARNING)
    execution = CosimExecution.from_step_size(step_size=round(h * 1e9))
    index, refs = {}, {}
    for name, fmu in (("reference", "ReferenceGenerator"), ("controller", "NesoAtsmcController"),
                      ("plant", "FlexibleLinkPlant")):
        path = built / "fmus" / f"{fmu}.fmu"
        index[name] = execution.add_local_slave(CosimLocalSlave(fmu_path=str(path), instance_name=name))
        refs[name] = {v.name.decode(): v.reference for v in execution.slave_variables(index[name])}

    def connect(source: str, output: str, target: str, input_: str) -> None:
        status = execution.connect_real_variables(index[source], refs[source][output],
                                                  index[target], refs[target][input_])
        assert status == 0, f"{source}.{output} -> {target}.{input_}"  # libcosimc: 0 = success

    for name in ("r", "dr", "ddr"):
        connect("reference", name, "controller", name)
    connect("plant", "theta", "controller", "y")
    connect("plant", "tau_applied", "controller", "tau_applied")
    connect("controller", "u", "plant", "tau")
    assert execution.integer_initial_value(index["controller"], refs["controller"]["law"], law)
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    c_out = [refs["controller"][n] for n in JACOBI_RECORD_CONTROLLER]
    p_out = [refs["plant"][n] for n in JACOBI_RECORD_PLANT]
    n = round(stop / h)
    rows = np.empty((n, len(c_out) + len(p_out)))
    for k in range(n):
        assert execution.step()
        rows[k, :len(c_out)] = observer.last_real_values(index["controller"], c_out)
        rows[k, len(c_out):] = observer.last_real_values(index["plant"], p_out)
    return rows


def test_libcosim_runs_the_closed_loop_as_the_jacobi_hand_loop(built: Path) -> None:
    """Law 2, 10 s at 1 ms: libcosim and the Jacobi hand loop agree to 1e-9 in u, e,
    x2_hat, Omega_hat, theta and tau_applied at every one of the 10 000 points (measured
    4e-12: the same binaries and the same exchange order, so only the hosts' time arithmetic
    differs, t = k h in integer nanoseconds against doubles). The Jacobi loop still tracks:
    RMS e over 5-10 s below 2.6e-3 rad (measured 1.75e-3, twenty times law 2's zero-delay
    8.7e-5: the one-step delay). Law 1 is not used: its switching u diverges through that
    delay at 1 ms (a documented finding)."""
    hand = jacobi_hand_loop(built, 2, JACOBI_STOP)
    cosim = libcosim_loop(built, 2, JACOBI_STOP)
    assert np.all(np.isfinite(hand))
    scale = np.maximum(1.0, np.max(np.abs(hand), axis=0))
    worst = np.max(np.abs(cosim - hand), axis=0) / scale
    names = (*JACOBI_RECORD_CONTROLLER, *JACOBI_RECORD_PLANT)
    assert np.all(worst < 1e-9), dict(zip(names, worst))
    e = hand[:, names.index("e")]
    t_e = np.arange(len(e)) * STEP  # row k: e of y(t_k), r(t_k), read after the step
    assert rms(e[t_e >= 5.0]) < 2.6e-3


# -- 3. Sampled-data semantics through FMI ---------------------------------------------------------

def _inputs_at(k: int) -> list[float]:
    """A plausible input sequence: y lags r = sin t by 2 mrad and carries a small ripple."""
    t = k * STEP
    y = math.sin(t - 0.002) + 1e-4 * math.sin(50.0 * t)
    return [y, *reference(t), 0.3 * math.cos(t)]


def _controller(built: Path, law: int) -> DrivenFmu:
    start = dict(zip(CONTROLLER_INPUTS, _inputs_at(0)))
    return DrivenFmu(built / "fmus" / "NesoAtsmcController.fmu", "controller", {"law": law, **start})


def _drive(fmu: DrivenFmu, k_from: int, k_to: int) -> None:
    vr = [fmu.vr[n] for n in CONTROLLER_INPUTS]
    for k in range(k_from, k_to):
        fmu.fmu.setReal(vr, _inputs_at(k))
        fmu.get("u")
        fmu.step(k * STEP, STEP)


@pytest.mark.parametrize("law", [1, 2, 3, 4, 5])
def test_outputs_are_a_function_of_the_inputs_and_the_state(built: Path, law: int) -> None:
    """At a communication point (here t = 0.5 s, after 500 steps of a tracking-like input):
    reading the outputs twice gives the same values; setting y changes u (and e by exactly
    the change of y) at the same point, without a doStep (direct feedthrough); setting y back
    gives the first values again, bit for bit; and from a restored FMU state, doStep with the
    same inputs reproduces the next point's outputs bit for bit (also through serialisation)."""
    fmu = _controller(built, law)
    vr_in = [fmu.vr[n] for n in CONTROLLER_INPUTS]
    vr_out = [fmu.vr[n] for n in CONTROLLER_OUTPUTS]
    k = 500
    _drive(fmu, 0, k)
    inputs = _inputs_at(k)
    saved = fmu.fmu.getFMUstate()
    fmu.fmu.setReal(vr_in, inputs)
    first = fmu.fmu.getReal(vr_out)
    assert fmu.fmu.getReal(vr_out) == first
    assert fmu.get("u") == first[0]

    dy = 1e-3
    fmu.set("y", inputs[0] + dy)
    moved = fmu.fmu.getReal(vr_out)
    assert moved[0] != first[0]
    assert moved[1] - first[1] == pytest.approx(dy, abs=1e-15)
    fmu.set("y", inputs[0])
    assert fmu.fmu.getReal(vr_out) == first

    def next_outputs() -> list[float]:
        fmu.step(k * STEP, STEP)
        fmu.fmu.setReal(vr_in, _inputs_at(k + 1))
        return fmu.fmu.getReal(vr_out)

    after = next_outputs()
    assert after != first
    fmu.fmu.setFMUstate(saved)
    fmu.fmu.setReal(vr_in, inputs)
    assert fmu.fmu.getReal(vr_out) == first
    assert next_outputs() == after
    serialized = fmu.fmu.serializeFMUstate(saved)
    restored = fmu.fmu.deSerializeFMUstate(serialized)
    fmu.fmu.setFMUstate(restored)
    fmu.fmu.setReal(vr_in, inputs)
    assert fmu.fmu.getReal(vr_out) == first
    assert next_outputs() == after
    fmu.fmu.freeFMUstate(saved)
    fmu.fmu.freeFMUstate(restored)
    fmu.close()


@pytest.mark.parametrize("law", [1, 2])
def test_reading_outputs_never_changes_the_step(built: Path, law: int) -> None:
    """FMI 2.0: a getReal must not change what doStep computes. From one saved state at t_k,
    three ways into the same doStep with the same final inputs give bit-identical estimates:

    A. set the inputs, read u, step;
    B. set y' = y + 0.01 first, read u (a different value), set y back, step;
    C. set the inputs, read nothing, step.

    (Hosts read differently: ecos reads every output once after the step and again after
    writing the new inputs; libcosim once; our Gauss-Seidel exchange once, after writing.)"""
    fmu = _controller(built, law)
    vr_in = [fmu.vr[n] for n in CONTROLLER_INPUTS]
    estimates = [fmu.vr[n] for n in ("x1_hat", "x2_hat", "Omega_hat", "u", "s", "theta_hat")]
    k = 500
    _drive(fmu, 0, k)
    inputs = _inputs_at(k)
    saved = fmu.fmu.getFMUstate()

    def finish() -> list[float]:
        fmu.step(k * STEP, STEP)
        fmu.fmu.setReal(vr_in, _inputs_at(k + 1))
        return fmu.fmu.getReal(estimates)

    fmu.fmu.setReal(vr_in, inputs)
    u_a = fmu.get("u")
    a = finish()
    fmu.fmu.setFMUstate(saved)
    fmu.fmu.setReal(vr_in, [inputs[0] + 0.01, *inputs[1:]])
    u_b = fmu.get("u")
    fmu.fmu.setReal(vr_in, inputs)
    b = finish()
    fmu.fmu.setFMUstate(saved)
    fmu.fmu.setReal(vr_in, inputs)
    c = finish()
    fmu.fmu.freeFMUstate(saved)
    fmu.close()
    assert abs(u_b - u_a) > 1e-3  # the intermediate read really saw another u
    assert a == b == c


# -- 4. Law 2's u is continuous, law 1's switches ---------------------------------------------------

def _largest_step_change(built: Path, law: int, h: float, stop: float = 2.0) -> float:
    u = gauss_seidel_loop(built, law, stop=stop, h=h)["u"]
    return float(np.max(np.abs(np.diff(u))))


def test_law2_u_is_continuous_and_law1_u_switches(built: Path) -> None:
    """Example 1's zero-delay loop for 2 s at h = 1 ms and 0.25 ms, largest |u(t_k+1) - u(t_k)|.

    Law 2 (u is the integrated state u_s plus the Lipschitz u_eq): the largest change scales
    with h, max |du| <= h max |u'|. Measured 0.755 N m at 1 ms and 0.201 at 0.25 ms (ratio
    0.27, the ideal is 0.25, both at t = 0.752 s); asserted: below 1.0 N m at 1 ms and a
    ratio below 0.35.
    Law 1 switches: across a sign change of s its u jumps by about 2 (theta_hat + K |s|^z) /
    (lambda g0) >= 2 theta_hat(0) / (lambda g0) = 0.50 N m at any h (theta_hat never
    decreases from 5; the continuous terms change by O(h) only). Measured 2.56 and 2.31 N m
    (ratio 0.90); asserted: above 0.5 N m at both steps and a ratio above 0.7.
    """
    law2 = [_largest_step_change(built, 2, h) for h in (STEP, STEP / 4)]
    law1 = [_largest_step_change(built, 1, h) for h in (STEP, STEP / 4)]
    assert law2[0] < 1.0 and law2[1] / law2[0] < 0.35, law2
    lower = 2.0 * 5.0 / (2.0 * 9.970)
    assert min(law1) > lower and law1[1] / law1[0] > 0.7, law1


# -- the start does not depend on the host ---------------------------------------------------

@pytest.mark.parametrize("law", [1, 2])
@pytest.mark.parametrize("loop", [gauss_seidel_loop, jacobi_loop])
def test_start_does_not_depend_on_when_the_host_sets_the_inputs(built: Path, loop, law: int) -> None:
    """Example 1 for 2 s through FMPy's low-level API: the controller's inputs set in
    initialisation mode, or only after exitInitializationMode and before the first doStep,
    give bit-identical runs (the observer and the law start from the inputs at the first
    doStep). Starting from the inputs at exitInitializationMode instead, the second order
    would start x1_hat from y = 0 while the hub is at 1 rad."""
    in_initialisation = loop(built, law, stop=2.0, inputs_in_initialisation=True)
    after = loop(built, law, stop=2.0, inputs_in_initialisation=False)
    for name, values in in_initialisation.items():
        assert np.array_equal(values, after[name]), name


# -- archives in a host that ignores parameter bindings: FMPy's simulate_ssp -----------------

def _simulate_ssp_and_ours(archive: Path, tmp_path: Path, stop: float = 5.0) -> tuple:
    """simulate_ssp's run and our master's Jacobi run of ``archive`` at 1 ms. simulate_ssp
    stamps row t with the values after the step from t: its row k is compared with our k + 1."""
    from fmpy.ssp.simulation import simulate_ssp

    theirs = simulate_ssp(str(archive), stop_time=stop, step_size=STEP)
    ours = _ours_jacobi(archive, tmp_path, stop)
    n = len(theirs)
    return theirs, ours[1:n + 1]


def _ours_jacobi(archive: Path, tmp_path: Path, stop: float) -> np.ndarray:
    """Our master's Jacobi run of ``archive`` at 1 ms (``flexcosim run``), rows t_k = k h."""
    csv_path = tmp_path / f"{archive.stem}-ours.csv"
    subprocess.run([sys.executable, "-m", "flexcosim", "run", str(archive), "--stop-time",
                    str(stop), "--step", str(STEP), "--algorithm", "jacobi", "--output",
                    str(csv_path)], check=True, capture_output=True, cwd=Path(__file__).parents[2])
    return np.genfromtxt(csv_path, delimiter=",", names=True, deletechars="")


def _zero_start_variant(built: Path, name: str, tmp_path: Path) -> Path:
    """The archive with the plant at rest at 0 and the observer's initial estimates 0: the
    zeros simulate_ssp feeds every input at its first step are then the true values."""
    from flexcosim.packaging.fmus import with_start_values
    from flexcosim.system.ssp import read_system, write_ssp

    system = read_system(built / "ssp" / name)
    system.components["plant"].parameters.update(theta0=0.0, dtheta0=0.0)
    system.components["controller"].parameters.update(x2_hat0=0.0, Omega_hat0=0.0)
    for component in system.components.values():
        component.fmu = with_start_values(component.fmu, tmp_path / "copies" / name / component.fmu.name,
                                          component.parameters)
    return write_ssp(system, tmp_path / name)


def test_simulate_ssp_runs_the_archive_law_and_gains(built: Path, tmp_path: Path) -> None:
    """simulate_ssp applies no parameter binding; the archive's FMU copies start from the
    archive's values, so it runs law 2 with Example 1's gains: after 1 s its hub angle agrees
    with our master's Jacobi run within 2e-4 rad (measured 6.6e-5), while the law-1 archive
    stays 1e-3 rad or more away from that run. Example 1 is started at rest at 0 here:
    simulate_ssp feeds 0 to every input at its first step, so on the shipped archives (hub at
    1 rad) the controller starts from y = 0, and law 2 then winds up and diverges."""
    law2, ours = _simulate_ssp_and_ours(_zero_start_variant(built, "example1-cf-atsmc.ssp",
                                                            tmp_path), tmp_path)
    law1, _ = _simulate_ssp_and_ours(_zero_start_variant(built, "example1-atsmc.ssp", tmp_path),
                                     tmp_path)
    after = law2["time"] >= 1.0
    assert np.max(np.abs(law2["plant.theta"] - ours["plant.theta"])[after]) <= 2e-4
    assert np.max(np.abs(law1["plant.theta"] - ours["plant.theta"])[after]) >= 1e-3


def test_simulate_ssp_runs_the_shipped_law_1_archive(built: Path, tmp_path: Path) -> None:
    """example1-atsmc.ssp as shipped: after 3 s simulate_ssp's hub angle is within 2e-2 rad of
    our Jacobi run (measured 8.9e-3: law 1 chatters under Jacobi, and simulate_ssp's first
    step feeds y = 0 while the hub is at 1 rad)."""
    theirs, ours = _simulate_ssp_and_ours(built / "ssp" / "example1-atsmc.ssp", tmp_path)
    after = theirs["time"] >= 3.0
    assert np.max(np.abs(theirs["plant.theta"] - ours["plant.theta"])[after]) <= 2e-2


@pytest.mark.parametrize("name", [f"example{n}-{law}-robust.ssp" for n in (1, 2)
                                  for law in ("atsmc", "cf-atsmc")])
def test_simulate_ssp_runs_the_robust_archives_as_shipped(built: Path, name: str) -> None:
    """simulate_ssp couples by Jacobi and feeds every input 0 at its first step (the hub at
    1 rad, 0.5 rad in Example 2): the robust archives pair the late torque, predict the held
    inputs and restart after that first y, and track: RMS e over 5-10 s below 5e-3 rad
    (measured 2e-5 to 1e-4; the paper's law 2 diverges there). The native twins are used
    when built (bit-identical: tests/fmus/test_native_fmus.py)."""
    from fmpy.ssp.simulation import simulate_ssp

    native = built / "ssp" / "native" / name
    archive = native if native.exists() else built / "ssp" / name
    result = simulate_ssp(str(archive), stop_time=10.0, step_size=STEP)
    after = result["time"] >= 5.0
    error = (result["plant.theta"] - result["reference.r"])[after]
    assert float(np.sqrt(np.mean(error ** 2))) < 5e-3


def test_archive_fmu_copies_start_from_the_archive_values(built: Path, tmp_path: Path) -> None:
    """In every archive, each FMU copy's modelDescription.xml declares the archive's bound
    values as start values (read back exactly as the glue reads them)."""
    from fmpy import read_model_description

    from flexcosim.system.ssp import read_system

    for archive in sorted((built / "ssp").glob("*.ssp")):
        system = read_system(archive)
        for component in system.components.values():
            variables = {v.name: v for v in read_model_description(str(component.fmu)).modelVariables}
            for name, value in component.parameters.items():
                start = variables[name].start
                if variables[name].type == "Real":
                    assert float(start) == value, (archive.name, name)
                elif variables[name].type == "Boolean":
                    assert (start == "true") == value, (archive.name, name)
                else:
                    assert int(start) == value, (archive.name, name)


def test_fmucontainer_of_an_archive_runs_the_archive_system(built: Path, tmp_path: Path) -> None:
    """The FMU Manipulation Toolbox's fmucontainer ignores the archive's parameter sets; its
    container of example1-cf-atsmc.ssp, run 5 s in FMPy (in its own process), reproduces our
    master's Jacobi run of the archive: max |theta difference| <= 1e-12 rad (measured 3e-15),
    since the archive's FMU copies start from the archive's values (law 2, Example 1)."""
    import shutil

    fmucontainer = shutil.which("fmucontainer") or str(Path(sys.executable).parent / "fmucontainer")
    if not Path(fmucontainer).exists():
        pytest.skip("fmu-manipulation-toolbox is not installed")
    name = "example1-cf-atsmc.ssp"
    shutil.copy2(built / "ssp" / name, tmp_path / name)
    subprocess.run([fmucontainer, "-container", f"{name}:{STEP}", "-fmu-directory", str(tmp_path)],
                   check=True, capture_output=True, timeout=300)
    script = ("import numpy as np, sys; from fmpy import simulate_fmu; "
              "r = simulate_fmu(sys.argv[1], stop_time=5.0, output_interval=0.001); "
              "np.save(sys.argv[2], r['flexiblelinkplant.theta'])")
    subprocess.run([sys.executable, "-c", script, str(tmp_path / "example1-cf-atsmc.fmu"),
                    str(tmp_path / "theta.npy")], check=True, capture_output=True, timeout=300)
    theirs = np.load(tmp_path / "theta.npy")
    ours = _ours_jacobi(built / "ssp" / name, tmp_path, 5.0)["plant.theta"]
    assert len(theirs) == len(ours)
    assert np.max(np.abs(theirs - ours)) <= 1e-12
