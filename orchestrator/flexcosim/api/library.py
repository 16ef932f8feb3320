"""The public functions of ``import flexcosim``: typed keyword parameters, one per option of
the command of the same name, with its default; the result as Python objects.

Each function gathers its keywords into the command's options object (flexcosim.api.options),
checks them (a wrong type or choice in one line), and calls the library code the command line
calls too (flexcosim.api.running, flexcosim.api.batches): the same defaults, the same checks
before anything runs, the same one-line messages, raised as :class:`FlexcosimError`. Nothing
is printed; files are written only where ``output=``/``out=``/``log=``/``plot=`` ask.
Safe to call from several threads at once (no signal handler, no redirection, no shared
state). Documented with executed examples in docs/python-api.md.
"""

from __future__ import annotations

import dataclasses
import tempfile
import warnings
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from flexcosim.api import batches
from flexcosim.api.errors import FlexcosimError, refusals
from flexcosim.api.options import (
    Assignments,
    BatchOptions,
    BuildOptions,
    Options,
    PathArg,
    Replacements,
    RobustnessOptions,
    RunOptions,
    StabilityOptions,
    StudyOptions,
    SweepOptions,
)
from flexcosim.api.running import RunResult, execute, load
from flexcosim.api.stopping import Stop
from flexcosim.master.choices import ALGORITHMS, DEFAULT_ALGORITHM
from flexcosim.runs.limits import MAX_RUN_STEPS, MAX_RUNS, MAX_STEPS

if TYPE_CHECKING:
    from flexcosim.runs.run import RunRecord, RunSpec
    from flexcosim.studies.robustness import RobustnessResult
    from flexcosim.studies.step_size import StudyResult
    from flexcosim.studies.sweep import SweepResult

Progress = Callable[[float], None]
OnRecord = Callable[["RunSpec", "RunRecord"], None]

__all__ = ["FlexcosimError", "RunResult", "build", "build_fmus", "load", "robustness", "run",
           "stability", "study", "sweep"]


def _gather(cls: type[Options], given: Mapping[str, Any]) -> Any:
    """The options object of ``cls`` from a function's keyword values."""
    return cls(**{f.name: given[f.name] for f in dataclasses.fields(cls)})


def run(archive: PathArg, *, stop_time: float | None = None, step: float | None = None,
        algorithm: str = DEFAULT_ALGORITHM, set: Assignments | None = None,
        component_step: Mapping[str, int] | Sequence[str] | None = None,
        output: PathArg | None = None, output_interval: float | None = None,
        plot: PathArg | None = None, core: str = "auto", extrapolation: int = 0,
        input_derivatives: bool = False, max_steps: float = MAX_RUN_STEPS,
        log: PathArg | None = None, adaptive: bool = False, rtol: float | None = None,
        atol: float | None = None, min_step: float | None = None,
        max_step: float | None = None, initial_step: float | None = None,
        error_estimate: str = "prediction", no_rollback: bool = False,
        replace: Replacements | None = None, real_time: float | None = None,
        progress: Progress | None = None, stop: Stop = None) -> RunResult:
    """One co-simulation of an SSP system (``flexcosim run``; docs/cosimulation.md#the-run-command).

    archive: an .ssp archive, .ssd file or unpacked SSP folder.
    stop_time: end of the run [s] (default: the archive's DefaultExperiment).
    step: the macro step [s] (default: the archive's OSP annotation).
    algorithm: "gauss-seidel" (default) or "jacobi".
    set: parameter overrides, {"plant.m_tip": 0.1} (checked against the FMUs).
    component_step: multi-rate, {"controller": 2}: that component steps every 2 macro steps.
    output: a .csv, .mat or .npz file the rows also go to, as the run goes.
    output_interval: seconds between recorded rows (a multiple of the step).
    plot: a .png, .pdf or .svg figure of the main signals.
    core: "auto" (compiled where a C compiler is), "python" or "compiled".
    extrapolation: order 0, 1 or 2 of the master's input extrapolation.
    input_derivatives: pass FMI input derivatives (native FMUs).
    max_steps: refuse runs of more base steps than this.
    log: a file for the FMUs' log messages (they are in ``result.log`` anyway).
    adaptive, rtol, atol, min_step, max_step, initial_step, error_estimate, no_rollback: the
        adaptive macro step with rollback and its settings (docs/cosimulation.md).
    replace: components of one's own in place of the archive's, {"controller": PATH.fmu} or
        {"controller": an object with do_step(t, h) and the connectors as attributes},
        checked against the replaced component's connections before anything runs
        (docs/python-api.md#your-own-controller).
    real_time: pace the macro steps to the wall clock, this many times real time (1: real
        time); ``result.pacing`` says the factor achieved, the overruns and the jitter.
    progress: called with the fraction done (every 1 %).
    stop: a threading.Event or a callable; once set / true the run ends at the next step
        with the rows recorded so far (``result.interrupted`` says when).

    A run that fails midway (an FMU error, a non-finite value) returns the rows it recorded,
    with ``result.error`` set; a refused option raises FlexcosimError before anything runs.
    """
    options = _gather(RunOptions, locals())
    return execute(archive, options, progress=progress, stop=stop)


def _batch(kind: str, make: Callable[..., batches.Batch], target: Any, options: BatchOptions,
           hooks: batches.Hooks) -> Any:
    """Check, then execute a batch in ``out`` (without one: a temporary folder, no figures)."""
    # deferred: the batch machinery only for batches
    from flexcosim.runs.interruption import Interrupted

    with refusals(kind):
        options.check()
        try:
            if options.out is not None:
                return make(target, options, Path(options.out), hooks).result
            with tempfile.TemporaryDirectory(prefix=f"flexcosim-{kind}-") as scratch:
                quiet = dataclasses.replace(options, no_plots=True)
                return make(target, quiet, Path(scratch), hooks).result
        except Interrupted as interruption:
            if interruption.signum:
                raise
            kept = f"in {Path(options.out) / 'runs.jsonl'}" if options.out else "nowhere (no out=)"
            raise FlexcosimError(kind, f"stopped by the caller: the finished runs are kept {kept}") \
                from None


def study(archive: PathArg, steps: Sequence[float], *,
          algorithms: Sequence[str] = ALGORITHMS, controller_steps: Sequence[float] | None = None,
          extrapolation: Sequence[int] = (0,), input_derivatives: bool = False,
          reference_step: float | None = None, error_grid: float | None = None,
          stop_time: float | None = None, transient: float | None = None, bound: float = 1.0,
          plant: str | None = None, controller: str | None = None, reference: str | None = None,
          max_runs: int = MAX_RUNS, max_steps: float = MAX_STEPS, set: Assignments | None = None,
          native: bool = False, out: PathArg | None = None, workers: int | None = None,
          scheduler: str | None = None, no_plots: bool = False,
          replace: Replacements | None = None, progress: Progress | None = None,
          on_record: OnRecord | None = None, stop: Stop = None) -> StudyResult:
    """A step-size study (``flexcosim study``; docs/cosimulation.md#step-size-studies).

    steps: the macro steps [s]; algorithms: the coupling schemes; controller_steps:
    controller sample times (integer multiples of every step); extrapolation: orders, one
    series each; input_derivatives: FMI input derivatives in every series; reference_step:
    the Gauss-Seidel reference run's step (default: the smallest step / 10); error_grid: the
    common grid of the errors [s]; transient: excluded from RMS, max and boundedness [s]
    (study, sweep, stability). The batch options (all batches): stop_time; bound [rad];
    plant, controller, reference: the components of the roles; max_runs, max_steps: the
    largest batch allowed; set: parameter overrides in every run; native: the native twin of
    the archive; out: the folder of results.json, the tables, figures and runs.jsonl (a
    second call resumes; default: a temporary folder, nothing kept, no figures); workers:
    local processes (default one per core); scheduler: a Dask address; no_plots; replace:
    components replaced in every run by FMU paths or in-process objects (as in run; an object
    travels pickled to the worker processes); progress, on_record (each run's spec and record
    as it ends), stop (as in run).

    Returns the study: ``runs``, ``orders`` (verification-grade, per scheme), ``boundaries``.
    """
    options = _gather(StudyOptions, locals())
    return _batch("study", batches.study_batch, archive, options,
                  batches.Hooks(progress, on_record, stop))


def sweep(archive: PathArg, vary: Sequence[str], *, samples: int | None = None,
          grid: int | None = None, seed: int = 0, algorithm: str = DEFAULT_ALGORITHM,
          step: float | None = None, extrapolation: int = 0, controller_step: float | None = None,
          stop_time: float | None = None, transient: float | None = None, bound: float = 1.0,
          plant: str | None = None, controller: str | None = None, reference: str | None = None,
          max_runs: int = MAX_RUNS, max_steps: float = MAX_STEPS, set: Assignments | None = None,
          native: bool = False, out: PathArg | None = None, workers: int | None = None,
          scheduler: str | None = None, no_plots: bool = False,
          replace: Replacements | None = None, progress: Progress | None = None,
          on_record: OnRecord | None = None, stop: Stop = None) -> SweepResult:
    """A Monte Carlo or grid sweep of parameters (``flexcosim sweep``;
    docs/cosimulation.md#parameter-sweeps).

    vary: ["plant.m_tip=0:0.1", "controller.law=1,2", "step=..."]; samples: Monte Carlo
    samples, or grid: levels per range (one of the two); seed; algorithm; step; extrapolation;
    controller_step: the controller's sample time (a multiple of the step). The batch options
    as in :func:`study`. Returns the sweep: ``runs`` and the summary statistics.
    """
    options = _gather(SweepOptions, locals())
    return _batch("sweep", batches.sweep_batch, archive, options,
                  batches.Hooks(progress, on_record, stop))


def robustness(archives: PathArg | Sequence[PathArg], *, axis: Sequence[str] | None = None,
               scale: Sequence[str] | None = None, steps: Sequence[float] | None = None,
               resolution: float = 0.02, window: float | None = None, band: float = 0.02,
               drift: float = 0.05, step: float | None = None, algorithm: str = DEFAULT_ALGORITHM,
               combined: int | None = None, combined_axes: str | None = None,
               extrapolation: int = 0, stop_time: float | None = None,
               bound: float = 1.0, plant: str | None = None,
               controller: str | None = None, reference: str | None = None,
               max_runs: int = MAX_RUNS, max_steps: float = MAX_STEPS,
               set: Assignments | None = None, native: bool = False, out: PathArg | None = None,
               workers: int | None = None, scheduler: str | None = None, no_plots: bool = False,
               replace: Replacements | None = None, progress: Progress | None = None,
               on_record: OnRecord | None = None,
               stop: Stop = None) -> RobustnessResult:
    """Maps of where each archive's controller stays bounded (``flexcosim robustness``;
    docs/robustness.md#maps).

    archives: one archive or several (one controller variant each); axis:
    ["plant.m_tip=0:0.2:7"] varied one at a time; scale: ["NAME=C.V1,C.V2:LOW:HIGH"] one factor
    on several parameters; steps: the macro step as an axis; resolution: the bisection's
    fraction of the span; window, band, drift, bound: the verdict (docs/robustness.md#verdicts);
    step, algorithm, extrapolation: of every run; combined: N points varying the axes together
    (combined_axes: "A,B" of them). The batch options as in :func:`study`. Returns the map:
    ``runs`` and the bounded bands per axis (``boundaries``).
    """
    options = _gather(RobustnessOptions, locals())
    paths = [archives] if isinstance(archives, (str, Path)) else list(archives)
    return _batch("robustness", batches.robustness_batch, paths, options,
                  batches.Hooks(progress, on_record, stop))


def stability(archive: PathArg, steps: Sequence[float], *,
              algorithms: Sequence[str] = ALGORITHMS, controller_multiples: Sequence[int] = (1,),
              extrapolation: Sequence[int] = (0,), extrapolate_at: float = 0.5,
              theta_op: float = 0.0, measure: bool = False, growth_time: float = 200.0,
              stop_time: float | None = None, transient: float | None = None, bound: float = 1.0,
              plant: str | None = None, controller: str | None = None, reference: str | None = None,
              max_runs: int = MAX_RUNS, max_steps: float = MAX_STEPS,
              set: Assignments | None = None, native: bool = False, out: PathArg | None = None,
              workers: int | None = None, scheduler: str | None = None, no_plots: bool = False,
              replace: Replacements | None = None, progress: Progress | None = None,
              on_record: OnRecord | None = None,
              stop: Stop = None) -> dict[str, Any]:
    """The largest stable macro step of a linear law (4, 5) predicted from the spectral radius
    of one co-simulation step (``flexcosim stability``; docs/cosimulation.md#predicted-stability).

    steps: the macro steps [s] (the limit bisected after the first unstable one); algorithms;
    controller_multiples: the controller steps every M macro steps; extrapolation: orders of
    the torque's extrapolation; extrapolate_at: where in the step [steps]; theta_op: the
    linearisation's hub angle [rad]; measure: also run the steps through the FMUs (growth runs
    of growth_time [s] and a study's runs). The batch options as in :func:`study`. Returns the
    prediction: per scheme and variant the radius at each step and the limits.
    """
    options = _gather(StabilityOptions, locals())
    return _batch("stability", batches.stability_batch, archive, options,
                  batches.Hooks(progress, on_record, stop))


def build_fmus(out: PathArg = "build") -> list[Path]:
    """Build the FMUs and .ssp archives into ``out`` (``flexcosim build``); the paths written."""
    options = BuildOptions(out=out)
    with refusals("build"):
        options.check()
        # deferred: the build machinery only for a build
        from flexcosim.packaging.project import build_all

        return build_all(Path(options.out))


def build(out: PathArg = "build") -> list[Path]:
    """Deprecated name of :func:`build_fmus` (kept for scripts written before it)."""
    warnings.warn("flexcosim.build is deprecated: use flexcosim.build_fmus", DeprecationWarning,
                  stacklevel=2)
    return build_fmus(out)


#: the functions of the API and their options' dataclass (a test holds them in step)
OPTIONS_OF = {run: RunOptions, study: StudyOptions, sweep: SweepOptions,
              robustness: RobustnessOptions, stability: StabilityOptions, build_fmus: BuildOptions}
#: the keywords of the API's functions that are not options: how the caller takes part
CALLER_KEYWORDS = ("archive", "archives", "progress", "on_record", "stop")
