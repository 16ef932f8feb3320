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


@pytest.mark.parametrize("order", [1, 2])
def test_the_extrapolator_averages_a_polynomial_exactly_over_unequal_steps(order: int) -> None:
    """Past communication points at unequal spacings (an adaptive run's) and a coming step of
    yet another length: the Extrapolator's values are the exact mean over the coming step of a
    polynomial of degree K sampled at those points (the antiderivative, by hand), to rounding."""
    from flexcosim.master.extrapolation import Extrapolator

    coefficients = [0.4, -2.0, 3.0][:order + 1]  # p(t) = 0.4 - 2 t + 3 t^2, up to degree K

    def p(t: float) -> float:
        return sum(c * t ** k for k, c in enumerate(coefficients))

    def antiderivative(t: float) -> float:
        return sum(c * t ** (k + 1) / (k + 1) for k, c in enumerate(coefficients))

    extrapolator = Extrapolator(None, order, step=0.0, stop=10.0)
    for time in (0.0, 0.013, 0.0171, 0.029):  # spacings 13, 4.1 and 11.9 ms
        extrapolator.record(time, [p(time), 2.0 * p(time)])
    extrapolator.step = 0.0063
    start, end = 0.029, 0.029 + 0.0063
    mean = (antiderivative(end) - antiderivative(start)) / (end - start)
    assert extrapolator.extrapolated(start) == pytest.approx([mean, 2.0 * mean], rel=1e-13)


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


def test_order_0_is_the_hold_and_multi_rate_is_refused(oscillator: Path) -> None:
    held = Master(read_archive(oscillator), step_size=1e-2, algorithm="jacobi", core="python").run()
    zero = Master(read_archive(oscillator), step_size=1e-2, algorithm="jacobi",
                  extrapolation=0).run()
    assert np.array_equal(held.data, zero.data)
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
                 "--input-derivatives", "--output", str(out)]) == 1
    error = capsys.readouterr().err.strip()
    assert error.count("\n") == 0 and "--input-derivatives is not supported with --extrap" in error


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


#: LADRC's continuous reading, 0.1 s: steps 4 us - 0.256 ms (doubling), errors on the 0.256 ms
#: grid against Gauss-Seidel at 0.5 us with the highest K compared (error 1/64 of the 4 us
#: run's at order 2 and below)
LADRC_STEPS = [2.56e-4 / 2 ** j for j in range(6, -1, -1)]
LADRC_STOP = 0.1


def _ladrc_theta(built: Path, step: float, algorithm: str, order: int) -> np.ndarray:
    system = read_archive(built / "ssp" / "native" / "example1-ladrc.ssp")
    system.components["controller"].parameters["reading"] = 2
    result = Master(system, step_size=step, algorithm=algorithm, extrapolation=order,
                    record=["plant.theta"]).run(stop_time=LADRC_STOP)
    assert result.ok, result.error
    grid = np.arange(0.0, LADRC_STOP + 1e-12, LADRC_STEPS[-1])
    return np.interp(grid, result.data["time"], result.data["plant.theta"])


@pytest.fixture(scope="module")
def ladrc_reference(built: Path) -> np.ndarray:
    return _ladrc_theta(built, 5e-7, "gauss-seidel", 2)


@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
@pytest.mark.parametrize("order", [1, 2])
def test_extrapolation_is_order_2_asymptotically_on_the_robot(
        built: Path, ladrc_reference: np.ndarray, algorithm: str, order: int) -> None:
    """Example 1, LADRC, continuous reading (docs/cosimulation.md#controller-reading), RMS
    theta error: every local order from 4 us to 0.256 ms is 2 +- 0.1 under both schemes with
    K = 1 (measured 2.018, 2.004, 2.001, 2.000, 2.001, 2.002), the outputs read at the
    exchanged inputs. Before, u was read after the means over the coming step were set,
    half a step late: local orders 0.81 ... 2.25 (Jacobi), 1.20 ... 1.81 (Gauss-Seidel).
    K = 2 is order 2 as well (measured 2.016 ... 1.982): the torque enters the hub angle
    through two integrations within a step, and a held mean leaves an O(h^3) local error
    there, whatever the degree of the extrapolation (docs/cosimulation.md#input-extrapolation)."""
    errors = [float(np.sqrt(np.mean((_ladrc_theta(built, h, algorithm, order)
                                     - ladrc_reference) ** 2))) for h in LADRC_STEPS]
    local = [math.log(errors[i + 1] / errors[i]) / math.log(2.0) for i in range(len(errors) - 1)]
    assert local == pytest.approx([2.0] * len(local), abs=0.1), local
    held_error = float(np.sqrt(np.mean((_ladrc_theta(built, LADRC_STEPS[-1], algorithm, 0)
                                        - ladrc_reference) ** 2)))
    assert errors[-1] < held_error / 4.0  # measured 6.1x below the hold at 0.256 ms


def test_recorded_inputs_are_what_each_scheme_reads_them_at(built: Path) -> None:
    """With K = 1 a row's plant.tau is the value the plant holds when it is read: under
    Gauss-Seidel the exchanged controller.u of the same row (the means are set after the
    reads), under Jacobi, whose reads come first, the line through the two previous exchanged
    values at the row's time, 2 u[k-1] - u[k-2] (held, K = 0: u[k-1])."""
    system = read_archive(built / "ssp" / "native" / "example1-ladrc.ssp")
    system.components["controller"].parameters["reading"] = 2
    rows = {}
    for algorithm in ("jacobi", "gauss-seidel"):
        result = Master(system, step_size=1e-3, algorithm=algorithm, extrapolation=1,
                        record=["plant.tau", "controller.u"]).run(stop_time=0.05)
        assert result.ok, result.error
        rows[algorithm] = result.data["plant.tau"], result.data["controller.u"]
    tau, u = rows["gauss-seidel"]
    assert np.array_equal(tau, u)
    tau, u = rows["jacobi"]
    assert tau[1] == u[0]
    assert tau[2:] == pytest.approx(2.0 * u[1:-1] - u[:-2], rel=1e-12, abs=1e-12)
