"""Verification-grade orders (flexcosim.analysis.orders, pure): local orders, the asymptotic range,
the fitted order and its GCI, the reference-free order and Richardson's estimate, on error
series built from known laws; then a study of real FMUs with a known order
(tests/helpers/analytic_fmus.py) that says where it is asymptotic and agrees with Richardson."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from analytic_fmus import oscillator_ssp

from flexcosim.analysis.orders import (
    ASYMPTOTIC,
    ORDER_TOLERANCE,
    PRE_ASYMPTOTIC,
    SAFETY_FACTOR_UNVERIFIED,
    SAFETY_FACTOR_VERIFIED,
    analyse,
    asymptotic_range,
    difference_order,
    expected_order,
    local_orders,
    richardson,
    trend,
)

STEPS = [1e-4, 2e-4, 4e-4, 8e-4, 1.6e-3, 3.2e-3]


def test_local_orders_of_a_power_law_are_its_exponent() -> None:
    errors = [3.0 * h ** 1.5 for h in STEPS]
    assert local_orders(STEPS, errors) == pytest.approx([1.5] * 5, rel=1e-12)
    found = analyse(STEPS, errors)
    assert found.asymptotic and found.asymptotic_range == [STEPS[0], STEPS[-1]]
    assert found.order == pytest.approx(1.5, rel=1e-12)
    assert found.safety_factor == SAFETY_FACTOR_VERIFIED


def test_a_pre_asymptotic_tail_is_left_out_and_a_floor_is_not_asymptotic() -> None:
    """Local orders 1.0, 1.04, 0.96 and 2.5 (the error growing near a stability limit): the
    range is the smallest steps, where they agree (spread 0.08, within 10 % of their mean).
    With 0.3 in front (the smallest steps at the reference's error, a floor) there is no
    range: the agreement must start at the smallest step."""
    errors = _errors([1.0, 1.04, 0.96, 2.5])
    found = analyse(STEPS[:5], errors)
    assert found.asymptotic_range == [1e-4, 8e-4]
    assert found.label == ASYMPTOTIC and found.trend == "steady"
    assert found.local_orders == pytest.approx([1.0, 1.04, 0.96, 2.5], rel=1e-12)
    assert found.order == pytest.approx(1.0, abs=0.01)
    assert found.order_all_steps > 1.2            # the fit over every step misleads
    assert found.order_uncertainty == pytest.approx(0.04, abs=0.01)
    gci = found.gci[0]
    assert gci["step"] == 1e-4 and gci["gci"] == pytest.approx(
        1.25 * abs(errors[1] - errors[0]) / (2.0 ** found.order - 1.0))
    outside = found.gci[-1]                        # the pair above the range: Fs = 3
    assert outside["step"] == 8e-4 and outside["safety_factor"] == SAFETY_FACTOR_UNVERIFIED
    assert [g["safety_factor"] for g in found.gci[:3]] == [SAFETY_FACTOR_VERIFIED] * 3
    floored = analyse(STEPS, [errors[0] / 2.0 ** 0.3, *errors])
    assert not floored.asymptotic and floored.asymptotic_range is None
    assert floored.label == PRE_ASYMPTOTIC and floored.trend == "scattered"


def _errors(orders: list[float], first: float = 1e-6, ratio: float = 2.0) -> list[float]:
    """Errors on steps growing by ``ratio`` whose local orders are ``orders``."""
    errors = [first]
    for p in orders:
        errors.append(errors[-1] * ratio ** p)
    return errors


#: Example 1, law 2, Jacobi, RMS theta error against a 0.25 us reference: the local orders
#: measured over 3.125 us - 2 ms (steps doubling up to 100 us, then 0.25, 0.5, 1, 2 ms)
LAW_2_JACOBI_STEPS = [3.125e-6, 6.25e-6, 1.25e-5, 2.5e-5, 5e-5, 1e-4, 2.5e-4, 5e-4, 1e-3, 2e-3]
LAW_2_JACOBI_ORDERS = [0.98, 0.96, 0.91, 0.83, 0.75, 1.18, 2.05, 1.95, 1.76]


def _law_2_jacobi(low: float, high: float) -> tuple[list[float], list[float]]:
    """(steps, errors) of the measured series between ``low`` and ``high``."""
    errors = [1e-7]
    for i, p in enumerate(LAW_2_JACOBI_ORDERS):
        h, coarser = LAW_2_JACOBI_STEPS[i], LAW_2_JACOBI_STEPS[i + 1]
        errors.append(errors[-1] * (coarser / h) ** p)
    kept = [(h, e) for h, e in zip(LAW_2_JACOBI_STEPS, errors) if low <= h <= high]
    return [h for h, _ in kept], [e for _, e in kept]


def test_law_2_under_jacobi_is_asymptotic_only_where_its_order_holds() -> None:
    """The measured local orders as input, with the expected order 1 (the sampled reading):
    3.1-25 us is asymptotic (0.98, 0.96, 0.91: spread 0.07, each within 0.1 of 1);
    25-100 us is not (0.83, 0.75: the order falls with the step, away from 1), nor
    0.25-2 ms (2.05, 1.95, 1.76: falling by 0.29), where the old 10 % rule said asymptotic
    with 0.81 +- 0.05 and 1.92 +- 0.17. Outside a range the GCI takes Fs = 3 and p = 1."""
    expected = expected_order(0, sampled=True)
    assert expected == 1.0
    found = analyse(*_law_2_jacobi(3e-6, 2.1e-3), expected=expected)
    assert found.label == ASYMPTOTIC and found.asymptotic_range == [3.125e-6, 2.5e-5]
    assert found.order == pytest.approx(0.95, abs=0.01) and found.expected_order == 1.0
    assert found.safety_factor == SAFETY_FACTOR_VERIFIED
    assert {g["safety_factor"] for g in found.gci if g["step"] < 2.5e-5} == {1.25}
    assert {g["safety_factor"] for g in found.gci if g["step"] >= 2.5e-5} == {3.0}
    short = analyse(*_law_2_jacobi(3e-6, 2.6e-5), expected=expected)
    assert short.label == ASYMPTOTIC and short.asymptotic_range == [3.125e-6, 2.5e-5]
    for low, high in ((2.5e-5, 1e-4), (2.5e-4, 2e-3)):
        steps, errors = _law_2_jacobi(low, high)
        found = analyse(steps, errors, expected=expected)
        assert found.label == PRE_ASYMPTOTIC and not found.asymptotic, (low, high)
        assert found.asymptotic_range is None and found.trend == "falling"
        assert found.safety_factor == SAFETY_FACTOR_UNVERIFIED
        assert [g["order"] for g in found.gci] == [1.0] * (len(steps) - 1)
        assert found.gci[0]["gci"] == pytest.approx(
            3.0 * abs(errors[1] - errors[0]) / (steps[1] / steps[0] - 1.0))
    # without the theory, 2.05 and 1.95 agree with each other (within 10 % of their mean):
    # only the expected order shows that 0.25-1 ms is no asymptotic range of this series
    assert analyse(*_law_2_jacobi(2.5e-4, 2e-3)).asymptotic_range == [2.5e-4, 1e-3]


def test_a_monotone_drift_is_pre_asymptotic_with_its_trend_named() -> None:
    """LADRC, continuous reading, Gauss-Seidel, K = 0: local orders 1.03 ... 1.80 over 25 us
    - 4 ms. From 25 us the range is 25-100 us (1.03, 1.06; 1.13 is more than 0.1 from the
    expected 1); over the docs' 0.25-4 ms (1.28, 1.50, 1.66, 1.80) the orders rise with the
    step: pre-asymptotic, not 1.39 +- 0.11 asymptotic."""
    orders = [1.03, 1.06, 1.13, 1.28, 1.50, 1.66, 1.80]
    steps = [2.5e-5 * 2 ** i for i in range(8)]
    found = analyse(steps, _errors(orders), expected=1.0)
    assert found.label == ASYMPTOTIC and found.asymptotic_range == [2.5e-5, 1e-4]
    late = analyse(steps[3:], _errors(orders[3:]), expected=1.0)
    assert late.label == PRE_ASYMPTOTIC and late.trend == "rising"
    assert trend([2.0, 1.5, 2.2]) == "scattered" and trend([1.0]) is None
    assert trend([1.7, 1.72, 1.71], expected=1.0) == "steady"   # agree, away from 1
    assert not analyse(steps[:4], _errors([1.7, 1.72, 1.71]), expected=1.0).asymptotic


def test_no_range_labelled_asymptotic_drifts_beyond_its_tolerance() -> None:
    """Random series of local orders, with and without an expected order: wherever a range
    is found, its local orders' spread is within the tolerance of the scale (the expected
    order, or their mean) and each is within it of the expected order."""
    rng = np.random.default_rng(28)
    for _ in range(2000):
        orders = list(rng.uniform(0.5, 2.5) + rng.normal(0.0, 0.08, rng.integers(2, 7)))
        expected = [None, 1.0, 2.0][int(rng.integers(3))]
        found = asymptotic_range(orders, expected=expected)
        if found is None:
            continue
        held = orders[:found[1]]
        scale = expected if expected is not None else float(np.mean(held))
        assert max(held) - min(held) <= ORDER_TOLERANCE * scale + 1e-12
        if expected is not None:
            assert all(abs(p - expected) <= ORDER_TOLERANCE * expected + 1e-12 for p in held)


def test_the_expected_order_follows_the_reading_and_the_extrapolation() -> None:
    """The sampled controller is order 1 whatever K (its hold is part of it); a continuous
    coupling 1 held, 2 with K >= 1 (a held mean caps K = 2) or with input derivatives."""
    assert [expected_order(k, sampled=True) for k in (0, 1, 2)] == [1.0, 1.0, 1.0]
    assert [expected_order(k, sampled=False) for k in (0, 1, 2)] == [1.0, 2.0, 2.0]
    assert expected_order(0, sampled=False, input_derivatives=True) == 2.0


def test_no_agreement_means_not_asymptotic() -> None:
    errors = [1e-3, 1.5e-3, 6e-3, 1e-2]             # local orders 0.58, 2.0, 0.74
    found = analyse(STEPS[:4], errors)
    assert not found.asymptotic and found.asymptotic_range is None
    assert found.order == found.order_all_steps
    assert found.safety_factor == SAFETY_FACTOR_UNVERIFIED
    assert asymptotic_range([1.0]) is None          # one local order cannot agree with another


def test_the_reference_free_order_and_richardson_recover_a_known_solution() -> None:
    """f(h) = f0 + C h^2 (with a non-geometric grid): the differences give 2, Richardson f0."""
    grid = np.linspace(0.0, 1.0, 11)
    exact = np.sin(grid)
    steps = [1e-3, 2e-3, 5e-3, 1e-2]
    solutions = [exact + 40.0 * h ** 2 * np.cos(grid) for h in steps]
    differences = [float(np.sqrt(np.mean((solutions[i + 1] - solutions[i]) ** 2)))
                   for i in range(3)]
    order = difference_order(steps, differences)
    assert order == pytest.approx(2.0, abs=1e-9)
    f0 = richardson(solutions[0], solutions[1], steps[1] / steps[0], order)
    assert np.max(np.abs(f0 - exact)) < 1e-12


@pytest.fixture(scope="module")
def oscillator(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return oscillator_ssp(tmp_path_factory.mktemp("oscillator"))


def test_a_study_of_a_known_order_is_verified_and_says_where_it_is_not(
        oscillator: Path, tmp_path: Path) -> None:
    """The split oscillator under Jacobi against a K = 1 reference at 0.1 ms: K = 0 is
    explicit Euler (order 1), K = 1 AB2 (order 2), the orders expected of a continuous
    coupling. Over 5-80 ms the K = 0 local orders are 1.05, 1.09, 1.15, 1.15: the range
    stops at 20 ms (1.15 is more than 0.1 from 1); the K = 1 ones 2.00, 2.01, 2.06 and 2.35:
    it stops at 40 ms. The reference-free order and Richardson's errors agree with the
    reference run's where it is asymptotic. Over two steps only there is no range, and the
    summary says so. Tolerances: the measured drift of the local orders at these steps."""
    from flexcosim.studies.step_size import StudyConfig, run_study, summary_lines, write_results

    steps = [5e-3, 1e-2, 2e-2, 4e-2, 8e-2]
    config = StudyConfig(oscillator, steps, ["jacobi"], extrapolation=[0, 1], stop_time=1.0,
                         reference_step=1e-4, bound=100.0)
    result = run_study(config, out=tmp_path, workers=1)
    for series, order, high in (("jacobi", 1.0, 2e-2), ("jacobi, K=1", 2.0, 4e-2)):
        row = result.verification(series)
        assert row["asymptotic"] and row["asymptotic_range"] == [5e-3, high]
        assert row["label"] == ASYMPTOTIC and row["expected_order"] == order
        assert row["order"] == pytest.approx(order, abs=0.1)
        assert row["richardson_order"] == pytest.approx(row["order"], abs=0.1)
        assert row["safety_factor"] == SAFETY_FACTOR_VERIFIED
        verified = [g for g in row["gci"] if g["safety_factor"] == SAFETY_FACTOR_VERIFIED]
        assert len(verified) == len(row["richardson_steps"]) - 1
        assert len(row["gci"]) == len(steps) - 1
        in_range = [r for r in result.runs if r["series"] == series and r["step"] <= high]
        assert np.allclose([r["richardson_error_theta_rms"] for r in in_range],
                           [r["error_theta_rms"] for r in in_range], rtol=0.15)
    lines = summary_lines(result)
    assert not any("pre-asymptotic" in line for line in lines)
    assert all("expected" in line for line in lines[:2])
    import json

    data = json.loads(write_results(result, tmp_path)[1].read_text())
    rows = {row["series"]: row for row in data["verification"]}
    for key in ("order", "local_orders", "asymptotic_range", "asymptotic", "expected_order",
                "label", "trend", "tolerance"):
        assert all(key in row for row in rows.values())
    assert math.isclose(rows["jacobi"]["order"], result.order("jacobi"))
    short = run_study(StudyConfig(oscillator, [4e-2, 8e-2], ["jacobi"], extrapolation=[0, 1],
                                  stop_time=1.0, reference_step=1e-4, bound=100.0),
                      out=tmp_path, workers=1)
    assert short.executed == 0                     # the same runs, from the store
    assert not short.verification("jacobi")["asymptotic"]
    assert all("pre-asymptotic" in line for line in summary_lines(short)[:2])


def test_a_study_of_the_robot_labels_the_held_coupling_pre_asymptotic(built: Path) -> None:
    """Example 1, LADRC, continuous reading, native FMUs, 1 s, steps 0.25-4 ms, both schemes,
    K = 0 and 1, against a Gauss-Seidel K = 1 reference at 25 us (the docs' command,
    docs/cosimulation.md#orders-of-the-paper-s-examples). Held, the local orders rise with the
    step (measured 1.27, 1.49, 1.65, 1.80 Jacobi; 1.28, 1.50, 1.66, 1.80 Gauss-Seidel), where
    the 10 % rule said 1.39 +- 0.11 asymptotic: pre-asymptotic, expected 1, GCI with Fs = 3.
    With K = 1 every step is in the range, order 2 (measured 1.995), expected 2. The default
    archive reads the controller sampled: expected 1 whatever K."""
    from flexcosim.studies.step_size import StudyConfig, plan_study, run_study, summary_lines

    archive = built / "ssp" / "native" / "example1-ladrc.ssp"
    steps = [2.5e-4, 5e-4, 1e-3, 2e-3, 4e-3]
    config = StudyConfig(archive, steps, ["jacobi", "gauss-seidel"], extrapolation=[0, 1],
                         stop_time=1.0, reference_step=2.5e-5,
                         parameters={"controller.reading": 2})
    result = run_study(config, workers=2)
    for algorithm in ("jacobi", "gauss-seidel"):
        held = result.verification(algorithm)
        assert held["label"] == PRE_ASYMPTOTIC and held["trend"] == "rising", held
        assert held["expected_order"] == 1.0 and held["safety_factor"] == 3.0
        assert held["local_orders"][0] > 1.2 and held["local_orders"][-1] > 1.7
        extrapolated = result.verification(f"{algorithm}, K=1")
        assert extrapolated["label"] == ASYMPTOTIC and extrapolated["expected_order"] == 2.0
        assert extrapolated["asymptotic_range"] == [2.5e-4, 4e-3]
        assert extrapolated["order"] == pytest.approx(2.0, abs=0.1)
    lines = summary_lines(result)
    assert "pre-asymptotic: the local orders" in lines[0] and "rise with the step" in lines[0]
    assert "expected 2) asymptotic over 0.00025-0.004 s" in lines[1]
    sampled = plan_study(StudyConfig(archive, steps, stop_time=1.0))
    assert sampled.sampled and sampled.expected_order(1) == 1.0
    assert sampled.expected_order(0, controller_step=4e-3) is None
