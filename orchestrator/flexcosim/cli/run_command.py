"""The ``flexcosim run`` subcommand: one co-simulation of an SSP system into a CSV file.

Everything is checked before anything runs: the output path, every ``--set`` (component,
variable, not a connected input, a value of the variable's type within the [min, max] its FMU
declares), the times, the number of steps (refused above ``--max-steps``) and the output
interval; each refusal is one line naming the option, the value and what is allowed.
SIGINT and SIGTERM end the run at the next step (never inside an FMI call): the rows
recorded so far are written, and the exit status is 130 or 143. The FMUs' messages go to
``--log FILE`` (or the terminal with ``--verbose``), not the terminal.
``--core`` picks the stepping loop (flexcosim.master.compiled_core: compiled C where a compiler is there).
See docs/cosimulation.md.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import signal
import sys
from collections.abc import Iterator
from pathlib import Path

from flexcosim.master.execution import ExtrapolationUnsupportedError, Master, RunResult
from flexcosim.master.output_files import (
    OutputCollisionError,
    check_distinct,
    run_output_files,
    step_figure_path,
)
from flexcosim.master.stepping import StopRequest, TimeGrid
from flexcosim.system.model import System, SystemDefinitionError, integer_multiple


class RunOptionError(ValueError):
    """A ``flexcosim run`` option that cannot be honoured, in one line naming it."""


class RunFailedError(RuntimeError):
    """The run ended early on an FMU error or a non-finite value (its rows are written)."""


def check_output(path: Path, option: str = "--output") -> None:
    """An output file that can be created or overwritten, found by trying (the folders and a
    sibling are created and removed again; flexcosim.files.probe_writable)."""
    # deferred: needed only on this branch of a run (start-up time)
    from flexcosim.files import probe_writable

    problem = probe_writable(path)
    if problem is not None:
        raise RunOptionError(f"{option} {path}: {problem}")


PLOT_FORMATS = (".png", ".pdf", ".svg")


def check_outputs(args: argparse.Namespace, output: Path) -> None:
    """Every file ``flexcosim run`` writes, checked before anything runs: ``--output`` of a
    known format (by extension), ``--log``, ``--plot`` (a .png, .pdf or .svg), and with
    ``--adaptive`` the step log and step figure named after them: each one that can be
    written, none of them the archive the run reads or another of them
    (flexcosim.master.output_files)."""
    # deferred: needed only on this branch of a run (start-up time)
    from flexcosim.master.result_files import result_format

    try:
        result_format(output)
    except ValueError as error:
        raise RunOptionError(f"--output {output}: {error}") from None
    plot = Path(args.plot) if args.plot else None
    if plot is not None and plot.suffix.lower() not in PLOT_FORMATS and not plot.is_dir():
        raise RunOptionError(f"--plot {plot}: give a file name ending in "
                             f"{', '.join(PLOT_FORMATS)}")
    files = run_output_files(output, Path(args.log) if args.log else None, plot,
                             adaptive=getattr(args, "adaptive", False))
    check_not_inputs(files, [Path(args.ssp)])
    for option, path in files.items():
        check_output(path, option if option.startswith("--") else f"{option}:")


def check_not_inputs(files: dict[str, Path], inputs: list[Path]) -> None:
    """Refuse an output that is one of the run's inputs or another output
    (flexcosim.master.output_files.check_distinct) as a RunOptionError."""
    try:
        check_distinct(files, inputs)
    except OutputCollisionError as error:
        raise RunOptionError(str(error)) from None


def apply_assignments(system: System, assignments: list[str]) -> None:
    """Apply ``--set component.variable=value`` options, each checked against the FMU
    (flexcosim.system.settings: the one checker of every command's ``--set``)."""
    if not assignments:  # the checker reads the FMUs with FMPy: only for a --set
        return
    # deferred: needed only on this branch of a run (start-up time)
    from flexcosim.system.settings import SettingError, checked_setting, parse_assignment

    try:
        for text in assignments:
            reference, value_text = parse_assignment(text)
            system.set_parameter(reference, checked_setting(system, reference, value_text))
    except SettingError as error:
        raise RunOptionError(str(error)) from None


def apply_component_steps(system: System, assignments: list[str]) -> None:
    """``--component-step COMPONENT=N``: multi-rate step multiples."""
    for text in assignments:
        name, _, multiple = text.partition("=")
        if name not in system.components or not multiple.isdigit() or int(multiple) < 1:
            raise RunOptionError(f"--component-step {text}: expected COMPONENT=N with N a positive "
                                 "integer")
        system.components[name].step_multiple = int(multiple)


def check_component_steps(system: System, grid: TimeGrid) -> None:
    """``--component-step COMPONENT=N``: N at most the run's base steps (a component whose
    step is longer than the run would step once, over the whole run)."""
    for name, component in system.components.items():
        if component.step_multiple > grid.n_steps:
            raise RunOptionError(f"--component-step {name}={component.step_multiple}: more than "
                                 f"the run's {grid.n_steps} base steps of {grid.step:g} s; give "
                                 f"N <= {grid.n_steps}")


def _time_options(args: argparse.Namespace) -> str:
    given = [f"--{name.replace('_', '-')} {getattr(args, name)!r}" for name in ("step", "stop_time")
             if getattr(args, name) is not None]
    return " ".join(given) or "the archive's DefaultExperiment"


def check_times(master: Master, args: argparse.Namespace) -> TimeGrid:
    """The time grid of the run, checked: times in range, the step count under the limit,
    the output interval a multiple of the step."""
    try:
        grid = master.time_grid(stop_time=args.stop_time)
    except SystemDefinitionError as error:
        raise RunOptionError(f"{_time_options(args)}: {error}") from None
    limit = args.max_steps
    if not limit >= 1:  # NaN included
        raise RunOptionError(f"--max-steps {limit!r}: must be a number of steps >= 1")
    if grid.n_steps > limit:
        raise RunOptionError(
            f"{_time_options(args)}: {float(grid.n_steps):.3g} steps of {grid.step:g} s to "
            f"{grid.stop:g} s, more than the limit of {limit:.3g} (--max-steps raises it)")
    if args.output_interval is not None:
        try:
            integer_multiple(args.output_interval, grid.step, f"--output-interval {args.output_interval!r}")
        except SystemDefinitionError as error:
            raise RunOptionError(f"{error}: give a positive multiple of the step") from None
    return grid


@contextlib.contextmanager
def stop_on_signals() -> Iterator[StopRequest]:
    """SIGINT and SIGTERM set a stop request instead of raising inside an FMI call."""
    request = StopRequest()
    previous = {number: signal.signal(number, request) for number in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield request
    finally:
        for number, handler in previous.items():
            signal.signal(number, handler)


def adaptive_settings(args: argparse.Namespace):
    """The AdaptiveSettings of ``--adaptive`` (None without it); an adaptive option without
    ``--adaptive`` is refused, since it would do nothing."""
    # deferred: needed only on this branch of a run (start-up time)
    from flexcosim.master.adaptive import AdaptiveSettings

    if not getattr(args, "adaptive", False):
        for option in ("rtol", "atol", "min_step", "max_step", "initial_step"):
            if getattr(args, option, None) is not None:
                raise RunOptionError(f"--{option.replace('_', '-')} {getattr(args, option)!r}: "
                                     "only with --adaptive")
        return None
    defaults = AdaptiveSettings()
    return AdaptiveSettings(rtol=defaults.rtol if args.rtol is None else args.rtol,
                            atol=defaults.atol if args.atol is None else args.atol,
                            min_step=args.min_step,
                            max_step=args.max_step, initial_step=args.initial_step,
                            estimate=args.error_estimate, rollback=not args.no_rollback)


def real_time_pacer(args: argparse.Namespace):
    """The RealTimePacer of ``--real-time [FACTOR]`` (None without it); refused in one line with
    ``--core compiled``, which tells no observer (docs/cosimulation.md#real-time-pacing)."""
    factor = getattr(args, "real_time", None)
    if factor is None:
        return None
    # deferred: needed only on this branch of a run (start-up time)
    from flexcosim.master.pacing import RealTimePacer

    try:
        pacer = RealTimePacer(factor)
    except ValueError as error:
        raise RunOptionError(str(error)) from None
    if args.core == "compiled":
        raise RunOptionError(f"--real-time {factor:g}: the compiled stepping core cannot be "
                             "paced (it tells no observer); use --core auto or python")
    return pacer


def adaptive_summary(result: RunResult, output: Path) -> str:
    """The summary of an adaptive run: accepted and rejected macro steps, doSteps,
    rollbacks, those taken at --min-step above the tolerance, the range of the accepted steps."""
    log = result.steps
    lengths = [h for h, ok in zip(log.length, log.accepted) if ok] or [0.0]
    return (f"{output}: {result.n_rows} rows, {log.n_accepted} accepted, {log.n_rejected} "
            f"rejected macro steps, {log.do_steps} doSteps, {log.rollbacks} rollbacks, "
            + (f"{log.forced} at --min-step above the tolerance, " if log.forced else "")
            + f"steps of "
            f"{min(lengths):.3g} to {max(lengths):.3g} s (adaptive, {log.estimate}, "
            f"{result.algorithm}) in {result.wall_time:.2f} s")


def summary(result: RunResult, output: Path) -> str:
    """What really happened: rows, steps done (of those planned), the shortened last step."""
    if result.steps is not None:
        return adaptive_summary(result, output)
    steps = (f"{result.steps_done} steps" if result.ok
             else f"{result.steps_done} of {result.n_steps} steps")
    shortened = ""
    extrapolated = f", extrapolation {result.extrapolation}" if result.extrapolation else ""
    extrapolated += ", input derivatives" if result.input_derivatives else ""
    if result.last_step and result.steps_done == result.n_steps:
        shortened = f", the last shortened to {result.last_step:.6g} s"
    return (f"{output}: {result.n_rows} rows, {steps} of {result.step_size:g} s{shortened} "
            f"({result.algorithm}{extrapolated}) in {result.wall_time:.2f} s")


def _write_fmu_messages(result: RunResult, captured: str, args: argparse.Namespace) -> str:
    """The FMUs' log messages and their own error prints: to --log FILE, or the terminal
    with --verbose; otherwise kept out of the terminal (the error line carries the gist)."""
    lines = [f"{name}: {message}" for name, messages in result.log.items() for message in messages]
    text = "".join(line + "\n" for line in lines) + captured
    if args.log:
        # deferred: needed only on this branch of a run (start-up time)
        from flexcosim.files import write_atomically

        try:
            write_atomically(args.log, text.encode())
        except OSError as error:
            return f"--log {args.log}: cannot be written ({error.strerror or error})"
    if args.verbose and text:
        sys.stderr.write(text)
    return ""


def run_command(args: argparse.Namespace, system: System, output: Path) -> None:
    """Run ``system`` with the options of ``flexcosim run``; raise on refusal or failure,
    exit with 130/143 on SIGINT/SIGTERM after writing the rows recorded so far."""
    # deferred: needed only on this branch of a run (start-up time)
    from flexcosim.master.result_files import ResultWriteError
    from flexcosim.runs.progress import ProgressBar

    check_not_inputs({"--output": output, **({"--log": Path(args.log)} if args.log else {})},
                     [component.fmu for component in system.components.values()])
    apply_component_steps(system, args.component_step or [])
    if args.core == "compiled":
        # deferred: needed only on this branch of a run (start-up time)
        from flexcosim.master import compiled_core as core

        if not core.available():
            raise RunOptionError(f"--core compiled: the compiled stepping core is not available: "
                                 f"{core.unavailable_reason()} (use --core python)")
    adaptive = adaptive_settings(args)
    pacer = real_time_pacer(args)
    try:
        master = Master(system, step_size=args.step, algorithm=args.algorithm,
                        output_interval=args.output_interval, core=args.core, adaptive=adaptive,
                        extrapolation=args.extrapolation,
                        input_derivatives=getattr(args, "input_derivatives", False))
    except ExtrapolationUnsupportedError as error:
        raise RunOptionError(str(error)) from None
    except SystemDefinitionError as error:
        prefix = "--adaptive" if adaptive is not None else _time_options(args)
        raise RunOptionError(f"{prefix}: {error}") from None
    grid = check_times(master, args)
    check_component_steps(system, grid)
    if adaptive is not None:
        try:
            adaptive.resolve(grid.step, grid.stop - grid.start, grid.stop)
        except SystemDefinitionError as error:
            raise RunOptionError(str(error)) from None
    bar = ProgressBar(f"{Path(args.ssp).name}")  # keeps the real standard error
    fmu_stderr = io.StringIO()  # the FMUs print their errors to stderr too, for hosts without a log
    with stop_on_signals() as stop:
        try:
            with contextlib.redirect_stderr(fmu_stderr):
                result = master.run(stop_time=args.stop_time, progress=bar, stop=stop,
                                    output=output, observers=[pacer] if pacer else [])
        except ResultWriteError as error:
            bar.close()
            raise RunFailedError(str(error)) from None
        bar.close()
        log_problem = _write_fmu_messages(result, fmu_stderr.getvalue(), args)
        if result.steps is not None:
            # deferred: needed only on this branch of a run (start-up time)
            from flexcosim.master.step_log import step_log_path, write_step_log

            write_step_log(result.steps, step_log_path(output))
    pacing = pacer.summary() if pacer is not None else None
    print(summary(result, output) + (f"; {pacing.text()}" if pacing else ""))
    if pacing is not None and pacing.warning():
        print(f"flexcosim run: warning: {pacing.warning()}", file=sys.stderr)
    if args.plot:
        _plot(args, result, output)
    recorded = f"the {result.n_rows} rows recorded up to then are in {output}"
    if result.interrupted is not None:
        print(f"flexcosim run: {result.interrupted} ({recorded})", file=sys.stderr)
        raise SystemExit(128 + result.interrupted.signal)
    if result.error is not None:
        raise RunFailedError(f"{result.error} ({recorded})")
    if log_problem:
        raise RunFailedError(log_problem)


def _plot(args: argparse.Namespace, result: RunResult, output: Path) -> None:
    """``--plot``: the main signals, read back from the result file."""
    # deferred: needed only on this branch of a run (start-up time)
    from flexcosim.figures.plots import plot_run
    from flexcosim.master.result_files import read_result

    data = read_result(output)
    print(plot_run(data, args.plot, title=f"{Path(args.ssp).name} "
                   f"({result.algorithm}, h = {result.step_size:g} s)"))
    if result.steps is not None:
        # deferred: needed only on this branch of a run (start-up time)
        from flexcosim.figures.plots import plot_step_sizes

        print(plot_step_sizes(result.steps, data, step_figure_path(Path(args.plot)),
                              title=Path(args.ssp).name))
