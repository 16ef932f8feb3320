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
    SAFETY_FACTOR_UNVERIFIED,
    SAFETY_FACTOR_VERIFIED,
    analyse,
    asymptotic_range,
    difference_order,
    local_orders,
    richardson,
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
    """Local orders 1.0, 1.05, 0.95 and 2.5 (the error growing near a stability limit): the
    range is the smallest steps, where they agree within 10 % of their mean. With 0.3 in
    front (the smallest steps at the reference's error, a floor) there is no range: the
    agreement must start at the smallest step."""
    errors = [1e-6]
    for p in (1.0, 1.05, 0.95, 2.5):
        errors.append(errors[-1] * 2.0 ** p)
    found = analyse(STEPS[:5], errors)
    assert found.asymptotic_range == [1e-4, 8e-4]
    assert found.local_orders == pytest.approx([1.0, 1.05, 0.95, 2.5], rel=1e-12)
    assert found.order == pytest.approx(1.0, abs=0.01)
    assert found.order_all_steps > 1.2            # the fit over every step misleads
    assert found.order_uncertainty == pytest.approx(0.05, abs=0.01)
    gci = found.gci[0]
    assert gci["step"] == 1e-4 and gci["gci"] == pytest.approx(
        1.25 * abs(errors[1] - errors[0]) / (2.0 ** found.order - 1.0))
    floored = analyse(STEPS, [errors[0] / 2.0 ** 0.3, *errors])
    assert not floored.asymptotic and floored.asymptotic_range is None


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
    explicit Euler (order 1), K = 1 AB2 (order 2). Over 5-80 ms the K = 1 local orders are
    2.00, 2.01, 2.06 and 2.35: the range stops at 40 ms. The reference-free order and
    Richardson's errors agree with the reference run's where it is asymptotic. Over two steps
    only there is no range, and the summary says so. Tolerances: the measured drift of the
    local orders at these steps (K = 0: 1.05 to 1.15)."""
    from flexcosim.studies.step_size import StudyConfig, run_study, summary_lines, write_results

    steps = [5e-3, 1e-2, 2e-2, 4e-2, 8e-2]
    config = StudyConfig(oscillator, steps, ["jacobi"], extrapolation=[0, 1], stop_time=1.0,
                         reference_step=1e-4, bound=100.0)
    result = run_study(config, out=tmp_path, workers=1)
    for series, order, high in (("jacobi", 1.0, 8e-2), ("jacobi, K=1", 2.0, 4e-2)):
        row = result.verification(series)
        assert row["asymptotic"] and row["asymptotic_range"] == [5e-3, high]
        assert row["order"] == pytest.approx(order, abs=0.15)
        assert row["richardson_order"] == pytest.approx(row["order"], abs=0.1)
        assert row["safety_factor"] == SAFETY_FACTOR_VERIFIED
        assert len(row["gci"]) == len(row["richardson_steps"]) - 1
        in_range = [r for r in result.runs if r["series"] == series and r["step"] <= high]
        assert np.allclose([r["richardson_error_theta_rms"] for r in in_range],
                           [r["error_theta_rms"] for r in in_range], rtol=0.15)
    lines = summary_lines(result)
    assert not any("not in the asymptotic range" in line for line in lines)
    import json

    data = json.loads(write_results(result, tmp_path)[1].read_text())
    rows = {row["series"]: row for row in data["verification"]}
    for key in ("order", "local_orders", "asymptotic_range", "asymptotic"):
        assert all(key in row for row in rows.values())
    assert math.isclose(rows["jacobi"]["order"], result.order("jacobi"))
    short = run_study(StudyConfig(oscillator, [4e-2, 8e-2], ["jacobi"], extrapolation=[0, 1],
                                  stop_time=1.0, reference_step=1e-4, bound=100.0),
                      out=tmp_path, workers=1)
    assert short.executed == 0                     # the same runs, from the store
    assert not short.verification("jacobi")["asymptotic"]
    assert all("not in the asymptotic range" in line for line in summary_lines(short)[:2])
