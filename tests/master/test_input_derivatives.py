"""FMI 2.0 input and output derivatives: the native FMUs take fmi2SetRealInputDerivatives and
answer fmi2GetRealOutputDerivatives as their modelDescription declares, and the master's
--input-derivatives raises the coupling's order (docs/cosimulation.md#input-derivatives).

References: the plant's torque given as a polynomial in time is checked against scipy's
solve_ivp of the independent dense-matrix plant (tests/plant_reference.py); the output
derivatives against the closed forms of the reference's sine and the plant's own state
equation; the order against the theory (a held input gives order 1, an input that follows
its first derivative order 2).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmu_driver import DrivenFmu
from plant_reference import ReferencePlant
from scipy.integrate import solve_ivp

REPO_ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def native(built: Path) -> Path:
    folder = built / "fmus" / "native"
    if not folder.is_dir():
        pytest.skip("no native FMUs: the build found no C compiler")
    return folder


def _set_derivatives(driven: DrivenFmu, name: str, first: float, second: float) -> None:
    driven.fmu.setRealInputDerivatives([driven.vr[name]] * 2, [1, 2], [first, second])


def test_declared_capabilities(built: Path, native: Path) -> None:
    declared = {m: read_model_description(str(native / f"{m}.fmu")).coSimulation
                for m in ("FlexibleLinkPlant", "NesoAtsmcController", "ReferenceGenerator")}
    assert [(c.canInterpolateInputs, c.maxOutputDerivativeOrder) for c in declared.values()] \
        == [(True, 2), (True, 0), (False, 2)]
    python = read_model_description(str(built / "fmus" / "FlexibleLinkPlant.fmu")).coSimulation
    assert (python.canInterpolateInputs, python.maxOutputDerivativeOrder) == (False, 0)


def _plant_states(driven: DrivenFmu) -> list[float]:
    return driven.get_many(["theta", "dtheta"])


def test_plant_integrates_a_polynomial_torque_like_solve_ivp(native: Path) -> None:
    """tau(t) = 1 + 20 s - 300 s^2 / 2 within each 10 ms step (s from the step's start), as
    value, first and second derivative: the plant (RK4 substeps of 0.1 ms) follows solve_ivp of
    the same torque to 1e-9 rad (measured 1.4e-11 with tau held against a held-torque
    solve_ivp: the substeps' own error), where holding tau misses by its integral."""
    h, n_steps = 1e-2, 20
    reference = ReferencePlant()
    x = reference.x0
    fine = {"max_internal_step": 1e-4}
    with_derivatives = DrivenFmu(native / "FlexibleLinkPlant.fmu", start_values=fine)
    held = DrivenFmu(native / "FlexibleLinkPlant.fmu", start_values=fine)

    def torque(s: float) -> float:
        return 1.0 + 20.0 * s - 150.0 * s * s

    for k in range(n_steps):
        t0 = k * h
        sol = solve_ivp(lambda t, y, t0=t0: reference.rhs(t, y, torque(t - t0)), (t0, t0 + h), x,
                        method="DOP853", rtol=1e-12, atol=1e-13)
        x = sol.y[:, -1]
        for driven in (with_derivatives, held):
            driven.set("tau", 1.0)
        _set_derivatives(with_derivatives, "tau", 20.0, -300.0)
        with_derivatives.step(t0, h)
        held.step(t0, h)
    error = np.abs(np.array(_plant_states(with_derivatives)) - x[:2]).max()
    error_held = np.abs(np.array(_plant_states(held)) - x[:2]).max()
    assert error < 1e-9 < 1e-5 < error_held


def test_zero_derivatives_keep_the_held_results_bit_for_bit(native: Path) -> None:
    """Derivatives set to 0 leave every step exactly as a plant that never had any (the
    default stays bit-identical); derivatives set after a step's value change the next step."""
    plain, zero, once = (DrivenFmu(native / "FlexibleLinkPlant.fmu") for _ in range(3))
    rows = {id(d): [] for d in (plain, zero, once)}
    for k in range(50):
        t = k * 1e-3
        for driven in (plain, zero, once):
            driven.set("tau", 2.0 * np.sin(7.0 * t))
        _set_derivatives(zero, "tau", 0.0, 0.0)
        if k == 1:
            _set_derivatives(once, "tau", 5.0, 0.0)  # after the value: step 1 follows them
        for driven in (plain, zero, once):
            driven.step(t, 1e-3)
            rows[id(driven)].append(_plant_states(driven))
    assert rows[id(zero)] == rows[id(plain)]
    assert rows[id(once)][0] == rows[id(plain)][0] and rows[id(once)][1] != rows[id(plain)][1]


def test_output_derivatives_are_the_closed_forms(native: Path) -> None:
    reference = DrivenFmu(native / "ReferenceGenerator.fmu",
                          start_values={"shape": 1, "amplitude": 0.5, "omega": 3.0, "phase": 0.2})
    reference.step(0.0, 0.25)
    angle = 3.0 * 0.25 + 0.2
    vr = reference.vr
    got = reference.fmu.getRealOutputDerivatives([vr["r"], vr["r"], vr["ddr"], vr["ddr"]],
                                                 [1, 2, 1, 2])
    expected = [1.5 * np.cos(angle), -4.5 * np.sin(angle), -13.5 * np.cos(angle),
                40.5 * np.sin(angle)]
    assert np.allclose(got, expected, rtol=1e-14, atol=0.0)
    plant = DrivenFmu(native / "FlexibleLinkPlant.fmu")
    plant.set("tau", 3.0)
    _set_derivatives(plant, "tau", 7.0, -2.0)
    theta_1, theta_2, tau_1, tau_2 = plant.fmu.getRealOutputDerivatives(
        [plant.vr["theta"]] * 2 + [plant.vr["tau_applied"]] * 2, [1, 2, 1, 2])
    assert [theta_1, theta_2] == plant.get_many(["dtheta", "ddtheta"])
    assert [tau_1, tau_2] == [7.0, -2.0]


@pytest.mark.parametrize("model, call, refs, orders, needle", [
    ("FlexibleLinkPlant", "out", ["energy"], [1], "derivative 1 of energy is not known"),
    ("FlexibleLinkPlant", "out", ["dtheta"], [2], "derivative 2 of dtheta is not known"),
    ("FlexibleLinkPlant", "in", ["tau"], [3], "order 3 of tau: allowed 1 to 2"),
    ("FlexibleLinkPlant", "in", ["theta"], [1], "is not a Real input"),
    ("NesoAtsmcController", "out", ["u"], [1], "maxOutputDerivativeOrder is 0"),
    ("ReferenceGenerator", "in", [], [], "canInterpolateInputs is false"),
])
def test_misuse_is_an_fmi_error_with_a_message(native: Path, capfd, model: str, call: str,
                                               refs: list[str], orders: list[int],
                                               needle: str) -> None:
    driven = DrivenFmu(native / f"{model}.fmu")
    vrs = [driven.vr[n] for n in refs]
    with pytest.raises(FMICallException):
        if call == "out":
            driven.fmu.getRealOutputDerivatives(vrs, orders)
        else:
            driven.fmu.setRealInputDerivatives(vrs, orders, [1.0] * len(vrs))
    assert needle in capfd.readouterr().err


def _run(archive: Path, out: Path, *options: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "flexcosim", "run", str(archive),
                           "--output", str(out), *options], capture_output=True, text=True,
                          cwd=REPO_ROOT)


def test_pythonfmu_archive_is_refused_in_one_line(built: Path, tmp_path: Path) -> None:
    done = _run(built / "ssp" / "example1-ladrc.ssp", tmp_path / "r.csv", "--stop-time", "0.01",
                "--input-derivatives")
    lines = done.stderr.strip().splitlines()
    assert done.returncode != 0 and len(lines) == 1
    assert "--input-derivatives: no component with inputs declares canInterpolateInputs" in lines[0]


def test_fmi3_archive_is_refused_in_one_line(built: Path, tmp_path: Path) -> None:
    """The FMI 3.0 twins take no fmi2SetRealInputDerivatives: one line, no file, no traceback."""
    archive = built / "ssp" / "native" / "fmi3" / "example1-ladrc.ssp"
    if not archive.is_file():
        pytest.skip("no FMI 3.0 build: the build found no C compiler")
    done = _run(archive, tmp_path / "r.csv", "--stop-time", "0.01", "--input-derivatives",
                "--set", "controller.reading=2")
    lines = done.stderr.strip().splitlines()
    assert done.returncode != 0 and len(lines) == 1, done.stderr
    assert "FMI 3.0; the master passes input derivatives to FMI 2.0 FMUs only" in lines[0]
    assert not (tmp_path / "r.csv").exists()


def _theta(archive: Path, step: float, **options) -> np.ndarray:
    from flexcosim.master.execution import Master
    from flexcosim.runs.checks import read_archive

    system = read_archive(archive)
    system.components["controller"].parameters["reading"] = 2
    result = Master(system, step_size=step, algorithm="gauss-seidel", **options).run(stop_time=0.5)
    assert result.ok, result.error
    return np.asarray(result.data["plant.theta"])


def test_input_derivatives_raise_the_order_of_the_continuous_loop(built: Path, native: Path) -> None:
    """Example 1, LADRC read as the continuous law, Gauss-Seidel, 0.5 s, RMS error of theta
    at every 0.5 ms against a 25 us run with derivatives. From 0.5 to 0.25 ms the error falls
    as h^2 with --input-derivatives (measured 2.04; tolerance 0.2, the spread of a study's
    local orders over 0.25-4 ms, where the larger steps meet the FMUs' own substep errors) and
    is at least a hundred times below that of --extrapolation 1, the best the master does
    without them (measured 1130 x)."""
    archive = built / "ssp" / "native" / "example1-ladrc.ssp"
    reference = _theta(archive, 2.5e-5, input_derivatives=True)[::20]

    def rms(step: float, **options) -> float:
        theta = _theta(archive, step, **options)[::round(5e-4 / step)]
        return float(np.sqrt(np.mean((theta - reference) ** 2)))

    coarse, fine = rms(5e-4, input_derivatives=True), rms(2.5e-4, input_derivatives=True)
    assert 1.8 < np.log2(coarse / fine) < 2.2
    assert coarse < rms(5e-4, extrapolation=1) / 100


def test_a_study_passes_the_derivatives_to_every_run(built: Path, native: Path) -> None:
    """study --input-derivatives: every grid run and the reference take them (the runs' error
    is then far below the held study's at the same step, as in the order test above)."""
    from flexcosim.studies.step_size import StudyConfig, run_study

    archive = built / "ssp" / "native" / "example1-ladrc.ssp"
    errors = {}
    for flag in (False, True):
        result = run_study(StudyConfig(archive, [5e-4, 1e-3], ["gauss-seidel"], stop_time=0.2,
                                       reference_step=1e-4, input_derivatives=flag,
                                       parameters={"controller.reading": 2}), workers=1)
        assert all(run["status"] == "ok" for run in result.runs)
        errors[flag] = max(run["error_theta_rms"] for run in result.runs)
    assert errors[True] < errors[False] / 100
