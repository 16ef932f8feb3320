"""The master: runs a ``System`` with a fixed base step and a coupling scheme.

Like libcosim's execution, it puts together parts with one job each: the wiring
(flexcosim.master.wiring: instances, the shared system check, value transfers), the coupling
algorithm (flexcosim.master.exchange, ordered by flexcosim.master.coupling), initialisation, and the
stepping loop that notifies observers (flexcosim.master.stepping: finiteness check, recorder,
progress). Jacobi and Gauss-Seidel, multi-rate components, exact communication times and
the shortened last step are described in docs/cosimulation.md.
"""

from __future__ import annotations

import math
import sys
import time as wallclock
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING

from flexcosim.master import compiled_core as compiled
from flexcosim.master.choices import ALGORITHMS, CORES, DEFAULT_ALGORITHM
from flexcosim.master.exchange import Schedule, initialise, schedule
from flexcosim.master.extrapolation import check_order
from flexcosim.master.fmu_instance import CosimError, FmuCache, FmuInstance
from flexcosim.master.python_component import IN_PROCESS
from flexcosim.master.recorder import Recorder
from flexcosim.master.result_files import open_writer
from flexcosim.master.stepping import (
    LoopState,
    RowObserver,
    RunInterruptedError,
    SteppingLoop,
    StopRequest,
    TimeGrid,
    finite_check,
)
from flexcosim.master.wiring import Wiring, wire
from flexcosim.system.model import System, SystemDefinitionError, integer_multiple

if TYPE_CHECKING:
    import numpy as np

    from flexcosim.master.adaptive import AdaptiveLoop, AdaptiveSettings, StepLog

__all__ = ["ALGORITHMS", "CORES", "Execution", "ExtrapolationUnsupportedError", "Master", "RunResult"]


class ExtrapolationUnsupportedError(SystemDefinitionError):
    """Input extrapolation asked of a set-up that does not offer it yet (the compiled core,
    multi-rate components): the message says what to do instead."""


@dataclass
class RunResult:
    """What a run produced: the recorded rows, and what ended it early, if anything.

    ``data``, the rows as a structured numpy array, is made when first read (a run into a file
    never imports numpy: docs/cosimulation.md, "Start-up")."""

    rows: Callable[[], np.ndarray] = field(repr=False)
    algorithm: str
    step_size: float
    stop_time: float
    n_steps: int                  # base steps planned (the shortened last one included)
    wall_time: float
    error: CosimError | None = None
    log: dict[str, list[str]] = field(default_factory=dict)
    steps_done: int = 0           # base steps completed
    last_step: float = 0.0        # length of a shortened last step, 0 if none
    interrupted: RunInterruptedError | None = None
    steps: StepLog | None = None  # an adaptive run's attempted macro steps and counts
    extrapolation: int = 0        # order of the input extrapolation (flexcosim.master.extrapolation)
    input_derivatives: bool = False  # FMI input derivatives passed (flexcosim.master.input_derivatives)
    n_rows: int = 0               # rows recorded (in ``data``, or in ``output``)
    output: Path | None = None    # the result file the rows went to, if any

    @property
    def ok(self) -> bool:
        return self.error is None and self.interrupted is None

    @cached_property
    def data(self) -> np.ndarray:
        """The recorded rows held in memory (none when they went to ``output``)."""
        return self.rows()


@dataclass
class Execution:
    """One run while it is executed: its grid, its instances (alive until :meth:`release`),
    the planned exchanges and recording, what the loop has done, and what ended it."""

    grid: TimeGrid
    sample_every: int
    cache: FmuCache
    instances: dict[str, FmuInstance] = field(default_factory=dict)
    settings: object = None            # the resolved AdaptiveSettings of an adaptive run
    done: LoopState = field(default_factory=LoopState)
    wall_start: float = 0.0
    wiring: Wiring | None = None
    exchanges: Schedule | None = None
    plan: list = field(default_factory=list)
    recorder: Recorder | None = None
    loop: SteppingLoop | None = None
    observers: list[RowObserver] = field(default_factory=list)
    extra_observers: list[RowObserver] = field(default_factory=list)  # beyond check and recorder
    adaptive_loop: AdaptiveLoop | None = None
    error: CosimError | None = None
    interrupted: RunInterruptedError | None = None
    logs: dict[str, list[str]] = field(default_factory=dict)

    def release(self, discard: bool = False) -> None:
        """Keep the FMUs' messages, terminate and free every instance; ``discard``: an
        unexpected error (a write failure) leaves no result file."""
        self.logs = {name: list(instance.log) for name, instance in self.instances.items()}
        _release(self.instances.values(), self.cache)
        if discard and self.recorder is not None and self.recorder.writer is not None:
            self.recorder.writer.discard()


class Master:
    """Runs a ``System`` with a fixed base step and a coupling algorithm.

    ``record``: the recorded 'component.variable' columns (default: every Real output);
    ``output_interval``: seconds between recorded rows, a multiple of the step; ``core``:
    the stepping loop, one of ``CORES`` (the compiled one gives bit-identical results);
    ``adaptive``: adaptive macro steps (flexcosim.master.adaptive; the Python loop, the step
    size is then the base step that fixed-period components and the defaults derive from);
    ``extrapolation``: the order K of the input extrapolation (flexcosim.master.extrapolation;
    0 = hold the exchanged values; both loops extrapolate, and so do adaptive steps);
    ``input_derivatives``: FMI input derivatives (flexcosim.master.input_derivatives; Python loop).
    """

    def __init__(self, system: System, step_size: float | None = None,
                 algorithm: str = DEFAULT_ALGORITHM,
                 record: list[str] | None = None, output_interval: float | None = None,
                 init_tolerance: float = 1e-12, max_init_iterations: int = 50,
                 core: str = "auto", adaptive: AdaptiveSettings | None = None,
                 extrapolation: int = 0, input_derivatives: bool = False) -> None:
        if algorithm not in ALGORITHMS:
            raise SystemDefinitionError(
                f"unknown algorithm '{algorithm}': choose {' or '.join(ALGORITHMS)}")
        step = step_size if step_size is not None else system.step_size
        if step is None:
            raise SystemDefinitionError("no step size: give one or set it in the system "
                                        "(DefaultExperiment OSP annotation)")
        if not (step > 0.0 and math.isfinite(step)):
            raise SystemDefinitionError(f"step size {step} must be a positive number")
        if not system.components:
            raise SystemDefinitionError("the system has no components")
        for name, component in system.components.items():
            multiple = component.step_multiple
            if not isinstance(multiple, int) or isinstance(multiple, bool) or multiple < 1:
                raise SystemDefinitionError(
                    f"component '{name}': step_multiple {multiple!r} must be an integer >= 1")
        if adaptive is not None and core == "compiled":
            _check_compiled_adaptive(adaptive, extrapolation, system)
        if adaptive is not None and output_interval is not None:
            raise SystemDefinitionError("an adaptive run records every accepted step: it takes no "
                                        "output interval")
        self.extrapolation = check_order(extrapolation)
        multi_rate = {n: c.step_multiple for n, c in system.components.items() if c.step_multiple != 1}
        if self.extrapolation and multi_rate:
            raise ExtrapolationUnsupportedError(
                f"--extrapolation {self.extrapolation} with multi-rate components "
                f"({', '.join(f'{n} every {m} steps' for n, m in multi_rate.items())}) is not "
                "supported yet: extrapolation needs every component to step every macro step")
        self.input_derivatives = bool(input_derivatives)
        _check_input_derivatives(self.input_derivatives, self.extrapolation, multi_rate, core,
                                 adaptive is not None)
        python_loop = adaptive is not None or self.input_derivatives
        self.compiled = _compiled_core("python" if python_loop else core)
        self.compiled_adaptive = adaptive is not None and _compiled_core(core)
        self.core_request = core
        self.adaptive = adaptive
        self.system = system
        self.step_size = float(step)
        self.algorithm = algorithm
        self.record_request = record
        self.output_interval = output_interval
        self.init_tolerance = init_tolerance
        self.max_init_iterations = max_init_iterations

    def time_grid(self, stop_time: float | None = None, start_time: float | None = None) -> TimeGrid:
        """The communication points of a run, checked: a finite stop after the start, a step
        not longer than the run."""
        t0 = self.system.start_time if start_time is None else start_time
        t_stop = stop_time if stop_time is not None else self.system.stop_time
        if t_stop is None:
            raise SystemDefinitionError("no stop time: give one or set the DefaultExperiment")
        if not (t_stop > t0 and math.isfinite(t_stop) and math.isfinite(t0)):
            raise SystemDefinitionError(
                f"stop time {t_stop} must be a finite time after the start time {t0}")
        h = self.step_size
        if h > t_stop - t0 + 1e-12 * abs(t_stop):
            raise SystemDefinitionError(f"step size {h} is larger than the simulated time {t_stop - t0}")
        return TimeGrid.between(t0, t_stop, h)

    def sample_every(self) -> int:
        """Base steps between recorded rows (the output interval over the step)."""
        if self.output_interval is None:
            return 1
        return integer_multiple(self.output_interval, self.step_size,
                                f"output interval {self.output_interval!r} s")

    def run(self, stop_time: float | None = None, start_time: float | None = None,
            progress: Callable[[float], None] | None = None,
            stop: StopRequest | None = None, output: Path | None = None,
            inspect: Callable[[Wiring], None] | None = None,
            observers: Sequence[RowObserver] = ()) -> RunResult:
        """Initialise, step to the stop time, and return the recorded result.

        ``inspect`` (tests, diagnostics) sees the wiring, its instances still alive, after
        the last step of a run that reached the stop time.

        An FMU error or a non-finite recorded value ends the run: ``RunResult.error`` says
        which component, call and time, and ``RunResult.data`` holds the rows recorded so far;
        a ``stop`` request (a signal) ends it with ``RunResult.interrupted`` likewise.
        ``output``: a result file (.csv, .mat, .npz) the rows go to as the run goes instead of
        ``data`` (flexcosim.master.result_files; written also when the run ends early).
        ``observers``: more row observers after the recorder (e.g. flexcosim.master.pacing's
        pacer); the compiled cores tell none, so a run with them steps on the Python loop.

        The parts, in order, are those a step-wise session calls one by one
        (flexcosim.api.session): :meth:`set_up`, :meth:`start`, :meth:`initialise`, the steps,
        :meth:`Execution.release` and :meth:`finish`.
        """
        execution = self.set_up(stop_time, start_time)
        try:
            self.start(execution, output, observers)
            self.initialise(execution)
            self._step_to_stop(execution, progress, stop)
            if inspect is not None:
                inspect(execution.wiring)
        except CosimError as failure:
            execution.error = failure
        except RunInterruptedError as request:
            execution.interrupted = request
        finally:
            execution.release(discard=sys.exc_info()[0] is not None)
        return self.finish(execution, output)

    def set_up(self, stop_time: float | None = None, start_time: float | None = None) -> Execution:
        """The checked time grid and an execution with nothing loaded yet."""
        grid = self.time_grid(stop_time, start_time)
        sample_every = self.sample_every()
        settings = (self.adaptive.resolve(self.step_size, grid.stop - grid.start, grid.stop)
                    if self.adaptive is not None else None)
        return Execution(grid, sample_every, FmuCache(), settings=settings,
                         done=LoopState(0, grid.start), wall_start=wallclock.perf_counter())

    def start(self, execution: Execution, output: Path | None = None,
              observers: Sequence[RowObserver] = ()) -> None:
        """Load an instance per component, plan the exchanges and the recording; ``observers``
        are told every row after the recorder."""
        grid = execution.grid
        wiring = execution.wiring = wire(self.system, execution.cache, self.record_request,
                                         execution.instances)
        exchanges = execution.exchanges = schedule(
            wiring, self.system.connections, self.algorithm, self.extrapolation, grid.step,
            grid.stop, self.input_derivatives)
        plan = execution.plan = wiring.record_plan()
        columns = [f"{c}.{v}" for c, v in wiring.columns]
        format_rows = compiled.format_csv_rows if self.compiled else None
        recorder = execution.recorder = Recorder(columns, writer=None if output is None else
                                                 open_writer(output, columns, format_rows))
        execution.loop = SteppingLoop(wiring.instances, wiring.multiples, exchanges, plan,
                                      execution.sample_every)
        execution.extra_observers = list(observers)
        execution.observers = [finite_check(plan), recorder.record, *observers]

    def initialise(self, execution: Execution) -> None:
        """Initialise the instances, exchange at the start, record the first row."""
        wiring, exchanges, grid = execution.wiring, execution.exchanges, execution.grid
        assert wiring is not None and exchanges is not None and execution.loop is not None
        self._initialise(wiring, grid)
        exchanges.final.run()
        row = execution.loop.sample(exchanges.final.reread)
        for observe in execution.observers:
            observe(grid.start, row)

    def _step_to_stop(self, execution: Execution, progress: Callable[[float], None] | None,
                      stop: StopRequest | None) -> None:
        """Every step to the stop time: the adaptive loop, the compiled core or the Python loop."""
        grid, wiring, exchanges = execution.grid, execution.wiring, execution.exchanges
        assert wiring is not None and exchanges is not None and execution.loop is not None
        if execution.settings is not None:
            # deferred: the adaptive loop only for adaptive runs
            from flexcosim.master.adaptive import AdaptiveLoop

            adaptive_loop = execution.adaptive_loop = AdaptiveLoop(
                wiring, self.system.connections, self.algorithm, self.step_size,
                execution.settings, execution.plan, exchanges.extrapolators,
                weight_step=self.system.step_size or self.step_size)
            if (self.compiled_adaptive and not execution.extra_observers
                    and _adaptive_core_runs(adaptive_loop, self.core_request)):
                # deferred: the compiled adaptive loop only where it steps the run
                from flexcosim.master.compiled_adaptive import CompiledAdaptiveLoop

                CompiledAdaptiveLoop(adaptive_loop, exchanges, execution.plan).run(
                    grid.start, grid.stop, execution.recorder, execution.done, progress, stop)
            else:
                adaptive_loop.run(grid.start, grid.stop, execution.observers, execution.done,
                                  progress, stop)
        elif (self.compiled and not execution.extra_observers
              and _core_runs(wiring.instances, self.core_request)):
            compiled.CompiledLoop(wiring.instances, wiring.multiples, exchanges, execution.plan,
                                  execution.sample_every, exchanges.extrapolators).run(
                grid, execution.recorder, execution.done, progress, stop)
        else:
            execution.loop.run(grid, execution.observers, execution.done, progress, stop)

    def finish(self, execution: Execution, output: Path | None = None) -> RunResult:
        """Close the result file (the instances released before) and say what the run did."""
        recorder, grid, done = execution.recorder, execution.grid, execution.done
        if recorder is not None and recorder.writer is not None:
            recorder.flush()
            recorder.writer.close()
        rows = recorder.result if recorder is not None else Recorder([]).result
        adaptive_loop = execution.adaptive_loop
        return RunResult(rows=rows, algorithm=self.algorithm, step_size=grid.step,
                         stop_time=grid.stop, n_steps=grid.n_steps,
                         wall_time=wallclock.perf_counter() - execution.wall_start,
                         error=execution.error, log=execution.logs,
                         steps_done=done.steps_done, last_step=grid.last_step,
                         interrupted=execution.interrupted,
                         n_rows=recorder.n_rows if recorder else 0,
                         output=output if recorder is not None else None,
                         steps=adaptive_loop.log if adaptive_loop is not None else None,
                         extrapolation=self.extrapolation,
                         input_derivatives=self.input_derivatives)

    def _initialise(self, wiring: Wiring, grid: TimeGrid) -> None:
        """Instantiate, set the parameters, settle the connected values, leave init mode."""
        for instance in wiring.instances:
            instance.instantiate(grid.start, grid.stop)
        for name, instance in zip(wiring.names, wiring.instances):
            instance.enter_initialization_mode()
            for parameter, value in wiring.parameters[name].items():
                instance.set_start_value(parameter, value)
        initialise(wiring.instances, wiring.transfers, self.init_tolerance, self.max_init_iterations)
        for instance in wiring.instances:
            instance.exit_initialization_mode()


def _check_input_derivatives(asked: bool, extrapolation: int, multi_rate: dict[str, int],
                             core: str, adaptive: bool) -> None:
    """One line for a set-up that cannot take --input-derivatives (they pass the derivatives
    at each macro step of a single-rate, fixed-step Python loop; docs/cosimulation.md)."""
    if not asked:
        return
    why = ("--extrapolation (the derivatives replace it: give one of the two)" if extrapolation
           else "multi-rate components (every component must step every macro step)" if multi_rate
           else "--adaptive (its error estimates assume held inputs)" if adaptive
           else "the compiled stepping core (use --core python or auto)" if core == "compiled"
           else None)
    if why:
        raise ExtrapolationUnsupportedError(f"--input-derivatives is not supported with {why}")


def _check_compiled_adaptive(adaptive: AdaptiveSettings, extrapolation: int,
                             system: System) -> None:
    """One line for an adaptive run --core compiled cannot step (what the compiled adaptive
    loop takes: flexcosim.master.compiled_adaptive, docs/cosimulation.md)."""
    why = ("an error estimate other than prediction" if adaptive.estimate != "prediction"
           else "a replay" if adaptive.replay is not None
           else "--no-rollback" if not adaptive.rollback
           else "--extrapolation" if extrapolation
           else "multi-rate components" if any(c.step_multiple != 1
                                                 for c in system.components.values())
           else "")
    if why:
        raise SystemDefinitionError(
            f"the compiled stepping core takes fixed macro steps, and adaptive ones with the "
            f"prediction estimate on held single-rate inputs with rollback only, not {why} "
            "(core 'auto' or 'python' runs it on the Python loop)")


def _adaptive_core_runs(loop: AdaptiveLoop, core: str) -> bool:
    """Whether the compiled adaptive loop steps ``loop``; "compiled" refuses in one line what
    it cannot (FMUs without state get/set, FMI 3.0, no C compiler)."""
    # deferred: the compiled adaptive loop only for adaptive runs
    from flexcosim.master import compiled_adaptive

    why = compiled_adaptive.unsupported(loop) or (
        "" if compiled_adaptive.available() else "a C compiler that builds it")
    if why and core == "compiled":
        raise SystemDefinitionError(f"the compiled stepping core steps this adaptive run only "
                                    f"with {why} (core 'auto' or 'python' runs it on the Python "
                                    "loop)")
    return not why


def _core_runs(instances: list[FmuInstance], core: str) -> bool:
    """Whether the compiled core can step these instances: it calls FMI 2.0 functions, so FMI
    3.0 FMUs and in-process components step on the Python loop (the same results, bit for
    bit), and an explicit "compiled" with one is refused in one line (docs/hosting.md,
    "FMI 3.0"; docs/cosimulation.md#bring-your-own-controller)."""
    in_process = [i.name for i in instances if i.calls.version == IN_PROCESS]
    if in_process and core == "compiled":
        raise SystemDefinitionError(f"the compiled stepping core cannot call Python: "
                                    f"{', '.join(in_process)} {'is' if len(in_process) == 1 else 'are'} "
                                    "in-process (core 'auto' or 'python' runs on the Python loop)")
    fmi3 = [i.name for i in instances if i.calls.version not in ("2.0", IN_PROCESS)]
    if fmi3 and core == "compiled":
        raise SystemDefinitionError(f"the compiled stepping core runs FMI 2.0 FMUs only; "
                                    f"{', '.join(fmi3)} {'is' if len(fmi3) == 1 else 'are'} FMI "
                                    "3.0 (core 'auto' or 'python' runs them on the Python loop)")
    return not fmi3 and not in_process


def _compiled_core(core: str) -> bool:
    """Whether to step with the compiled core: "compiled" (an error without a C compiler),
    "python", or "auto" (compiled when a C compiler is there)."""
    if core not in CORES:
        raise SystemDefinitionError(f"unknown stepping core '{core}': choose {', '.join(CORES)}")
    if core == "python":
        return False

    if core == "compiled" and not compiled.available():
        raise SystemDefinitionError(f"the compiled stepping core is not available: "
                                    f"{compiled.unavailable_reason()} (core='python' runs the Python loop)")
    return compiled.available()


def _release(instances, cache: FmuCache) -> None:
    """Terminate and free every instance (FmuInstance.terminate: after fmi2Error only freed),
    none of an FMU one of whose instances returned fmi2Fatal; remove the extracted files."""
    instances = list(instances)
    fatal_fmus = {instance.unzip_dir for instance in instances if instance.fatal}
    for instance in instances:
        instance.fatal = instance.fatal or instance.unzip_dir in fatal_fmus
        try:
            instance.terminate()
        except Exception:
            pass
    cache.cleanup()
