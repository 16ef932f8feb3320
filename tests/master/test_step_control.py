"""The pure step-size control of the adaptive macro step (flexcosim.master.step_control).

References: the PI law written out by hand from its definition (docs/cosimulation.md,
"Adaptive macro step"; Hairer and Wanner, Solving ODE II, IV.2) and Richardson's estimate of
a first-order method on y' = y, whose exact error is known.
"""

from __future__ import annotations

import math

import pytest

from flexcosim.master.step_control import (
    ESTIMATES,
    PIController,
    doubling_error,
    extrapolation_error,
    predicted,
    prediction_error,
    prediction_order,
    prediction_weight,
    scaled_error,
)


def test_scaled_error_is_the_largest_ratio_to_the_tolerance() -> None:
    # |1.0 - 1.1| / (0.01 + 0.1 * 1.1) = 0.1 / 0.12; |0 - 0.001| / (0.01 + 0.0001)
    assert scaled_error([1.0, 0.0], [1.1, 0.001], rtol=0.1, atol=0.01) == pytest.approx(0.1 / 0.12)
    assert scaled_error([], [], 1e-3, 1e-3) == 0.0
    assert scaled_error([1.0, math.nan], [1.0, 2.0], 1e-3, 1e-3) == math.inf


def test_doubling_estimates_the_error_of_the_two_half_steps_of_euler() -> None:
    """Euler on y' = y from 1 over h: one step 1 + h, two halves (1 + h/2)^2; the estimate
    equals the halves' true error e^h - (1 + h/2)^2 to leading order (h^2 / 4)."""
    h = 1e-3
    one, two = 1 + h, (1 + h / 2) ** 2
    estimate = doubling_error([one], [two], rtol=0.0, atol=1.0)
    true_error = math.exp(h) - two
    assert estimate == pytest.approx(true_error, rel=2e-3)  # next term: h^3 terms over h^2


def test_extrapolation_error_is_half_the_jump_of_the_held_input() -> None:
    assert extrapolation_error([2.0], [2.5], rtol=0.0, atol=0.1) == pytest.approx(2.5)


def test_prediction_is_the_polynomial_through_the_past_points() -> None:
    """The hold (one point), a line and a parabola through unequal points, evaluated at a
    later time: exact for polynomials of their degree, component by component."""
    assert predicted([0.3], [[2.0, -1.0]], 0.7) == [2.0, -1.0]
    line = [[1.0 + 2.0 * t, 5.0 - t] for t in (0.1, 0.4)]
    assert predicted([0.1, 0.4], line, 1.0) == pytest.approx([3.0, 4.0], abs=1e-14)
    times = [0.0, 0.2, 0.5]
    parabola = [[t * t - 3.0 * t + 1.0] for t in times]
    assert predicted(times, parabola, 0.9) == pytest.approx([0.81 - 2.7 + 1.0], abs=1e-14)


def test_prediction_error_scales_by_atol_and_rtol_of_the_delivered_value() -> None:
    # |2.0 - 2.5| / (0.1 + 0.2 * 2.5) = 0.5 / 0.6, weighted by H / h0 = 3; the other smaller
    assert prediction_error([2.0, 0.0], [2.5, 0.01], rtol=0.2, atol=0.1, weight=3.0) == \
        pytest.approx(3.0 * 0.5 / 0.6)
    assert prediction_error([2.0], [2.5], rtol=0.0, atol=0.1) == pytest.approx(5.0)
    assert prediction_error([2.0], [2.5], rtol=0.1, atol=0.0) == pytest.approx(2.0)
    assert prediction_error([1.0], [math.nan], 1e-3, 1e-3) == math.inf
    assert prediction_error([], [], 1e-3, 1e-3) == 0.0


def test_the_prediction_error_shrinks_with_the_order_the_controller_is_given() -> None:
    """A held input y = sin t: the jump over H is O(H), times (H / h0)^2 O(H^3), the order
    the PI controller is given (prediction_order(0) = 3); with a line through two past
    points, O(H^4) (prediction_order(1) = 4)."""
    for order in (0, 1):
        errors = []
        for h in (1e-3, 5e-4):
            times = [0.3 - j * h for j in range(order, -1, -1)]
            guess = predicted(times, [[math.sin(t)] for t in times], 0.3 + h)
            errors.append(prediction_error(guess, [math.sin(0.3 + h)], 0.0, 1.0,
                                           prediction_weight(h, 1e-3)))
        assert math.log2(errors[0] / errors[1]) == pytest.approx(prediction_order(order), abs=0.05)
    assert prediction_weight(2e-3, 1e-3) == 4.0


@pytest.mark.parametrize("estimate", sorted(ESTIMATES))
def test_pi_controller_follows_its_formula_and_limits(estimate: str) -> None:
    k = ESTIMATES[estimate]
    pi = PIController(k)
    assert (pi.k_i, pi.k_p) == pytest.approx((0.3 / k, 0.4 / k))
    h = 1e-3
    expected = h * 0.9 * 0.5 ** -(0.7 / k) * 0.8 ** (0.4 / k)
    assert pi.accepted(h, 0.5, 0.8) == pytest.approx(expected)
    assert pi.accepted(h, 1e-12, None) == pytest.approx(2 * h)    # at most doubled
    assert pi.accepted(h, 1e-12, None, grow=False) == h          # no growth after a rejection
    assert pi.rejected(h, 1e6) == pytest.approx(0.2 * h)         # at most cut to a fifth
    assert pi.rejected(h, 2.0) == pytest.approx(h * 0.9 * 2.0 ** (-1 / k))
    assert pi.rejected(h, math.inf) == pytest.approx(0.2 * h)
