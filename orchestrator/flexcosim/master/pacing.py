"""Real-time pacing: a row observer of the stepping loop that sleeps until each macro step's
start time on the wall clock, and measures how well the run kept to it.

The communication point t is due on the wall clock at ``wall_0 + (t - t_0) / factor``
(``factor`` 1: real time; 2: twice as fast). The loop tells its row observers of each
recorded point after the step that ends there (every step by default, every output
interval with one; each accepted step of an adaptive run), so the pacer, told of t, waits
until t is due and the next step starts then. A point already due when it is told of it is
an *overrun* (the step took longer than its share of the wall clock); the *jitter* of a step
start is how late it starts after its due time (the sleep's own lateness, or the overrun).
``start``, ``before_step`` and ``summary`` are the interface of any stepping loop (a session
calls them itself); docs/cosimulation.md#real-time-pacing.
"""

from __future__ import annotations

import math
import time as wallclock
from collections.abc import Callable
from dataclasses import dataclass


def check_factor(factor: float) -> float:
    """``factor`` as a float if it is a positive finite number, else ValueError (one line)."""
    if isinstance(factor, bool) or not isinstance(factor, int | float) \
            or not (math.isfinite(factor) and factor > 0):
        raise ValueError(f"--real-time {factor!r}: give a positive factor (1 = real time, "
                         "2 = twice as fast)")
    return float(factor)


def _percentile(ordered: list[float], share: float) -> float:
    """The nearest-rank percentile of sorted values (0 for none)."""
    if not ordered:
        return 0.0
    return ordered[min(len(ordered) - 1, max(0, math.ceil(share * len(ordered)) - 1))]


@dataclass(frozen=True)
class PacingSummary:
    """How a paced run kept to the wall clock: the factor asked and achieved (simulated
    seconds per wall second over the paced span), the paced steps, the overruns among them,
    and the jitter of the step starts [s] (p50, p99, max)."""

    factor: float
    achieved: float
    steps: int
    overruns: int
    jitter_p50: float
    jitter_p99: float
    jitter_max: float

    @property
    def kept_up(self) -> bool:
        """No step started later than it was due because the previous one took too long."""
        return self.overruns == 0

    def text(self) -> str:
        """The words the run's summary line adds."""
        return (f"real time x{self.factor:g}: achieved x{self.achieved:.4g}, {self.overruns} "
                f"overruns of {self.steps} steps, jitter of step starts p50 "
                f"{self.jitter_p50 * 1e3:.3g} ms, p99 {self.jitter_p99 * 1e3:.3g} ms, max "
                f"{self.jitter_max * 1e3:.3g} ms")

    def warning(self) -> str | None:
        """One line when the machine did not keep up (None when it did)."""
        if self.kept_up:
            return None
        return (f"the machine did not keep up with --real-time {self.factor:g}: {self.overruns} "
                f"of {self.steps} steps started late (achieved x{self.achieved:.4g}, max "
                f"{self.jitter_max * 1e3:.3g} ms late); use a longer step or a lower factor")


class RealTimePacer:
    """Paces communication points to the wall clock (see the module docstring).

    Used as a row observer (``pacer(time, row)``: the first call starts the clock, each later
    one is ``before_step``), or driven directly by ``start(t0)`` and ``before_step(t)``.
    ``clock`` and ``sleep`` default to ``time.perf_counter`` and ``time.sleep``.
    """

    def __init__(self, factor: float = 1.0, clock: Callable[[], float] = wallclock.perf_counter,
                 sleep: Callable[[float], None] = wallclock.sleep) -> None:
        self.factor = check_factor(factor)
        self.clock, self.sleep = clock, sleep
        self.started = False
        self.t0 = self.wall0 = 0.0
        self.last_time = self.last_wall = 0.0
        self.lateness: list[float] = []
        self.overruns = 0

    def start(self, time: float) -> None:
        """The simulated time ``time`` is now on the wall clock."""
        self.t0 = self.last_time = time
        self.wall0 = self.last_wall = self.clock()
        self.started = True

    def before_step(self, time: float) -> None:
        """Wait until the step that starts at ``time`` is due (return at once if it is late)."""
        due = self.wall0 + (time - self.t0) / self.factor
        now = self.clock()
        if now > due:
            self.overruns += 1
        else:
            self.sleep(due - now)
            now = self.clock()
        self.lateness.append(now - due)
        self.last_time, self.last_wall = time, now

    def __call__(self, time: float, row: object = None) -> None:
        if self.started:
            self.before_step(time)
        else:
            self.start(time)

    def summary(self) -> PacingSummary:
        """The figures so far (see PacingSummary)."""
        ordered = sorted(self.lateness)
        span = self.last_wall - self.wall0
        achieved = (self.last_time - self.t0) / span if span > 0 else math.nan
        return PacingSummary(self.factor, achieved, len(ordered), self.overruns,
                             _percentile(ordered, 0.5), _percentile(ordered, 0.99),
                             ordered[-1] if ordered else 0.0)
