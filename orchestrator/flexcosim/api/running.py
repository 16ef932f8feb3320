"""One run from Python: check the options, load the system, run the master, return the rows.

``execute(archive, RunOptions)`` is what ``flexcosim.run`` and ``flexcosim run`` both call: the
checks of flexcosim.api.run_checks in the command line's order (files first, then the
archive, its ``set`` and the times), then one :class:`flexcosim.master.execution.Master`
run. It prints nothing, redirects nothing and installs no signal handler: a ``stop`` event or
callback ends the run at the next step (flexcosim.api.stopping), so that it runs on any
thread and several at once. The rows stay in memory (a structured numpy array, made when
first read) unless ``output`` names a file. See docs/python-api.md#one-run.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from flexcosim.api.errors import FlexcosimError, refusals
from flexcosim.api.options import (
    Assignments,
    Replacements,
    RunOptions,
    assignment_texts,
    replacement_sources,
)
from flexcosim.api.run_checks import (
    RunOptionError,
    adaptive_settings,
    apply_assignments,
    apply_component_steps,
    check_component_steps,
    check_not_inputs,
    check_outputs,
    check_times,
    real_time_pacer,
    time_options,
)
from flexcosim.api.stopping import Stop, stop_request
from flexcosim.system.model import System, SystemDefinitionError

if TYPE_CHECKING:
    import numpy as np

    from flexcosim.master.adaptive import StepLog
    from flexcosim.master.execution import Master
    from flexcosim.master.execution import RunResult as MasterResult
    from flexcosim.master.pacing import PacingSummary

Notify = Callable[[str], None]


def load(archive: str | Path, set: Assignments | None = None,
         replace: Replacements | None = None) -> System:
    """An .ssp archive, .ssd file or unpacked SSP folder as the system model the runs use
    (components, connections, parameter values), the components of ``replace`` replaced
    (by FMU paths or in-process objects, checked against their connections), with the
    ``set`` overrides checked against the FMUs as ``--set`` is ({"plant.m_tip": 0.1} or
    ["plant.m_tip=0.1"])."""
    with refusals("run"):
        return load_system(Path(archive), set, replace)


def load_system(archive: Path, assignments: Assignments | None = None,
                replace: Replacements | None = None, notify: Notify | None = None) -> System:
    """The system of ``archive`` (from the cache when read before), its components replaced
    (each replacement's note to ``notify``: the parameter values kept and dropped), then
    ``assignments`` applied; one-line refusals as ValueError (flexcosim.api.run_checks,
    flexcosim.system.replacement, flexcosim.system.settings)."""
    # deferred: the archive machinery only once a run is past its option checks (start-up)
    from flexcosim.system.archive_path import archive_path_problem
    from flexcosim.system.system_cache import read_archive

    problem = archive_path_problem(Path(archive))
    if problem:
        raise RunOptionError(problem)
    system = read_archive(str(archive))  # an archive read before: from the cache
    sources = replacement_sources(replace)
    if sources:
        # deferred: the SSP package (lxml) only for a replacement
        from flexcosim.system.replacement import replace_components

        for done in replace_components(system, sources):
            if notify is not None:
                notify(done.note())
    apply_assignments(system, assignment_texts(assignments))
    return system


@dataclass
class RunResult:
    """One run: the rows it recorded and what it was.

    ``result["plant.theta"]`` is a column (a numpy array), ``data`` the structured array of
    every column (``time`` first), :meth:`to_pandas` a DataFrame. ``error``: why the run
    ended early (component, FMI call, time), None if it did not; ``interrupted``: the stop
    that ended it (``stop=``, or a signal of the command line); ``log``: the FMUs' messages
    by component; ``summary``: what the command line prints after the file name;
    ``master``: the master's own account (steps done, wall time, an adaptive run's steps);
    ``pacing``: a ``real_time`` run's achieved factor, overruns and jitter
    (flexcosim.master.pacing.PacingSummary; its ``warning()`` when the machine fell behind).
    """

    master: MasterResult = field(repr=False)
    summary: str
    options: RunOptions
    output: Path | None = None
    figures: list[Path] = field(default_factory=list)
    log_error: str | None = None  # ``log`` could not be written (the run itself went on)
    pacing: PacingSummary | None = None

    @property
    def data(self) -> np.ndarray:
        """Every recorded column as a structured numpy array (read from ``output`` when the
        rows went to a file)."""
        if self.output is None:
            return self.master.data
        if "_rows" not in self.__dict__:
            # deferred: numpy and the readers only when the rows are asked for
            from flexcosim.master.result_files import read_result

            self.__dict__["_rows"] = read_result(self.output)
        return self.__dict__["_rows"]

    def __getitem__(self, name: str) -> np.ndarray:
        return self.data[name]

    @property
    def columns(self) -> list[str]:
        return list(self.data.dtype.names or ())

    @property
    def error(self) -> str | None:
        return None if self.master.error is None else str(self.master.error)

    @property
    def interrupted(self) -> str | None:
        return None if self.master.interrupted is None else str(self.master.interrupted)

    @property
    def ok(self) -> bool:
        return self.master.ok and self.log_error is None

    @property
    def log(self) -> dict[str, list[str]]:
        return self.master.log

    @property
    def steps(self) -> StepLog | None:
        """An adaptive run's attempted macro steps (None for fixed steps)."""
        return self.master.steps

    def to_pandas(self) -> Any:
        """The rows as a pandas DataFrame, one column per name (pandas must be installed)."""
        try:
            # deferred: pandas is optional
            import pandas
        except ImportError:
            raise ImportError("RunResult.to_pandas needs pandas: pip install pandas "
                              "(result.data is the same rows as a numpy array)") from None
        return pandas.DataFrame({name: self.data[name] for name in self.columns})


def execute(archive: str | Path, options: RunOptions, progress: Callable[[float], None] | None = None,
            stop: Stop = None, captured: Callable[[], str] | None = None,
            notify: Notify | None = None, started: Callable[[], None] | None = None) -> RunResult:
    """Check ``options``, run, write what they ask for; FlexcosimError for a refusal or a
    result file that cannot be written. ``captured``: the FMUs' own error prints a caller
    collected (the command line's), added to the ``log`` file after the messages;
    ``notify``: told each replacement's note before the run (the command line prints them);
    ``started``: called once every check has passed, as the run starts (the command line
    installs its signal handlers then)."""
    archive = Path(archive)
    with refusals("run"):
        options.check()
        output = Path(options.output) if options.output is not None else None
        check_outputs(options, archive, output)
        system = load_system(archive, options.set, options.replace, notify)
        pacer = real_time_pacer(options)
        master = checked_master(system, options, output)
    # deferred: needed only once a run starts (start-up time)
    from flexcosim.master.result_files import ResultWriteError

    with refusals("run"):  # what the master refuses once the FMUs are loaded, in one line
        request = stop_request(stop)
        if started is not None:
            started()
        try:
            result = master.run(stop_time=options.stop_time, progress=progress, stop=request,
                                output=output, observers=[pacer] if pacer else [])
        except ResultWriteError as error:
            raise FlexcosimError("run", str(error)) from None
    log_error = _write_log(result, captured() if captured else "", options)
    if result.steps is not None and output is not None:
        # deferred: needed only on this branch of a run (start-up time)
        from flexcosim.master.step_log import step_log_path, write_step_log

        write_step_log(result.steps, step_log_path(output))
    pacing = pacer.summary() if pacer is not None else None
    summary = summary_text(result) + (f"; {pacing.text()}" if pacing is not None else "")
    done = RunResult(result, summary, options, output, log_error=log_error, pacing=pacing)
    if options.plot is not None:
        done.figures = _plot(done, archive)
    return done


def checked_master(system: System, options: RunOptions, output: Path | None) -> Master:
    """The master of the run, every option checked against the system (one line each)."""
    # deferred: the master only once the files and the archive are checked (start-up time)
    from flexcosim.master.execution import ExtrapolationUnsupportedError, Master

    outputs = {"--output": output} if output is not None else {}
    check_not_inputs({**outputs, **({"--log": Path(options.log)} if options.log else {})},
                     [component.fmu for component in system.components.values()])
    apply_component_steps(system, assignment_texts(options.component_step))
    if options.core == "compiled":
        # deferred: needed only on this branch of a run (start-up time)
        from flexcosim.master import compiled_core as core

        if not core.available():
            raise RunOptionError(f"--core compiled: the compiled stepping core is not available: "
                                 f"{core.unavailable_reason()} (use --core python)")
    adaptive = adaptive_settings(options)
    try:
        master = Master(system, step_size=options.step, algorithm=options.algorithm,
                        output_interval=options.output_interval, core=options.core,
                        adaptive=adaptive, extrapolation=options.extrapolation,
                        input_derivatives=options.input_derivatives)
    except ExtrapolationUnsupportedError as error:
        raise RunOptionError(str(error)) from None
    except SystemDefinitionError as error:
        prefix = "--adaptive" if adaptive is not None else time_options(options)
        raise RunOptionError(f"{prefix}: {error}") from None
    grid = check_times(master, options)
    check_component_steps(system, grid)
    if adaptive is not None:
        try:
            adaptive.resolve(grid.step, grid.stop - grid.start, grid.stop)
        except SystemDefinitionError as error:
            raise RunOptionError(str(error)) from None
    return master


def fmu_messages(result: MasterResult, captured: str = "") -> str:
    """The FMUs' log messages, one ``component: message`` line each, then what they printed."""
    lines = [f"{name}: {message}" for name, messages in result.log.items() for message in messages]
    return "".join(line + "\n" for line in lines) + captured


def _write_log(result: MasterResult, captured: str, options: RunOptions) -> str | None:
    """``log``: the FMUs' messages into that file; why it could not be written, or None."""
    if not options.log:
        return None
    # deferred: needed only on this branch of a run (start-up time)
    from flexcosim.files import write_atomically

    try:
        write_atomically(options.log, fmu_messages(result, captured).encode())
    except OSError as error:
        return f"--log {options.log}: cannot be written ({error.strerror or error})"
    return None


def adaptive_summary(result: MasterResult) -> str:
    """The summary of an adaptive run: accepted and rejected macro steps, doSteps,
    rollbacks, those taken at --min-step above the tolerance, the range of the accepted steps."""
    log = result.steps
    assert log is not None
    lengths = [h for h, ok in zip(log.length, log.accepted) if ok] or [0.0]
    return (f"{result.n_rows} rows, {log.n_accepted} accepted, {log.n_rejected} "
            f"rejected macro steps, {log.do_steps} doSteps, {log.rollbacks} rollbacks, "
            + (f"{log.forced} at --min-step above the tolerance, " if log.forced else "")
            + f"steps of "
            f"{min(lengths):.3g} to {max(lengths):.3g} s (adaptive, {log.estimate}, "
            f"{result.algorithm}) in {result.wall_time:.2f} s")


def summary_text(result: MasterResult) -> str:
    """What really happened: rows, steps done (of those planned), the shortened last step."""
    if result.steps is not None:
        return adaptive_summary(result)
    steps = (f"{result.steps_done} steps" if result.ok
             else f"{result.steps_done} of {result.n_steps} steps")
    shortened = ""
    extrapolated = f", extrapolation {result.extrapolation}" if result.extrapolation else ""
    extrapolated += ", input derivatives" if result.input_derivatives else ""
    if result.last_step and result.steps_done == result.n_steps:
        shortened = f", the last shortened to {result.last_step:.6g} s"
    return (f"{result.n_rows} rows, {steps} of {result.step_size:g} s{shortened} "
            f"({result.algorithm}{extrapolated}) in {result.wall_time:.2f} s")


def _plot(done: RunResult, archive: Path) -> list[Path]:
    """``plot``: the main signals (and an adaptive run's step sizes beside them)."""
    # deferred: matplotlib only for a plot
    from flexcosim.figures.plots import plot_run, plot_step_sizes
    from flexcosim.master.output_files import step_figure_path

    data, plot, result = done.data, Path(done.options.plot or ""), done.master
    paths = [plot_run(data, plot, title=f"{archive.name} "
                      f"({result.algorithm}, h = {result.step_size:g} s)")]
    if result.steps is not None:
        paths.append(plot_step_sizes(result.steps, data, step_figure_path(plot),
                                     title=archive.name))
    return paths
