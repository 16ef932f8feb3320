"""Studies, sweeps, stability limits and robustness maps from typed options: the library's
batches, which ``flexcosim study|sweep|stability|robustness`` call and print.

Each turns its options into the room's configuration (flexcosim.studies), executes the
runs on worker processes or Dask (flexcosim.runs.executor), writes the results and figures
into ``out`` and returns the result with the paths written. Nothing is printed: the command
line's notices go to ``notify``, the FMUs' messages to ``on_record``. No signal handler is
installed here: the command line installs its own at its top (flexcosim.runs.interruption),
and ``stop`` (an event or a callback) ends a batch from another thread, the finished runs
kept in ``out``. See docs/python-api.md#studies-sweeps-and-maps.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from flexcosim.api.options import (
    BatchOptions,
    RobustnessOptions,
    StabilityOptions,
    StudyOptions,
    SweepOptions,
    assignment_texts,
    replacement_sources,
)
from flexcosim.system.model import ParameterValue

Notify = Callable[[str], None]


@dataclass
class Batch:
    """What a batch produced: its result object and the files it wrote."""

    result: Any
    paths: list[Path] = field(default_factory=list)


@dataclass
class Hooks:
    """The caller's part in a batch: progress (a fraction), each run's record as it ends,
    a stop (flexcosim.api.stopping), the command line's notices (on standard error) and
    the notes of what a replacement kept and dropped (on standard output)."""

    progress: Callable[[float], None] | None = None
    on_record: Callable[[Any, Any], None] | None = None
    stop: Any = None
    notify: Notify | None = None
    note: Notify | None = None


def overrides(options: BatchOptions) -> dict[str, ParameterValue]:
    """``set`` as {reference: value text}; the study, sweep or map reads each text as its
    variable's type when it checks it (flexcosim.system.settings)."""
    # deferred: a command imports only the machinery it runs (start-up time)
    from flexcosim.system.settings import parse_assignment

    return dict(parse_assignment(text) for text in assignment_texts(options.set))


def archive_of(options: BatchOptions, path: str | Path) -> Path:
    """The archive ``path``, or with ``native`` its native twin."""
    if not options.native:
        return Path(path)
    # deferred: a command imports only the machinery it runs (start-up time)
    from flexcosim.packaging.native import native_archive

    return native_archive(path)


def roles_and_limits(options: BatchOptions) -> dict[str, Any]:
    """The role, limit and ``replace`` options shared by the batches, as config fields."""
    # deferred: a command imports only the machinery it runs (start-up time)
    from flexcosim.runs.checks import Limits

    return {"plant": options.plant, "controller": options.controller,
            "reference": options.reference,
            "limits": Limits(runs=options.max_runs, steps=options.max_steps),
            "replace": replacement_sources(options.replace)}


def execute_batch(kind: str, run: Callable[..., Any], config: Any, options: BatchOptions,
                  out: Path, write: Callable[[Any, Path], list[Path]],
                  figures: Callable[[Any, Path], list[Path]], hooks: Hooks) -> Batch:
    """Execute the runs of ``config`` on the options' executor, storing them in ``out``;
    write the results (and figures unless ``no_plots``). An interruption (a signal of the
    command line, or ``hooks.stop``) raises flexcosim.runs.interruption.Interrupted."""
    # deferred: a command imports only the machinery it runs (start-up time)
    from flexcosim.api.stopping import stop_request
    from flexcosim.runs.executor import make_executor
    from flexcosim.runs.interruption import stopped_by

    request = stop_request(hooks.stop)
    asked = None if request is None else (lambda: request.signal is not None)
    with stopped_by(asked), make_executor(workers=options.workers,
                                          scheduler=options.scheduler) as executor:
        if getattr(executor, "capped_from", None) and hooks.notify is not None:
            hooks.notify(f"flexcosim {kind}: --workers {executor.capped_from}: using "
                         f"{executor.workers}, one per core this process may use (more "
                         "processes than cores only take turns)")
        result = run(config, out=out, executor=executor, progress=hooks.progress,
                     on_record=hooks.on_record)
    paths = write(result, out)
    if not options.no_plots:
        paths += figures(result, out)
    return Batch(result, paths)


def study_batch(archive: str | Path, options: StudyOptions, out: Path, hooks: Hooks) -> Batch:
    """A step-size study (flexcosim.studies.step_size)."""
    # deferred: a command imports only the machinery it runs (start-up time)
    from flexcosim.figures.plots import study_figures
    from flexcosim.studies.step_size import StudyConfig, run_study, write_results

    config = StudyConfig(ssp=archive_of(options, archive), steps=list(options.steps),
                         algorithms=list(options.algorithms),
                         extrapolation=list(options.extrapolation),
                         input_derivatives=options.input_derivatives,
                         controller_steps=_list(options.controller_steps),
                         stop_time=options.stop_time, reference_step=options.reference_step,
                         transient=options.transient, bound=options.bound,
                         error_grid=options.error_grid, parameters=overrides(options),
                         **roles_and_limits(options))
    return execute_batch("study", run_study, config, options, out, write_results,
                         study_figures, hooks)


def sweep_batch(archive: str | Path, options: SweepOptions, out: Path, hooks: Hooks) -> Batch:
    """A parameter sweep (flexcosim.studies.sweep)."""
    # deferred: a command imports only the machinery it runs (start-up time)
    from flexcosim.figures.plots import sweep_figures
    from flexcosim.studies.sweep import SweepConfig, parse_variation, run_sweep, write_results

    config = SweepConfig(ssp=archive_of(options, archive),
                         variations=[parse_variation(v) for v in options.vary],
                         samples=options.samples, seed=options.seed, levels=options.grid,
                         algorithm=options.algorithm, step=options.step,
                         stop_time=options.stop_time, extrapolation=options.extrapolation,
                         controller_step=options.controller_step, transient=options.transient,
                         bound=options.bound, parameters=overrides(options),
                         **roles_and_limits(options))
    return execute_batch("sweep", run_sweep, config, options, out, write_results,
                         sweep_figures, hooks)


def robustness_batch(archives: list[str | Path], options: RobustnessOptions, out: Path,
                     hooks: Hooks) -> Batch:
    """Maps of the bounded region (flexcosim.studies.robustness)."""
    # deferred: a command imports only the machinery it runs (start-up time)
    from flexcosim.figures.robustness import robustness_figures
    from flexcosim.studies import robustness as maps

    axes = [maps.parse_axis(text) for text in options.axis or []]
    axes += [maps.parse_scale(text) for text in options.scale or []]
    if options.steps:
        axes.append(maps.step_axis(list(options.steps)))
    verdict = maps.VerdictOptions(bound=options.bound, window=options.window,
                                  band=options.band, drift=options.drift)
    config = maps.RobustnessConfig(
        archives=[archive_of(options, p) for p in archives], axes=axes, step=options.step,
        stop_time=options.stop_time, algorithm=options.algorithm,
        extrapolation=options.extrapolation, plant=options.plant,
        controller=options.controller, reference=options.reference,
        resolution=options.resolution, options=verdict, parameters=overrides(options),
        combined=options.combined or 0,
        combined_axes=options.combined_axes.split(",") if options.combined_axes else None,
        limits=roles_and_limits(options)["limits"], replace=replacement_sources(options.replace))
    return execute_batch("robustness", maps.run_robustness, config, options, out,
                         maps.write_results, robustness_figures, hooks)


def stability_batch(archive: str | Path, options: StabilityOptions, out: Path,
                    hooks: Hooks) -> Batch:
    """Predicted stability limits (flexcosim.studies.stability); ``measure`` adds the
    verdicts of the same steps run through the FMUs, as a study's runs."""
    # deferred: a command imports only the machinery it runs (start-up time)
    from flexcosim.api.running import load_system
    from flexcosim.runs.setup import Roles
    from flexcosim.studies import stability as sc

    ssp = archive_of(options, archive)
    replace = replacement_sources(options.replace)
    system = load_system(ssp, options.set, replace, hooks.note)
    roles = Roles.for_system(system, plant=options.plant, controller=options.controller,
                             reference=options.reference)
    sc.check_replaced_roles(replace, roles.plant, roles.controller)
    config = sc.StabilityConfig(ssp, list(options.steps), list(options.algorithms),
                                list(options.controller_multiples), list(options.extrapolation),
                                options.extrapolate_at, options.theta_op, roles.plant,
                                roles.controller)
    sc.check_config(config, system, options.growth_time if options.measure else None,
                    options.max_steps)
    prediction = sc.predict(config, system)
    paths: list[Path] = []
    if options.measure:
        paths += _measure_stability(ssp, options, out, hooks, prediction, config)
    paths += sc.write_tables(prediction, out)
    if not options.no_plots:
        paths += sc.radius_figure(prediction, out)
    return Batch(prediction, paths)


def _measure_stability(ssp: Path, options: StabilityOptions, out: Path, hooks: Hooks,
                       prediction: dict[str, Any], config: Any) -> list[Path]:
    """``measure``: the steps run through the FMUs as a study, and the growth runs."""
    # deferred: a command imports only the machinery it runs (start-up time)
    from flexcosim.studies import stability as sc
    from flexcosim.studies.step_size import StudyConfig, run_study, write_results

    steps = list(options.steps)
    study = StudyConfig(ssp=ssp, steps=steps, algorithms=list(options.algorithms),
                        stop_time=options.stop_time, reference_step=min(steps),
                        transient=options.transient, bound=options.bound,
                        parameters=overrides(options), **roles_and_limits(options))
    batch = execute_batch("stability", run_study, study, options, out, write_results,
                          lambda result, folder: [], hooks)
    sc.attach_bounded(prediction, batch.result.runs)
    sc.attach_growth(prediction, sc.measure_growth(config, options.growth_time,
                                                   replacement_sources(options.replace)))
    return batch.paths


def _list(values: Any) -> list | None:
    return None if values is None else list(values)
