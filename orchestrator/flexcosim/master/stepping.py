"""The stepping loop of the master: step the components, exchange, tell the observers.

Time is an integer step counter (the k-th communication point is ``t0 + k h``, the last one
the stop time exactly, docs/cosimulation.md). After each base step the loop runs the
schedule's exchange and, on sampled steps (every output interval and at the stop time),
gathers the recorded row and hands it to the row observers (the finiteness check, then the
recorder); a progress observer hears the fraction done every 1 %. A stop request (set by a
signal handler) is honoured between steps, never inside an FMI call.

The loop allocates no container but the recorded row and looks nothing up by name: it uses
the instances' pre-bound calls (flexcosim.master.fmu_instance) and the compiled exchanges
(flexcosim.master.exchange).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from flexcosim.master.exchange import Schedule
from flexcosim.master.fmu_instance import CosimError, FmuInstance

RowObserver = Callable[[float, list[float]], None]


@dataclass(frozen=True)
class TimeGrid:
    """Communication points ``start + k step`` for k < n_full, then the stop time."""

    start: float
    stop: float
    step: float
    n_steps: int           # base steps, the shortened last one included
    last_step: float       # length of a shortened last step, 0 if the grid ends on a point

    @classmethod
    def between(cls, start: float, stop: float, step: float) -> TimeGrid:
        span = stop - start
        n_full = math.floor(span / step * (1.0 + 1e-12))
        remainder = span - n_full * step
        last = 0.0 if remainder <= 1e-9 * step else remainder
        return cls(start, stop, step, n_full + (1 if last else 0), last)


class StopRequest:
    """A flag a signal handler sets; the loop ends at the next step with ``RunInterruptedError``."""

    def __init__(self) -> None:
        self.signal: int | None = None

    def __call__(self, signal: int, frame: object = None) -> None:
        self.signal = signal


class RunInterruptedError(Exception):
    """The run was stopped by a request (a signal) at ``time``."""

    def __init__(self, time: float, signal: int) -> None:
        super().__init__(f"interrupted at t = {time:.9g} s")
        self.time = time
        self.signal = signal


def finite_check(plan: Sequence[tuple[object, int, FmuInstance]]) -> RowObserver:
    """A row observer: a NaN or an infinity among the recorded values ends the run."""

    def check(time: float, values: list[float]) -> None:
        total = sum(values)
        if total - total != 0.0:  # a NaN or an infinity among them (or an overflowing sum)
            for (_, i, instance), value in zip(plan, values):
                if value - value != 0.0:
                    raise CosimError(instance.name, "output check", time,
                                     f"{instance.output_names[i]} = {value} is not finite")

    return check


@dataclass
class LoopState:
    """What the loop has done: steps completed and the time reached (for summaries)."""

    steps_done: int = 0
    time: float = 0.0


class SteppingLoop:
    """The loop over a time grid, for one wiring and schedule."""

    def __init__(self, instances: list[FmuInstance], multiples: list[int], schedule: Schedule,
                 plan: Sequence[tuple[object, int, FmuInstance]], sample_every: int) -> None:
        # per pattern of components at a point: those instances, with their pre-bound call
        self.stepping = [[(i.do_step_call, i.step_start, i.step_length, m, i)
                          for i, m, due in zip(instances, multiples, pattern) if due]
                         for pattern in schedule.due]
        self.schedule = schedule
        self.plan = [(array, index) for array, index, _ in plan]
        self.sample_every = sample_every

    def sample(self, reread: list[FmuInstance]) -> list[float]:
        """The recorded row now: re-read the instances that need it, gather the values."""
        for instance in reread:
            instance.get_outputs()
        return [array[i] for array, i in self.plan]

    def run(self, grid: TimeGrid, row_observers: list[RowObserver], done: LoopState,
            progress: Callable[[float], None] | None = None,
            stop: StopRequest | None = None, first: int = 0, until: int | None = None) -> None:
        """Step from the grid's start to its stop; ``done`` gets the steps completed (with
        their exchange and sample), also when an error or a stop request ends the run.
        ``first``, ``until``: only the base steps first, ..., until - 1 of the grid (a step-wise
        session steps one at a time, the same code as a whole run)."""
        t0, h, t_stop, n_points = grid.start, grid.step, grid.stop, grid.n_steps
        stepping, sample_every, plan = self.stepping, self.sample_every, self.plan
        rates = self.schedule.rates
        phase = self.schedule.pattern(first)  # the pattern at the first point (the start: all)
        until = n_points if until is None else until
        after = [(e.run, e.reread) for e in self.schedule.after]
        final = (self.schedule.final.run, self.schedule.final.reread)
        progress_every = max(1, n_points // 100) if progress is not None else n_points + 1
        stop = stop or StopRequest()
        k = first
        try:
            for k in range(first, until):
                t = t0 + k * h
                k_next = k + 1
                last = k_next == n_points
                end = t_stop if last else t0 + k_next * h
                for call, start, length, m, instance in stepping[phase]:
                    own_end = end if m == 1 else t_stop if k + m >= n_points else t0 + (k + m) * h
                    start.value = t
                    length.value = own_end - t
                    status = call()
                    if status:
                        instance.check(instance.calls.name("DoStep"), status, t)
                    instance.time = own_end
                phase = 0  # the pattern of the next point (Schedule.pattern, inlined)
                for bit, multiple in rates:
                    if k_next % multiple == 0:
                        phase |= bit
                exchange, reread = final if last else after[phase]
                exchange()
                if k_next % sample_every == 0 or last:
                    for instance in reread:
                        instance.get_outputs()
                    row = [array[i] for array, i in plan]
                    for observe in row_observers:
                        observe(end, row)
                if k_next % progress_every == 0:
                    progress(k_next / n_points)
                if stop.signal is not None and not last:
                    k = k_next
                    raise RunInterruptedError(end, stop.signal)
            k = until
        finally:
            done.steps_done, done.time = k, (t_stop if k == n_points else t0 + k * h)
