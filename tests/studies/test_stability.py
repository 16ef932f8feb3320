"""Predicted stability limits (flexcosim.analysis.stability) against the pure modules and the FMUs.

The one-step map is checked against the loop stepped by the pure modules the FMUs ship (plant
RK4, controller observer and law) on a small perturbation, and the predicted largest stable
step of the ADRC loop against the bracket measured through the FMUs: the largest step where a
perturbation decays and the smallest where it does not (docs/cosimulation.md, "Predicted
stability").
"""

from __future__ import annotations

from pathlib import Path

import flexlink_dynamics as dynamics
import neso_atsmc_laws as laws
import numpy as np
import pytest

from flexcosim.analysis import stability
from flexcosim.studies.stability import (
    StabilityConfig,
    linear_controller,
    linear_plant,
    predict,
)
from flexcosim.studies.stability_measure import perturbation_growth
from flexcosim.system.ssp import read_system

PLANT = {"d_cos": 0.0, "d_sin": 0.3}        # x = 0 is then an equilibrium of the plant
EPS = 1e-6                                  # perturbation of theta [rad]


def _controller_values(law: int) -> dict:
    return {"law": law, "x2_hat0": 0.0, "Omega_hat0": 0.0}


def _pure_loop(law: int, scheme: str, h: float, steps: int) -> np.ndarray:
    """theta of the loop stepped by the pure modules as the master steps the FMUs (reference 0,
    start: theta = EPS, observer at rest with its gains of step h)."""
    plant = dynamics.FlexibleLinkModel(PLANT)
    ctrl = laws.NesoAtsmcModel(_controller_values(law))
    ctrl.observer.reset(0.0, 0.0, 0.0, h)
    x = plant.initial_state()
    x[0], x[1] = EPS, 0.0
    held_y, held_tau = x[0], 0.0
    thetas = []
    for k in range(steps):
        t = k * h
        if scheme == "gauss-seidel":
            y = x[0]
            u = ctrl.output(t, y, 0.0, 0.0, 0.0, 0.0)[0]
            x = dynamics.rk4_advance(plant, t, x, h, u, 0.0, dynamics.DEFAULT_MAX_INTERNAL_STEP)
            ctrl.advance(t, h, y, 0.0, 0.0, 0.0, u)
        else:   # every component steps on the inputs of the last exchange, then the exchange
            x = dynamics.rk4_advance(plant, t, x, h, held_tau, 0.0,
                                     dynamics.DEFAULT_MAX_INTERNAL_STEP)
            ctrl.advance(t, h, held_y, 0.0, 0.0, 0.0, 0.0)
            held_tau = ctrl.output(t + h, held_y, 0.0, 0.0, 0.0, 0.0)[0]
            held_y = x[0]
        thetas.append(x[0])
    return np.array(thetas)


def _linear_loop(law: int, scheme: str, h: float, steps: int) -> np.ndarray:
    plant = linear_plant(PLANT, 0.0)
    ctrl, _ = linear_controller(_controller_values(law))
    m = stability.step_map(plant, ctrl, h, scheme)
    s = np.zeros(len(m))
    s[0] = EPS
    if scheme == "jacobi":
        s[-2] = EPS                          # the controller holds y = theta(0)
    thetas = []
    for _ in range(steps):
        s = m @ s
        thetas.append(s[0])
    return np.array(thetas)


@pytest.mark.parametrize("law", [4, 5])
@pytest.mark.parametrize("scheme", stability.SCHEMES)
@pytest.mark.parametrize("h", [1e-3, 5e-3])
def test_one_step_map_is_the_loop_the_pure_modules_step(law: int, scheme: str, h: float) -> None:
    # Tolerance: the neglected terms are of third order in the perturbation (sin theta) or
    # products of two of its components (theta'^2 delta, delta' delta), relative size <= EPS^2
    # = 1e-12; the Jacobian's central differences err by ~1e-10 relative (rounding of f over a
    # 1e-6 step). Measured: <= 6.5e-12. 1e-9 leaves a margin; taking the other scheme's map
    # instead is 4e-2 to 0.9 off.
    steps = 400
    pure, linear = _pure_loop(law, scheme, h, steps), _linear_loop(law, scheme, h, steps)
    assert np.max(np.abs(pure - linear)) <= 1e-9 * np.max(np.abs(pure))
    assert np.max(np.abs(pure)) > 0.1 * EPS          # the perturbation is still there to compare


def test_rk4_map_is_the_plants_integration_with_substeps() -> None:
    # 7 ms: four RK4 substeps of 1.75 ms (ceil(7 / 2)), as rk4_advance takes them.
    model = dynamics.FlexibleLinkModel(PLANT)
    plant = linear_plant(PLANT, 0.0)
    phi, gamma = plant.step_map(7e-3)
    x0 = [EPS, -EPS, 0.5 * EPS, 0.0, EPS, 0.0]
    pure = np.array(dynamics.rk4_advance(model, 0.0, x0, 7e-3, 1e-6, 0.0, 2e-3))
    linear = phi @ np.array(x0) + gamma * 1e-6
    assert np.max(np.abs(pure - linear)) <= 1e-9 * np.max(np.abs(pure))


@pytest.mark.parametrize("order", [0, 1, 2])
def test_extrapolation_weights_reproduce_polynomials_of_their_degree(order: int) -> None:
    weights = stability.extrapolation_weights(order, 0.5)
    for degree in range(order + 1):
        def poly(t: float, d: int = degree) -> float:
            return 1.0 + 2.0 * t + 3.0 * t**2 if d == 2 else 1.0 + 2.0 * t if d == 1 else 1.0
        values = np.array([poly(-float(j)) for j in range(order + 1)])
        assert weights @ values == pytest.approx(poly(0.5), rel=1e-14)
    assert stability.extrapolation_weights(0, 0.5) == pytest.approx([1.0])


def test_bisection_finds_where_the_radius_reaches_one() -> None:
    limit = stability.largest_stable_step(lambda h: h / 0.0123, [0.001, 0.01, 0.02, 0.1])
    assert limit == pytest.approx(0.0123, rel=2e-4)
    assert stability.largest_stable_step(lambda h: 0.5, [0.001, 0.1]) is None
    with pytest.raises(ValueError, match="already unstable"):
        stability.largest_stable_step(lambda h: 2.0, [0.001, 0.1])


def test_multirate_map_is_the_single_rate_map_of_the_controller_period() -> None:
    # The controller every 2 plant steps of 1 ms (one RK4 substep each) is, per period, the
    # single-rate loop at 2 ms whose plant takes two RK4 substeps of 1 ms.
    plant = linear_plant(PLANT, 0.0)
    ctrl, _ = linear_controller(_controller_values(4))
    two = stability.step_map(plant, ctrl, 1e-3, "gauss-seidel", multiple=2)
    fine = stability.LinearPlant(plant.A, plant.b, plant.c, 1e-3)
    one = stability.step_map(fine, ctrl, 2e-3, "gauss-seidel")
    assert np.max(np.abs(two - one)) <= 1e-13 * np.max(np.abs(one))


# -- against the FMUs ----------------------------------------------------------------------------
@pytest.fixture(scope="module")
def ladrc(built: Path) -> Path:
    """Example 1's ADRC archive with native FMUs (fast), else the pythonfmu one."""
    native = built / "ssp" / "native" / "example1-ladrc.ssp"
    return native if native.is_file() else built / "ssp" / "example1-ladrc.ssp"


@pytest.mark.parametrize("scheme, stable_step, unstable_step", [
    ("jacobi", 0.005, 0.0051), ("gauss-seidel", 0.165, 0.17)])
def test_predicted_adrc_limit_lies_in_the_bracket_measured_through_the_fmus(
        ladrc: Path, scheme: str, stable_step: float, unstable_step: float) -> None:
    # The bracket: measured through the FMUs over 200 s (a perturbation of theta0 decays at the
    # first step, not at the second); the prediction is independent of these runs.
    below = perturbation_growth(ladrc, scheme, stable_step, 200.0)
    above = perturbation_growth(ladrc, scheme, unstable_step, 200.0)
    assert below["stable"] and not above["stable"], (below, above)
    system = read_system(ladrc)
    config = StabilityConfig(ladrc, [0.004, unstable_step, 0.2], algorithms=[scheme])
    limit = predict(config, system)["variants"][0]["predicted_largest_stable_step"]
    assert stable_step <= limit <= unstable_step


def test_stability_command_writes_table_and_plot_and_refuses_nonlinear_laws(
        built: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from flexcosim.cli.main import main

    out = tmp_path / "out"
    assert main(["stability", str(built / "ssp" / "example1-pid.ssp"), "--steps", "0.001",
                 "0.002", "0.004", "0.1", "--extrapolation", "0", "1", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "jacobi, controller every 1 step(s), extrapolation 0: predicted largest stable " \
           "step 2.849 ms" in printed                   # docs/cosimulation.md's table
    rows = (out / "stability.csv").read_text().splitlines()
    assert len(rows) == 1 + 2 * 2 * 4 and (out / "stability.png").stat().st_size > 10_000
    assert main(["stability", str(built / "ssp" / "example1-atsmc.ssp"), "--steps", "0.001",
                 "--out", str(out)]) == 1
    assert "controller.law 1: the prediction covers the linear laws" in capsys.readouterr().err
