"""The master's input extrapolation (flexcosim.master.extrapolation): the pure weights, and the
orders it gives on real FMUs whose co-simulation is a known method (tests/helpers/analytic_fmus.py:
the split oscillator is explicit Euler under a zero-order hold, Adams-Bashforth with
extrapolation)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from analytic_fmus import oscillator_ssp

from flexcosim.master.execution import ExtrapolationUnsupportedError, Master
from flexcosim.master.extrapolation import check_order, mean_weights
from flexcosim.runs.checks import read_archive


@pytest.mark.parametrize(("order", "expected"), [
    (0, [1.0]), (1, [1.5, -0.5]), (2, [23 / 12, -16 / 12, 5 / 12])])
def test_uniform_weights_are_adams_bashforth(order: int, expected: list[float]) -> None:
    times = [-k * 0.1 for k in range(order + 1)]
    assert mean_weights(times, 0.0, 0.1) == pytest.approx(expected, rel=1e-13)


def test_weights_average_the_interpolating_polynomial_exactly() -> None:
    """On a non-uniform grid: against numpy's own polynomial through the points, integrated."""
    times = [0.3, 0.17, 0.05]
    values = [0.7, -1.2, 2.5]
    coefficients = np.polyfit(times, values, 2)
    antiderivative = np.polyint(coefficients)
    start, end = 0.3, 0.42
    mean = (np.polyval(antiderivative, end) - np.polyval(antiderivative, start)) / (end - start)
    weights = mean_weights(times, start, end)
    assert sum(w * v for w, v in zip(weights, values)) == pytest.approx(mean, rel=1e-12)
    assert mean_weights(times, start, start) == pytest.approx([1.0, 0.0, 0.0], abs=1e-15)


def test_orders_outside_0_1_2_are_refused() -> None:
    for bad in (3, -1, True):
        with pytest.raises(ValueError, match="--extrapolation"):
            check_order(bad)


@pytest.fixture(scope="module")
def oscillator(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return oscillator_ssp(tmp_path_factory.mktemp("oscillator"))


def _final_error(ssp: Path, step: float, algorithm: str, order: int) -> float:
    result = Master(read_archive(ssp), step_size=step, algorithm=algorithm,
                    extrapolation=order).run()
    assert result.ok, result.error
    return abs(float(result.data["plant.theta"][-1] - result.data["plant.r"][-1]))


@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
def test_extrapolation_raises_the_order_of_a_smooth_coupling(oscillator: Path,
                                                              algorithm: str) -> None:
    """Error at t = 1 s of theta against cos(2 pi t), steps 5 and 2.5 ms: explicit Euler
    (order 1) under the hold, Adams-Bashforth 2 (order 2) with K = 1; K = 2 starts with one
    Euler and one AB2 step (too few past points), which keeps it at order 2 (measured 1.88 at
    these steps, local orders rising towards 2). Tolerances 0.1: the local order's
    pre-asymptotic drift measured at these steps (1.035, 2.061)."""
    orders = []
    for k in (0, 1, 2):
        coarse, fine = (_final_error(oscillator, h, algorithm, k) for h in (5e-3, 2.5e-3))
        orders.append(math.log2(coarse / fine))
    assert orders[0] == pytest.approx(1.0, abs=0.1)
    assert orders[1] == pytest.approx(2.0, abs=0.1)
    assert 1.8 <= orders[2] <= 2.1
    assert _final_error(oscillator, 2.5e-3, algorithm, 2) < _final_error(oscillator, 2.5e-3,
                                                                          algorithm, 0) / 100


def test_order_0_is_the_hold_and_the_compiled_core_and_multi_rate_are_refused(
        oscillator: Path) -> None:
    held = Master(read_archive(oscillator), step_size=1e-2, algorithm="jacobi", core="python").run()
    zero = Master(read_archive(oscillator), step_size=1e-2, algorithm="jacobi",
                  extrapolation=0).run()
    assert np.array_equal(held.data, zero.data)
    with pytest.raises(ExtrapolationUnsupportedError, match="compiled stepping core"):
        Master(read_archive(oscillator), step_size=1e-2, extrapolation=1, core="compiled")
    system = read_archive(oscillator)
    system.components["controller"].step_multiple = 2
    with pytest.raises(ExtrapolationUnsupportedError, match="controller every 2 steps"):
        Master(system, step_size=1e-2, extrapolation=2)


def test_the_run_command_extrapolates_and_refuses_in_one_line(
        oscillator: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from flexcosim.cli.main import main

    out = tmp_path / "run.csv"
    assert main(["run", str(oscillator), "--step", "0.01", "--extrapolation", "1",
                 "--output", str(out)]) == 0
    assert "(gauss-seidel, extrapolation 1)" in capsys.readouterr().out
    assert main(["run", str(oscillator), "--step", "0.01", "--extrapolation", "1",
                 "--core", "compiled", "--output", str(out)]) == 1
    error = capsys.readouterr().err.strip()
    assert error.count("\n") == 0 and "--extrapolation 1 is not supported by the compiled" in error


def test_a_study_runs_each_extrapolation_order_as_a_series(oscillator: Path) -> None:
    """Two series (Jacobi with K = 0 and 1) against a K = 1 reference at 0.1 ms; their
    orders over 2.5-10 ms are those of explicit Euler and AB2 (tolerance 0.1, as above)."""
    from flexcosim.studies.step_size import StudyConfig, run_study

    result = run_study(StudyConfig(oscillator, [2.5e-3, 5e-3, 1e-2], ["jacobi"],
                                   extrapolation=[1, 0], stop_time=1.0, reference_step=1e-4),
                       workers=1)
    assert result.groups() == [("jacobi", None), ("jacobi, K=1", None)]
    assert {r["extrapolation"] for r in result.runs} == {0, 1}
    assert result.references[0]["series"] == "gauss-seidel, K=1"
    assert result.order("jacobi") == pytest.approx(1.0, abs=0.1)
    assert result.order("jacobi, K=1") == pytest.approx(2.0, abs=0.1)


@pytest.mark.parametrize("command", [
    ["sweep", "--vary", "plant.theta0=0.5:1", "--samples", "1"],
    ["robustness", "--axis", "plant.theta0=0.5:1:2"]])
def test_sweep_and_robustness_run_with_the_extrapolation_given(
        oscillator: Path, tmp_path: Path, command: list[str]) -> None:
    """The order reaches the runs: it is in every stored spec (and so in the run keys)."""
    import json

    from flexcosim.cli.main import main

    kind, *options = command
    assert main([kind, str(oscillator), *options, "--extrapolation", "1", "--step", "0.01",
                 "--stop-time", "0.5", "--bound", "10", "--workers", "1", "--no-plots",
                 "--out", str(tmp_path)]) == 0
    specs = [json.loads(line)["spec"] for line in (tmp_path / "runs.jsonl").read_text().splitlines()]
    assert specs and all(spec["extrapolation"] == 1 for spec in specs)
