"""Real-time pacing (flexcosim.master.pacing, docs/cosimulation.md#real-time-pacing): the pacer's
figures on a clock of the test's own, then real runs paced to the wall clock, whose wall
time the test measures itself (the wall clock is the feature here). The runs take a coarse
step, 10 ms, that a loaded machine keeps up with; the tolerance is the issue's 2 % of the
simulated time."""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from flexcosim.master.adaptive import AdaptiveSettings
from flexcosim.master.execution import Master
from flexcosim.master.pacing import RealTimePacer, check_factor
from flexcosim.runs.replaced_run import run_system
from flexcosim.system.model import SystemDefinitionError
from flexcosim.system.ssp import read_system

ARCHIVE = "example1-ladrc.ssp"  # a linear law, bounded at 10 ms
STEP = 0.01
WALL_TOLERANCE = 0.02  # of the simulated span


class ManualClock:
    """A wall clock that advances only when told (and when slept on)."""

    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now

    def sleep(self, seconds: float) -> None:
        self.now += seconds + 1e-4  # every sleep wakes 0.1 ms late


def test_the_pacer_sleeps_to_each_step_start_and_counts_the_late_ones() -> None:
    clock = ManualClock()
    pacer = RealTimePacer(2.0, clock=clock, sleep=clock.sleep)
    pacer(0.0)                  # the start: t = 0 s is now
    clock.now += 0.002          # a step of 0.01 s computed in 2 ms: due 5 ms after the start
    pacer(0.01)
    clock.now += 0.008          # the next in 8 ms: 3 ms late (due at 10 ms, now 13.1 ms)
    pacer(0.02)
    summary = pacer.summary()
    assert (summary.steps, summary.overruns) == (2, 1)
    assert summary.jitter_p50 == pytest.approx(1e-4) and summary.jitter_max == pytest.approx(3.1e-3)
    assert summary.achieved == pytest.approx(0.02 / 0.0131)
    assert "1 overruns of 2 steps" in summary.text()
    assert summary.warning().startswith("the machine did not keep up with --real-time 2: 1 of 2 "
                                        "steps started late")


@pytest.mark.parametrize("factor", [0, -1.0, float("nan"), float("inf"), True])
def test_a_factor_that_is_not_a_positive_number_is_refused_in_one_line(factor) -> None:
    with pytest.raises(ValueError) as refusal:
        check_factor(factor)
    assert str(refusal.value) == (f"--real-time {factor!r}: give a positive factor (1 = real "
                                  "time, 2 = twice as fast)")


class Stamps:
    """A row observer after the pacer: the wall clock at each recorded point."""

    def __init__(self) -> None:
        self.points: list[tuple[float, float]] = []

    def __call__(self, t: float, row: object) -> None:
        self.points.append((t, time.perf_counter()))

    def wall_span(self) -> tuple[float, float]:
        (t0, w0), (t1, w1) = self.points[0], self.points[-1]
        return t1 - t0, w1 - w0


@pytest.mark.parametrize("factor, stop_time", [(1.0, 5.0), (2.0, 4.0)])
def test_a_paced_run_takes_its_simulated_time_over_the_factor(built: Path, factor: float,
                                                              stop_time: float) -> None:
    pacer, stamps = RealTimePacer(factor), Stamps()
    master = Master(read_system(built / "ssp" / ARCHIVE), step_size=STEP)
    result = master.run(stop_time=stop_time, observers=[pacer, stamps])
    assert result.ok
    simulated, wall = stamps.wall_span()
    assert simulated == pytest.approx(stop_time)
    assert abs(wall - simulated / factor) <= WALL_TOLERANCE * simulated / factor
    summary = pacer.summary()
    assert summary.steps == round(stop_time / STEP)
    assert abs(summary.achieved - factor) <= WALL_TOLERANCE * factor


def test_the_adaptive_loop_is_paced_too(built: Path) -> None:
    """The native twin (its state get/set are cheap) at a loose tolerance, with the
    extrapolation estimate (one recorded point per accepted step; the doubling estimate
    records each step's midpoint too, after the whole step: docs/cosimulation.md#real-time-pacing)."""
    pacer, stamps = RealTimePacer(1.0), Stamps()
    master = Master(read_system(built / "ssp" / "native" / ARCHIVE), step_size=STEP,
                    adaptive=AdaptiveSettings(rtol=1e-2, atol=1e-3, estimate="extrapolation"))
    result = master.run(stop_time=2.0, observers=[pacer, stamps])
    assert result.ok and result.steps.n_accepted == pacer.summary().steps == result.n_rows - 1
    simulated, wall = stamps.wall_span()
    assert abs(wall - simulated) <= WALL_TOLERANCE * simulated


def test_run_system_refuses_to_pace_the_compiled_core(built: Path) -> None:
    with pytest.raises(SystemDefinitionError) as refusal:
        run_system(built / "ssp" / ARCHIVE, stop_time=0.1, step_size=STEP, core="compiled",
                   pacer=RealTimePacer())
    assert str(refusal.value) == ("real-time pacing: the compiled stepping core cannot be paced "
                                  "(it tells no observer); use core 'auto' or 'python'")
