"""The checks of one run before anything runs, shared by ``flexcosim.run`` and ``flexcosim run``.

Everything is checked before anything runs: the output path, every ``set`` (component,
variable, not a connected input, a value of the variable's type within the [min, max] its FMU
declares), the times, the number of steps (refused above ``max_steps``) and the output
interval; each refusal is one line naming the option, the value and what is allowed (the
command line's option names: the same line from the library and the shell).
See docs/cosimulation.md#the-run-command.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from flexcosim.api.options import RunOptions
from flexcosim.master.stepping import TimeGrid
from flexcosim.system.model import System, SystemDefinitionError, integer_multiple

if TYPE_CHECKING:
    from flexcosim.master.adaptive import AdaptiveSettings
    from flexcosim.master.execution import Master
    from flexcosim.master.pacing import RealTimePacer


class RunOptionError(ValueError):
    """A ``flexcosim run`` option that cannot be honoured, in one line naming it."""


def check_output(path: Path, option: str = "--output") -> None:
    """An output file that can be created or overwritten, found by trying (the folders and a
    sibling are created and removed again; flexcosim.files.probe_writable)."""
    # deferred: needed only on this branch of a run (start-up time)
    from flexcosim.files import probe_writable

    problem = probe_writable(path)
    if problem is not None:
        raise RunOptionError(f"{option} {path}: {problem}")


PLOT_FORMATS = (".png", ".pdf", ".svg")


def check_outputs(args: RunOptions, archive: Path, output: Path | None) -> None:
    """Every file a run writes, checked before anything runs: ``--output`` of a
    known format (by extension), ``--log``, ``--plot`` (a .png, .pdf or .svg), and with
    ``--adaptive`` the step log and step figure named after them: each one that can be
    written, none of them the archive the run reads or another of them
    (flexcosim.master.output_files)."""
    # deferred: needed only on this branch of a run (start-up time)
    from flexcosim.master.output_files import run_output_files
    from flexcosim.master.result_files import result_format

    if output is not None:
        try:
            result_format(output)
        except ValueError as error:
            raise RunOptionError(f"--output {output}: {error}") from None
    plot = Path(args.plot) if args.plot else None
    if plot is not None and plot.suffix.lower() not in PLOT_FORMATS and not plot.is_dir():
        raise RunOptionError(f"--plot {plot}: give a file name ending in "
                             f"{', '.join(PLOT_FORMATS)}")
    files = run_output_files(output, Path(args.log) if args.log else None, plot,
                             adaptive=bool(args.adaptive))
    check_not_inputs(files, [archive])
    for option, path in files.items():
        check_output(path, option if option.startswith("--") else f"{option}:")


def check_not_inputs(files: dict[str, Path], inputs: list[Path]) -> None:
    """Refuse an output that is one of the run's inputs or another output
    (flexcosim.master.output_files.check_distinct) as a RunOptionError."""
    # deferred: needed only on this branch of a run (start-up time)
    from flexcosim.master.output_files import OutputCollisionError, check_distinct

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


def time_options(args: RunOptions) -> str:
    """The time options given, as the command line writes them (for a refusal)."""
    given = [f"--{name.replace('_', '-')} {getattr(args, name)!r}" for name in ("step", "stop_time")
             if getattr(args, name) is not None]
    return " ".join(given) or "the archive's DefaultExperiment"


def check_times(master: Master, args: RunOptions) -> TimeGrid:
    """The time grid of the run, checked: times in range, the step count under the limit,
    the output interval a multiple of the step."""
    try:
        grid = master.time_grid(stop_time=args.stop_time)
    except SystemDefinitionError as error:
        raise RunOptionError(f"{time_options(args)}: {error}") from None
    limit = args.max_steps
    if not limit >= 1:  # NaN included
        raise RunOptionError(f"--max-steps {limit!r}: must be a number of steps >= 1")
    if grid.n_steps > limit:
        raise RunOptionError(
            f"{time_options(args)}: {float(grid.n_steps):.3g} steps of {grid.step:g} s to "
            f"{grid.stop:g} s, more than the limit of {limit:.3g} (--max-steps raises it)")
    if args.output_interval is not None:
        try:
            integer_multiple(args.output_interval, grid.step, f"--output-interval {args.output_interval!r}")
        except SystemDefinitionError as error:
            raise RunOptionError(f"{error}: give a positive multiple of the step") from None
    return grid


def adaptive_settings(args: RunOptions) -> AdaptiveSettings | None:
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


def real_time_pacer(args: RunOptions) -> RealTimePacer | None:
    """The RealTimePacer of ``--real-time [FACTOR]`` (None without it); refused in one line with
    ``--core compiled``, which tells no observer (docs/cosimulation.md#real-time-pacing)."""
    factor = args.real_time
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
