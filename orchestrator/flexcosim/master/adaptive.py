"""The adaptive macro step: error estimate, PI step control, rejection with rollback.

Each macro step from t tries a length H (cut so that it lands on the next sample instant
of every fixed-period component and on the stop time), estimates its error
(flexcosim.master.step_control: by default each input's prediction over the step against
the value its source delivers at the step's end, which costs no FMU call beyond the step's
own doSteps; or step doubling, or the difference of two input extrapolation orders), and
accepts it when the scaled error is at most 1; otherwise it restores every FMU's state taken
at t (fmi2SetFMUstate, with the master's own value arrays) and retries a shorter step: an
accepted step costs one doStep per FMU, a rejected one that and a restore. Without
canGetAndSetFMUstate in every FMU there is no rollback: the step is accepted and the next
one shrinks. A component with a step multiple m > 1 keeps the fixed
period m * base step (a digital controller's sampling) and steps only on its instants.
With input extrapolation (flexcosim.master.extrapolation, Lagrange polynomials through the past
communication points, which are unequal here) the inputs are set again at the start of every
attempt over its own length. Every attempt is logged (``StepLog``).
docs/cosimulation.md#adaptive-macro-step.
"""

from __future__ import annotations

import ctypes
import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

from flexcosim.master.exchange import CompiledExchange, gauss_seidel_exchange, jacobi_exchange
from flexcosim.master.extrapolation import Extrapolator
from flexcosim.master.fmu_instance import CosimError, FmuInstance
from flexcosim.master.step_control import (
    ESTIMATES,
    PIController,
    doubling_error,
    extrapolation_error,
    predicted,
    prediction_error,
    prediction_order,
    prediction_weight,
)
from flexcosim.master.stepping import LoopState, RowObserver, RunInterruptedError, StopRequest
from flexcosim.master.wiring import Wiring
from flexcosim.system.model import SystemDefinitionError

MAX_FORCED = 10  # accepted steps in a row at --min-step with the error above 1 before the run ends


class MinStepError(CosimError):
    """The scaled error stays above 1 at the smallest macro step (--min-step), MAX_FORCED
    steps in a row: the run cannot keep to the tolerance, so it ends (rows recorded so far kept)."""

    def __init__(self, t: float, err: float, min_step: float) -> None:
        super().__init__("adaptive step", "macro step", t,
                         f"scaled error {err:.3g} > 1 at --min-step {min_step:g} s for {MAX_FORCED} "
                         "steps in a row: loosen --rtol/--atol or lower --min-step")


@dataclass(frozen=True)
class AdaptiveSettings:
    """The options of an adaptive run (``None``: derived from the base step, see ``resolve``).

    ``estimate``: "prediction" (the default), "doubling" or "extrapolation"; ``rollback``:
    False never restores a state (accept and shrink), as without canGetAndSetFMUstate;
    ``replay``: take exactly these communication points, no estimate (to reproduce an
    adaptive run's accepted steps: its ``StepLog.points``).
    """

    rtol: float = 1e-4
    atol: float = 1e-4
    min_step: float | None = None
    max_step: float | None = None
    initial_step: float | None = None
    estimate: str = "prediction"
    rollback: bool = True
    replay: tuple[float, ...] | None = None

    def resolve(self, base_step: float, span: float, end: float | None = None
                ) -> AdaptiveSettings:
        """Fill the defaults (initial = base step, min = base / 1000 but no shorter than a
        step that advances the time at the run's ``end``, default ``span``; max = 100 base,
        cut to the run) and check every value; a refusal names the option."""
        self._check_given()
        initial = self.initial_step if self.initial_step is not None else base_step
        minimum = self.min_step if self.min_step is not None else min(initial, base_step) / 1000
        end = span if end is None else end
        if self.min_step is None and math.isfinite(end) and math.isfinite(minimum):
            minimum = max(minimum, shortest_step(end))
        maximum = self.max_step if self.max_step is not None else max(initial, 100 * base_step)
        maximum = min(maximum, span)
        for name, value in (("--min-step", minimum), ("--max-step", maximum),
                            ("--initial-step", initial)):
            if not (value > 0.0 and math.isfinite(value)):
                raise SystemDefinitionError(f"{name} {value!r}: must be a positive number of seconds")
        _check_lower_bound(end, initial, self.min_step)
        if not minimum <= maximum:
            raise SystemDefinitionError(
                f"--min-step {minimum:g}: must not exceed --max-step {maximum:g}"
                + ("" if self.max_step is None or self.max_step <= span
                   else f" (--max-step cut to the run's {span:g} s)"))
        if not minimum <= initial <= maximum:
            raise SystemDefinitionError(
                f"--initial-step {initial:g}: must lie within --min-step {minimum:g} and "
                f"--max-step {maximum:g}")
        return AdaptiveSettings(self.rtol, self.atol, minimum, maximum, initial, self.estimate,
                                self.rollback, self.replay)

    def _check_given(self) -> None:
        """The values the user gave, each on its own: tolerances finite and >= 0 (not both
        0), steps finite and > 0, a known estimate."""
        for name, value in (("--rtol", self.rtol), ("--atol", self.atol)):
            if not (value >= 0.0 and math.isfinite(value)):
                raise SystemDefinitionError(f"{name} {value!r}: must be a finite number >= 0")
        if not self.rtol > 0.0 and not self.atol > 0.0:
            raise SystemDefinitionError("--rtol 0 and --atol 0: at least one must be > 0")
        for name, value in (("--initial-step", self.initial_step), ("--min-step", self.min_step),
                            ("--max-step", self.max_step)):
            if value is not None and not (value > 0.0 and math.isfinite(value)):
                raise SystemDefinitionError(f"{name} {value!r}: must be a positive number of seconds")
        if self.estimate not in ESTIMATES:
            raise SystemDefinitionError(f"--error-estimate {self.estimate!r}: choose "
                                        f"{' or '.join(ESTIMATES)}")


def shortest_step(end: float) -> float:
    """The shortest macro step that still advances the time at ``end``, its half included
    (the doubling estimate takes two halves): twice the spacing of doubles there. Below it
    the FMUs refuse the step (t + h == t), or worse: a native controller's sampled gains
    once became 0/0 = nan with fmi2OK for h below 1.5e-162 s."""
    return 2.0 * math.ulp(abs(end))


def _check_lower_bound(end: float, initial: float, min_step: float | None) -> None:
    if not math.isfinite(end):
        return
    bound = shortest_step(end)
    for name, value in (("--initial-step", initial), ("--min-step", min_step)):
        if value is not None and value < bound:
            raise SystemDefinitionError(
                f"{name} {value:g}: below {bound:.3g} s, the shortest step that advances the time "
                f"at the run's end t = {end:g} s (a step or its half for the error estimate: "
                "the FMUs refuse a step that does not advance their time)")


@dataclass
class StepLog:
    """Every attempted macro step: start, length, scaled error (NaN in a replay), accepted;
    the counts of the summary line."""

    start: list[float] = field(default_factory=list)
    length: list[float] = field(default_factory=list)
    error: list[float] = field(default_factory=list)
    accepted: list[bool] = field(default_factory=list)
    points: list[float] = field(default_factory=list)  # communication points reached, halves included
    do_steps: int = 0
    rollbacks: int = 0
    forced: int = 0  # steps taken at --min-step with the scaled error above 1
    estimate: str = ""

    @property
    def n_accepted(self) -> int:
        return sum(self.accepted)

    @property
    def n_rejected(self) -> int:
        return len(self.accepted) - self.n_accepted

    def add(self, start: float, length: float, error: float, accepted: bool) -> None:
        self.start.append(start)
        self.length.append(length)
        self.error.append(error)
        self.accepted.append(accepted)


class _Snapshot:
    """The state of the whole system at a communication point: every FMU's state and the
    master's own values (inputs, outputs, times, the fixed-period counters)."""

    def __init__(self, instances: list[FmuInstance],
                 extrapolators: list[Extrapolator] | None = None) -> None:
        self.instances = instances
        self.extrapolators = extrapolators or []
        self.states = [ctypes.c_void_p() for _ in instances]
        self.values: list[tuple[bytes, bytes]] = []
        self.times: list[float] = []
        self.next_instant: list[int] = []
        self.histories: list[list] = []

    def take(self, next_instant: list[int]) -> None:
        for instance, state in zip(self.instances, self.states):
            instance.get_state(state)
        self.values = [(bytes(i.input_values), bytes(i.output_values)) for i in self.instances]
        self.times = [i.time for i in self.instances]
        self.next_instant = list(next_instant)
        self.histories = [list(e.history) for e in self.extrapolators]

    def restore(self, next_instant: list[int]) -> None:
        for instance, state, (inputs, outputs), time in zip(self.instances, self.states,
                                                            self.values, self.times):
            instance.set_state(state)
            ctypes.memmove(instance.input_values, inputs, len(inputs))
            ctypes.memmove(instance.output_values, outputs, len(outputs))
            instance.time = time
        next_instant[:] = self.next_instant
        for extrapolator, history in zip(self.extrapolators, self.histories):
            extrapolator.history.clear()
            extrapolator.history.extend(history)

    def free(self) -> None:
        for instance, state in zip(self.instances, self.states):
            instance.free_state(state)


class AdaptiveLoop:
    """Steps a wired, initialised system from t0 to t_stop with adaptive macro steps."""

    def __init__(self, wiring: Wiring, connections, algorithm: str, base_step: float,
                 settings: AdaptiveSettings, plan,
                 extrapolators: dict[int, Extrapolator] | None = None,
                 weight_step: float | None = None) -> None:
        """``base_step``: the run's step (the fixed periods' unit); ``weight_step``: h0 of the
        prediction estimate's weight (H / h0)^2, the archive's own step, so that a tolerance
        means the same whatever step the run is given (default: ``base_step``)."""
        self.wiring = wiring
        self.extrapolators = extrapolators or {}
        if self.extrapolators and any(m > 1 for m in wiring.multiples):
            raise SystemDefinitionError("--extrapolation with --adaptive needs every component to "
                                        f"step every macro step (step multiples {wiring.multiples})")
        self.resets = [(e.wrap(e.instance.set_inputs_call), e)
                       for e in self.extrapolators.values()]
        self.instances = wiring.instances
        self.connections = connections
        self.algorithm = algorithm
        self.settings = settings
        self.base_step = base_step
        self.weight_step = weight_step if weight_step is not None else base_step
        self.periods = [m * base_step if m > 1 else 0.0 for m in wiring.multiples]
        self.plan = [(array, index) for array, index, _ in plan]
        self.exchanges: dict[tuple[bool, ...], CompiledExchange] = {}
        order = max((e.order for e in self.extrapolators.values()), default=0)
        self.controller = PIController(prediction_order(order) if settings.estimate == "prediction"
                                       else ESTIMATES[settings.estimate])
        #: the exchanged inputs at the last accepted points, the prediction's polynomial
        self.past: deque[tuple[float, list[float]]] = deque(maxlen=order + 1)
        self.delivered: tuple[float, list[float]] | None = None
        self.rollback = settings.rollback and all(i.can_get_and_set_state for i in self.instances)
        if settings.estimate == "doubling" and not self.rollback and settings.replay is None:
            lacking = [i.name for i in self.instances if not i.can_get_and_set_state]
            raise SystemDefinitionError(
                "--error-estimate doubling needs fmi2GetFMUstate/SetFMUstate in every FMU "
                f"({', '.join(lacking) or 'rollback off'}); use --error-estimate extrapolation")
        self.exchanged = self._exchanged_outputs()
        self.inputs = self._adaptive_inputs()
        self.forced_in_a_row = 0
        self.log = StepLog(estimate=settings.estimate if settings.replay is None else "replay")

    def _exchanged_outputs(self) -> list[tuple[object, int]]:
        """(output array, index) of every connected output: the values the error is on."""
        return [(source.output_values, out_index)
                for source, targets in zip(self.instances, self.wiring.transfers)
                for out_index, _, _ in targets]

    def _adaptive_inputs(self) -> list[tuple[object, int]]:
        """(input array, index) of every input that both ends step adaptively. A fixed-period
        source's outputs jump on its instants by design, whatever the step; a fixed-period
        target takes its inputs only on its instants, which every step lands on exactly (its
        inputs would otherwise show the change over a whole period as the jump of one step)."""
        return [(target.input_values, in_index)
                for targets, period in zip(self.wiring.transfers, self.periods) if not period
                for _, target, in_index in targets
                if not self.periods[self.instances.index(target)]]

    def _exchange(self, due: tuple[bool, ...]) -> CompiledExchange:
        if due not in self.exchanges:
            self.exchanges[due] = (
                gauss_seidel_exchange(self.wiring, self.connections, list(due), self.extrapolators)
                if self.algorithm == "gauss-seidel"
                else jacobi_exchange(self.wiring, list(due), self.extrapolators))
        return self.exchanges[due]

    def _instant(self, i: int, j: int) -> float:
        """The j-th sample instant of fixed-period component i."""
        return self.t0 + j * self.periods[i]

    def _end_limit(self, t: float, next_instant: list[int]) -> float:
        """The first fixed-period sample instant after t, or the stop time."""
        limit = self.t_stop
        for i, period in enumerate(self.periods):
            if period:
                limit = min(limit, self._instant(i, next_instant[i]))
        return limit

    def _extrapolate_over(self, t: float, t_end: float) -> None:
        """Set the extrapolated inputs again over [t, t_end], the attempt's own length (the
        exchange at t set them over the step that ended there, the only length it knew)."""
        for call, extrapolator in self.resets:
            extrapolator.step, extrapolator.stop = t_end - t, t_end
            status = call()
            if status:
                extrapolator.instance.check("fmi2SetReal", status, t)
            extrapolator.stop = self.t_stop  # the exchange at t_end: over the same length

    def advance(self, t: float, t_end: float, next_instant: list[int]) -> None:
        """One macro step from t to t_end: step the due components, exchange at t_end."""
        self._extrapolate_over(t, t_end)
        for i, (instance, period) in enumerate(zip(self.instances, self.periods)):
            if period == 0.0:
                own_end = t_end
            elif instance.time == t and self._instant(i, next_instant[i] - 1) == t:
                own_end = min(self._instant(i, next_instant[i]), self.t_stop)
            else:
                continue
            instance.step_start.value = t
            instance.step_length.value = own_end - t
            status = instance.do_step_call()
            self.log.do_steps += 1
            if status:
                instance.check(instance.calls.name("DoStep"), status, t)
            instance.time = own_end
        due = []
        for i, period in enumerate(self.periods):
            at_point = period == 0.0 or t_end == self._instant(i, next_instant[i]) \
                or t_end == self.t_stop
            if period and t_end == self._instant(i, next_instant[i]):
                next_instant[i] += 1
            due.append(at_point)
        compiled = self._exchange(tuple(due))
        compiled.run()
        for instance in compiled.reread:
            instance.get_outputs()

    def _values(self) -> list[float]:
        return [array[index] for array, index in self.exchanged]

    def _held_inputs(self) -> list[float]:
        return [array[index] for array, index in self.inputs]

    def run(self, t0: float, t_stop: float, row_observers: list[RowObserver], done: LoopState,
            progress: Callable[[float], None] | None = None,
            stop: StopRequest | None = None) -> None:
        """Step from t0 to t_stop; rows go to the observers after every accepted macro step."""
        self.t0, self.t_stop = t0, t_stop
        stop = stop or StopRequest()
        next_instant = [1] * len(self.instances)
        snapshot = (_Snapshot(self.instances, list(self.extrapolators.values()))
                    if self.rollback else None)
        points = iter(self.settings.replay) if self.settings.replay is not None else None
        t, h, err_prev, grow = t0, self.settings.initial_step, None, True
        self.past.append((t0, self._held_inputs()))
        next_report = 0.01
        try:
            while t < t_stop:
                if points is not None:
                    t = self._replay_step(t, next(points, t_stop), next_instant, row_observers)
                else:
                    t, h, err_prev, grow = self._adaptive_step(t, h, err_prev, grow, next_instant,
                                                               snapshot, row_observers)
                done.steps_done, done.time = self.log.n_accepted, t
                if progress is not None and (t - t0) >= next_report * (t_stop - t0):
                    progress((t - t0) / (t_stop - t0))
                    next_report = math.floor((t - t0) / (t_stop - t0) * 100 + 1) / 100
                if stop.signal is not None and t < t_stop:
                    raise RunInterruptedError(t, stop.signal)
        finally:
            if snapshot is not None:
                snapshot.free()

    def _record(self, t: float, row_observers: list[RowObserver]) -> None:
        row = [array[i] for array, i in self.plan]
        for observe in row_observers:
            observe(t, row)

    def _replay_step(self, t: float, t_end: float, next_instant: list[int],
                     row_observers: list[RowObserver]) -> float:
        t_end = min(t_end, self.t_stop)
        self.advance(t, t_end, next_instant)
        self.log.add(t, t_end - t, math.nan, True)
        self.log.points.append(t_end)
        self._record(t_end, row_observers)
        return t_end

    def _target(self, t: float, h: float, next_instant: list[int]) -> float:
        """t + h, cut to the next fixed sample instant or the stop time; a remainder shorter
        than min_step before that limit is taken in this step."""
        limit = self._end_limit(t, next_instant)
        t_end = t + h
        if t_end >= limit - self.settings.min_step:
            return limit
        return t_end

    def _adaptive_step(self, t, h, err_prev, grow, next_instant, snapshot, row_observers):
        """Attempts from t until one is accepted; returns (t reached, next h, its error, grow)."""
        settings, controller = self.settings, self.controller
        while True:
            t_end = self._target(t, h, next_instant)
            length = t_end - t
            if snapshot is not None:
                snapshot.take(next_instant)
            err, rows = self._attempt(t, t_end, next_instant, snapshot)
            # at the smallest step (asked for, or a remainder before a fixed instant) a retry
            # cannot be shorter: the step is taken (the estimate may see the previous step's
            # change, the held inputs of a sampled law), and a run stuck there ends
            forced = err > 1.0 and min(h, length) <= settings.min_step * (1 + 1e-9)
            self.forced_in_a_row = self.forced_in_a_row + 1 if forced else 0
            if self.forced_in_a_row >= MAX_FORCED and snapshot is not None:
                raise MinStepError(t, err, settings.min_step)
            if err <= 1.0 or snapshot is None or forced:
                if self.delivered is not None:
                    self.past.append(self.delivered)
                self.log.forced += forced
                self.log.add(t, length, err, True)
                self.log.points += [time for time, _ in rows]
                for time, row in rows:
                    for observe in row_observers:
                        observe(time, row)
                h_next = (controller.accepted(length, err, err_prev, grow) if err <= 1.0
                          else controller.rejected(length, err))
                h_next = min(max(h_next, settings.min_step), settings.max_step)
                return t_end, h_next, max(err, 1e-10), err <= 1.0
            self.log.add(t, length, err, False)
            snapshot.restore(next_instant)
            self.log.rollbacks += 1
            h = max(controller.rejected(length, err), settings.min_step)
            grow = False

    def _attempt(self, t: float, t_end: float, next_instant: list[int], snapshot):
        """One attempt: (scaled error, the rows to record if it is accepted). Doubling takes
        the whole step, restores the state at t and takes two halves (kept if accepted)."""
        settings = self.settings
        if settings.estimate == "prediction":
            return self._predicted_attempt(t, t_end, next_instant)
        if settings.estimate == "extrapolation":
            held = self._held_inputs()
            self.advance(t, t_end, next_instant)
            err = extrapolation_error(held, self._held_inputs(), settings.rtol, settings.atol)
            return err, [(t_end, self._row())]
        self.advance(t, t_end, next_instant)
        whole = self._values()
        snapshot.restore(next_instant)
        self.log.rollbacks += 1
        t_mid = t + 0.5 * (t_end - t)
        self.advance(t, t_mid, next_instant)
        rows = [(t_mid, self._row())]
        self.advance(t_mid, t_end, next_instant)
        rows.append((t_end, self._row()))
        return doubling_error(whole, self._values(), settings.rtol, settings.atol), rows

    def _predicted_attempt(self, t: float, t_end: float, next_instant: list[int]):
        """The step, and its error: each input's prediction at t_end (the polynomial of the
        coupling's order through the last accepted points; the held value without
        extrapolation) against the value delivered there, weighted by (H / h0)^2."""
        settings = self.settings
        self.advance(t, t_end, next_instant)
        delivered = self._held_inputs()
        times = [time for time, _ in self.past]
        prediction = predicted(times, [values for _, values in self.past], t_end)
        err = prediction_error(prediction, delivered, settings.rtol, settings.atol,
                               prediction_weight(t_end - t, self.weight_step))
        self.delivered = (t_end, delivered)
        return err, [(t_end, self._row())]

    def _row(self) -> list[float]:
        return [array[i] for array, i in self.plan]
