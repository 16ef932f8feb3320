"""A co-simulation driven step by step from Python: the same engine as ``flexcosim.run``.

``flexcosim.open(archive, ...)`` loads and initialises the system as a run does
(flexcosim.master.execution.Master: set up, start, initialise) and then leaves the stepping to
the caller: :meth:`Session.step` is one macro step of the Python loop
(flexcosim.master.stepping.SteppingLoop over one base step: the components step, the
schedule exchanges, the row is recorded), so that a session stepped to the stop time records
``run``'s rows to the bit. Between steps the caller reads any variable (``s["plant.theta"]``),
sets one (:meth:`Session.set`), saves and restores the whole co-simulation
(:meth:`Session.get_state`: the FMUs' states and the master's own: the step reached, the
exchanged values a Jacobi step holds, the extrapolation history, the recorded rows).

The rule for a connected input: a value set on it replaces the connection's value until the
next exchange, that is for the coming macro step; the exchange after that step writes the
connection's value again. The row recorded at that time is read again, so that the results
show the value set and what feeds through from it (the plant's applied torque). A Python
controller in place of the archive's therefore sets the plant's input before every step
(docs/python-api.md#a-session-step-by-step).
"""

from __future__ import annotations

from array import array
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from flexcosim.api.errors import FlexcosimError, refusals
from flexcosim.api.options import Assignments, PathArg, Replacements, RunOptions
from flexcosim.api.run_checks import real_time_pacer
from flexcosim.api.running import RunResult, checked_master, load_system, summary_text
from flexcosim.master.choices import DEFAULT_ALGORITHM
from flexcosim.master.fmu_instance import CosimError, FmuInstance

if TYPE_CHECKING:
    from collections.abc import Mapping, Sequence

    from flexcosim.master.execution import Execution, Master
    from flexcosim.master.pacing import PacingSummary, RealTimePacer

COMMAND = "open"


@dataclass
class SessionState:
    """The whole co-simulation at one communication point, for :meth:`Session.set_state`:
    the base step reached, each FMU's state (fmi2GetFMUstate), the master's exchanged values
    and extrapolation history, and how many rows were recorded. Valid in its session only."""

    session: int
    steps_done: int
    time: float
    fmu_states: dict[str, Any]
    values: dict[str, tuple[list[float], list[float], float]]
    histories: dict[str, list[tuple[float, list[float]]]] = field(default_factory=dict)
    n_rows: int = 0


def open(archive: PathArg, *, step: float | None = None, algorithm: str = DEFAULT_ALGORITHM,
         stop_time: float | None = None, set: Assignments | None = None,
         component_step: Mapping[str, int] | Sequence[str] | None = None,
         extrapolation: int = 0, output_interval: float | None = None,
         replace: Replacements | None = None, real_time: float | None = None) -> Session:
    """A session on an .ssp archive (or .ssd file, unpacked folder), initialised at its start
    time: a context manager that closes the FMUs on leaving.

    step: the macro step [s] (default: the archive's); algorithm: "gauss-seidel" (default) or
    "jacobi"; stop_time: the last communication point the session may reach (default: the
    archive's DefaultExperiment); set: parameter overrides, checked as ``run``'s;
    component_step: multi-rate step multiples; extrapolation: order 0, 1 or 2 of the input
    extrapolation; output_interval: seconds between recorded rows; replace: components of
    one's own, {"controller": PATH.fmu or an object with do_step(t, h)}, as ``run``'s (an
    in-process object steps in the session, its copy's state in get_state/set_state);
    real_time: each step waits until its time is due on the wall clock, this many times real
    time (``session.pacing``: the factor achieved, overruns, jitter; set_state restarts the
    clock at the restored time). Refusals raise FlexcosimError with ``run``'s one-line messages.
    """
    options = RunOptions(stop_time=stop_time, step=step, algorithm=algorithm, set=set,
                         component_step=component_step, extrapolation=extrapolation,
                         output_interval=output_interval, core="python", replace=replace,
                         real_time=real_time)
    return Session(Path(archive), options)


class Session:
    """A system being co-simulated step by step (see the module doc); made by :func:`open`."""

    def __init__(self, archive: Path, options: RunOptions) -> None:
        self.options = options
        self._states: list[tuple[FmuInstance, Any]] = []
        self._readers: dict[str, tuple[Any, Any]] = {}  # reference -> (read, its values)
        self._closed = False
        self._pacer: RealTimePacer | None = None
        with refusals(COMMAND):
            options.check()
            system = load_system(archive, options.set, options.replace)
            self._pacer = real_time_pacer(options)
            self.master: Master = checked_master(system, options, None)
            self._execution: Execution = self.master.set_up(options.stop_time)
        try:
            self.master.start(self._execution, observers=[self._pacer] if self._pacer else [])
            self.master.initialise(self._execution)
        except BaseException as error:
            self._execution.release()
            if isinstance(error, (CosimError, ValueError)):
                raise FlexcosimError(COMMAND, str(error)) from None
            raise

    # -- time ---------------------------------------------------------------------------------
    @property
    def time(self) -> float:
        """The communication point the session is at [s]."""
        return self._execution.done.time

    @property
    def stop_time(self) -> float:
        return self._execution.grid.stop

    @property
    def step_size(self) -> float:
        return self._execution.grid.step

    @property
    def steps_done(self) -> int:
        return self._execution.done.steps_done

    @property
    def pacing(self) -> PacingSummary | None:
        """With ``real_time``: how the steps so far kept to the wall clock (None without)."""
        return self._pacer.summary() if self._pacer is not None else None

    def step(self) -> float:
        """One macro step (components, exchange, recorded row); the new time. An FMU error
        or a non-finite value ends the session (FlexcosimError); the rows stay in result()."""
        execution = self._live()
        k = execution.done.steps_done
        if k >= execution.grid.n_steps:
            raise FlexcosimError(COMMAND, f"the session is at its stop time {self.stop_time:g} s: "
                                          "no step is left (open it with a later stop_time)")
        assert execution.loop is not None
        try:
            execution.loop.run(execution.grid, execution.observers, execution.done,
                               first=k, until=k + 1)
        except CosimError as failure:
            execution.error = failure
            raise FlexcosimError(COMMAND, str(failure)) from None
        return self.time

    def step_until(self, time: float) -> float:
        """Step until the communication point ``time`` (or the first one after it); the time
        reached. ``time`` at most the session's stop time."""
        if not (isinstance(time, (int, float)) and self.time <= time <= self.stop_time):
            raise FlexcosimError(COMMAND, f"step_until({time!r}): give a time from the session's "
                                          f"{self.time:g} s to its stop time {self.stop_time:g} s")
        tolerance = 1e-9 * self.step_size
        while self.time < time - tolerance:
            self.step()
        return self.time

    # -- values -------------------------------------------------------------------------------
    def _variable(self, reference: str) -> tuple[FmuInstance, str]:
        component, _, variable = str(reference).partition(".")
        execution = self._live()
        assert execution.wiring is not None
        instance = execution.wiring.by_name.get(component)
        if instance is None or variable not in instance.variables:
            known = ", ".join(execution.wiring.names)
            raise FlexcosimError(COMMAND, f"{reference!r}: no such variable (give "
                                          f"component.variable; the components: {known})")
        return instance, variable

    def __getitem__(self, reference: str) -> float:
        """The value of ``component.variable`` now (one fmi2GetReal of the FMU, its
        arguments built on the first read of that variable)."""
        reader = self._readers.get(reference)
        if reader is None:
            instance, variable = self._variable(reference)
            if instance.variables[variable].type != "Real":
                raise FlexcosimError(COMMAND, f"{reference!r}: reads Real variables only "
                                              f"({variable} is {instance.variables[variable].type})")
            read, values, _ = instance.make_subset_reader([variable])
            reader = self._readers[reference] = (read, values)
        self._live()
        with refusals(COMMAND):
            reader[0]()
            return reader[1][0]

    def set(self, reference: str, value: float | int | bool | str) -> None:
        """Set ``component.variable``: a connected input holds the value until the next
        exchange (the coming macro step), any other input or tunable parameter keeps it."""
        instance, variable = self._variable(reference)
        with refusals(COMMAND):
            if variable in instance.input_names:
                if isinstance(value, bool) or not isinstance(value, (int, float)):
                    raise FlexcosimError(COMMAND, f"set({reference!r}, {value!r}): a connected "
                                                  "input takes a number")
                instance.input_values[instance.input_names.index(variable)] = float(value)
                instance.set_inputs()
                instance.get_outputs()  # its outputs that feed through from the input
                self._record_again()
            else:
                instance.set_start_value(variable, value)

    def _record_again(self) -> None:
        """The row recorded at this time read again (after a set on a connected input), so
        that the results show the values the next step starts from."""
        execution = self._execution
        recorder, loop = execution.recorder, execution.loop
        assert recorder is not None and loop is not None
        width = len(recorder.columns) + 1
        if recorder.n_rows and recorder.buffer[-width] == self.time:
            recorder.buffer[-width + 1:] = array("d", [values[i] for values, i in loop.plan])

    # -- state --------------------------------------------------------------------------------
    def get_state(self) -> SessionState:
        """The whole co-simulation now (the FMUs must declare canGetAndSetFMUstate)."""
        execution = self._live()
        assert execution.wiring is not None and execution.exchanges is not None
        states = {}
        with refusals(COMMAND):
            for name, instance in zip(execution.wiring.names, execution.wiring.instances):
                if not instance.can_get_and_set_state:
                    raise FlexcosimError(COMMAND, f"get_state: {name} cannot save its state "
                                                  "(its FMU lacks canGetAndSetFMUstate)")
                states[name] = instance.get_state()
                self._states.append((instance, states[name]))
        values = {name: (list(i.input_values), list(i.output_values), i.time)
                  for name, i in zip(execution.wiring.names, execution.wiring.instances)}
        histories = {name: list(extrapolator.history) for name, instance in
                     zip(execution.wiring.names, execution.wiring.instances)
                     if (extrapolator := execution.exchanges.extrapolators.get(id(instance)))}
        recorder = execution.recorder
        return SessionState(id(self), execution.done.steps_done, execution.done.time, states,
                            values, histories, recorder.n_rows if recorder else 0)

    def set_state(self, state: SessionState) -> None:
        """Back to ``state`` (of this session): the FMUs, the master, the recorded rows."""
        execution = self._live()
        if not isinstance(state, SessionState) or state.session != id(self):
            raise FlexcosimError(COMMAND, "set_state: give a state this session's get_state made")
        assert execution.wiring is not None and execution.exchanges is not None
        with refusals(COMMAND):
            for name, instance in zip(execution.wiring.names, execution.wiring.instances):
                instance.set_state(state.fmu_states[name])
                inputs, outputs, time = state.values[name]
                instance.input_values[:] = inputs
                instance.output_values[:] = outputs
                instance.time = time
                extrapolator = execution.exchanges.extrapolators.get(id(instance))
                if extrapolator is not None:
                    extrapolator.history = deque(state.histories.get(name, []),
                                                 maxlen=extrapolator.history.maxlen)
        execution.done.steps_done, execution.done.time = state.steps_done, state.time
        if self._pacer is not None:
            self._pacer.start(state.time)  # the restored time is now on the wall clock
        recorder = execution.recorder
        if recorder is not None:
            del recorder.buffer[state.n_rows * (len(recorder.columns) + 1):]
            recorder.n_rows = recorder._held = state.n_rows

    # -- result and end -----------------------------------------------------------------------
    def result(self) -> RunResult:
        """The rows recorded so far, as ``run`` returns them (stepped to the stop time: the
        same rows, to the bit)."""
        execution = self._execution
        execution.logs = {name: list(i.log) for name, i in execution.instances.items()}
        done = self.master.finish(execution)
        pacing = self.pacing
        summary = summary_text(done) + (f"; {pacing.text()}" if pacing is not None else "")
        return RunResult(done, summary, self.options, pacing=pacing)

    def close(self) -> None:
        """Free the saved states and the FMUs (the rows stay readable in result())."""
        if self._closed:
            return
        self._closed = True
        for instance, state in self._states:
            try:
                instance.free_state(state)
            except CosimError:
                pass
        self._states.clear()
        self._execution.release()

    def _live(self) -> Execution:
        if self._closed:
            raise FlexcosimError(COMMAND, "the session is closed")
        if self._execution.error is not None:
            raise FlexcosimError(COMMAND, f"the session ended: {self._execution.error}")
        return self._execution

    def __enter__(self) -> Session:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return (f"<flexcosim session at t = {self.time:g} s of {self.stop_time:g} s, "
                f"h = {self.step_size:g} s, {self.master.algorithm}>")
