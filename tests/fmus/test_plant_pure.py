"""The plant's pure module on its own: equations, energy, frequencies, integrators.

References: plant.md's published numbers, numpy's eigenvalues, the dense numpy form of the
equations in tests/helpers/plant_reference.py, and exact conservation laws.
"""

from __future__ import annotations

import math
import random
from typing import ClassVar

import flexlink_dynamics as dyn
import numpy as np
import pytest
from plant_reference import ReferencePlant


def random_state(rng: random.Random, n: int) -> list[float]:
    return ([rng.uniform(-3, 3), rng.uniform(-3, 3)]
            + [rng.uniform(-0.05, 0.05) for _ in range(n)]
            + [rng.uniform(-0.5, 0.5) for _ in range(n)])


@pytest.mark.parametrize("n_modes", [1, 2, 3])
@pytest.mark.parametrize("m_tip", [0.0, 0.05])
def test_derivatives_match_dense_reference(n_modes: int, m_tip: float) -> None:
    """The closed-form (Sherman-Morrison, Schur) derivatives equal a dense numpy solve.

    Tolerance 1e-9 relative: the reference computes the modal integrals by 60-point Gauss
    quadrature and the roots are given to 10 digits, so agreement is to about 1e-10.
    """
    params = {"n_modes": n_modes, "m_tip": m_tip, "zeta": 0.02, "b_hub": 0.01}
    model = dyn.FlexibleLinkModel(params)
    reference = ReferencePlant(**{**dyn.DEFAULT_PARAMETERS, **params})
    rng = random.Random(n_modes * 10 + int(m_tip * 100))
    for _ in range(20):
        x = random_state(rng, n_modes)
        tau, tau_ext, t = rng.uniform(-12, 12), rng.uniform(-1, 1), rng.uniform(0, 20)
        ours = np.array(model.derivatives(t, x, tau, tau_ext))
        theirs = reference.rhs(t, np.array(x), tau, tau_ext)
        assert np.allclose(ours, theirs, rtol=1e-9, atol=1e-9 * np.abs(theirs).max())
        assert model.energy(x) == pytest.approx(reference.energy(np.array(x)), rel=1e-9)
        out = model.outputs(t, x, tau, tau_ext)
        assert out["energy"] == pytest.approx(model.energy(x), rel=1e-12)
        assert out["power_dissipated"] == pytest.approx(model.power_dissipated(x), rel=1e-12)
        assert out["ddtheta"] == ours[1]
        # phi_i(L) evaluated from cosh/cos loses ~1e-11 to cancellation at b_3 = 7.85
        assert out["tip_angle"] == pytest.approx(
            x[0] + float(reference.phi_tip @ np.array(x[2:2 + n_modes])) / 1.0, abs=1e-10)
    assert model.g0 == pytest.approx(reference.g0, rel=1e-9)


def test_default_plant_numbers_of_plant_md() -> None:
    """J_t, M_r*(0), g0 and the clamped-free frequencies as plant.md prints them (4-5 digits)."""
    model = dyn.FlexibleLinkModel()
    assert model.J_t == pytest.approx(0.16667, abs=1e-5)
    assert 1.0 / model.g0 == pytest.approx(0.10030, abs=1e-5)
    assert model.g0 == pytest.approx(9.970, abs=1e-3)
    assert model.omega_clamped == pytest.approx([7.862, 49.27], abs=1e-2)


@pytest.mark.parametrize("n_modes", [1, 2, 3])
def test_linearised_frequencies_against_numpy(n_modes: int) -> None:
    """Hub-free frequencies from the pure module's Jacobi solver against numpy.linalg.eig of
    the linearised (M, K) pair; for the default two modes also plant.md's 10.05, 49.68 rad/s."""
    model = dyn.FlexibleLinkModel({"n_modes": n_modes, "m_tip": 0.02})
    reference = ReferencePlant(**{**dyn.DEFAULT_PARAMETERS, "n_modes": n_modes, "m_tip": 0.02})
    mass = reference.full_mass(np.zeros(n_modes))
    stiffness = np.zeros_like(mass)
    stiffness[1:, 1:] = reference.K
    eig = np.linalg.eigvals(np.linalg.solve(mass, stiffness)).real
    numpy_freqs = np.sort(np.sqrt(eig[eig > 1e-9]))
    assert dyn.linearised_frequencies(model) == pytest.approx(numpy_freqs, rel=1e-9)
    default = dyn.linearised_frequencies(dyn.FlexibleLinkModel())
    assert default == pytest.approx([10.05, 49.68], abs=5e-3)


def test_energy_rate_is_the_power_balance() -> None:
    """dE/dt along the vector field (central finite difference in time) equals
    dtheta * tau_total - power_dissipated, at random states, with damping and friction on."""
    model = dyn.FlexibleLinkModel({"n_modes": 3, "zeta": 0.05, "b_hub": 0.02, "m_tip": 0.03})
    rng = random.Random(7)
    for _ in range(20):
        x = random_state(rng, 3)
        tau, t = rng.uniform(-5, 5), rng.uniform(0, 10)
        f = model.derivatives(t, x, tau, 0.3)
        eps = 1e-6
        e_plus = model.energy([xi + eps * fi for xi, fi in zip(x, f)])
        e_minus = model.energy([xi - eps * fi for xi, fi in zip(x, f)])
        rate = (e_plus - e_minus) / (2 * eps)
        out = model.outputs(t, x, tau, 0.3)
        expected = out["dtheta"] * out["tau_total"] - out["power_dissipated"]
        assert rate == pytest.approx(expected, rel=1e-6, abs=1e-8)


@pytest.mark.slow
def test_energy_conserved_by_adaptive_integrator() -> None:
    """Undamped, frictionless, no torque, no disturbance: E is conserved (plant.md). With
    rtol = 1e-12 Dormand-Prince keeps its relative drift over 10 s below 1e-9."""
    model = dyn.FlexibleLinkModel({"zeta": 0.0, "b_hub": 0.0, "d_cos": 0.0, "d_sin": 0.0,
                                   "m_tip": 0.02, "n_modes": 3})
    x = model.initial_state()
    x[3] = 0.01  # excite a mode
    e0 = model.energy(x)
    h_next = 0.0
    for k in range(1000):
        x, h_next = dyn.dopri5_advance(model, k * 0.01, x, 0.01, 0.0, 0.0,
                                       1e-12, 1e-14, h_next, 1e-2)
    assert abs(model.energy(x) - e0) / e0 < 1e-9


def test_saturation_and_lumped_disturbance() -> None:
    """tau_applied stays in [tau_min, tau_max]; Omega = ddtheta - g0 tau_applied exactly."""
    model = dyn.FlexibleLinkModel()
    rng = random.Random(3)
    for tau in [-100.0, -10.5, -10.6, 0.0, 9.99, 10.0, 10.01, 100.0]:
        x = random_state(rng, 2)
        out = model.outputs(1.0, x, tau, 0.0)
        assert model.tau_min <= out["tau_applied"] <= model.tau_max
        assert out["tau_applied"] == min(max(tau, -10.5), 10.0)
        assert out["Omega"] == out["ddtheta"] - model.g0 * out["tau_applied"]
    # at rest and undeflected the lumped disturbance is the paper's d(theta, t)
    out = model.outputs(2.0, [0.7, 0.0, 0.0, 0.0, 0.0, 0.0], 3.0, 0.0)
    assert out["Omega"] == pytest.approx(0.1 * math.cos(2.0) + 0.3 * math.sin(0.7), rel=1e-12)


class TimeRecordingModel(dyn.FlexibleLinkModel):
    """The real model, recording the times at which the integrator evaluates it."""

    times: ClassVar[list[float]] = []

    def derivatives_applied(self, t, x, tau_applied, tau_ext):
        TimeRecordingModel.times.append(t)
        return super().derivatives_applied(t, x, tau_applied, tau_ext)


@pytest.mark.parametrize("step", [1e-3, 7.3e-3, 0.1, 1.0 / 3.0])
def test_rk4_substeps_end_exactly_at_the_step_end(step: float) -> None:
    """Any communication step works: the substeps split it evenly and the last evaluation is at
    t + step computed once (t + n * hs with hs = step / n), not accumulated substep by substep."""
    TimeRecordingModel.times = []
    model = TimeRecordingModel()
    t0 = 1234.5678
    dyn.rk4_advance(model, t0, model.initial_state(), step, 0.0, 0.0, 1e-3)
    n_sub = math.ceil(step / 1e-3 - 1e-12)
    assert len(TimeRecordingModel.times) == 4 * n_sub
    assert TimeRecordingModel.times[-1] == pytest.approx(t0 + step, abs=1e-12)


def test_validate_parameters_names_each_bad_parameter() -> None:
    good = dict(dyn.DEFAULT_PARAMETERS)
    assert dyn.validate_parameters(good) == []
    cases = {
        "n_modes": [0, 4], "L": [0.0, -1.0], "rho": [0.0], "EI": [-2.0], "J_hub": [0.0],
        "zeta": [-0.1], "m_tip": [-1.0], "b_hub": [-1.0], "d_cos": [math.nan],
        "theta0": [math.inf],
    }
    for name, values in cases.items():
        for value in values:
            problems = dyn.validate_parameters({**good, name: value})
            assert len(problems) == 1 and f"parameter {name} = " in problems[0], problems
            assert f"{name} must be" in problems[0]
    problems = dyn.validate_parameters({**good, "tau_min": 10.0, "tau_max": 10.0})
    assert len(problems) == 1 and "tau_min < tau_max" in problems[0]
    with pytest.raises(ValueError, match="parameter L"):
        dyn.FlexibleLinkModel({"L": -1.0})
