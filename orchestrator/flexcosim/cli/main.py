"""The ``flexcosim`` command line: argparse subcommands, each a thin call into a module.

Errors are one line on stderr and a non-zero exit status, never a traceback.
"""

from __future__ import annotations

import argparse
import os
import re
import sys
from pathlib import Path

from flexcosim.cli.replacing import add_export_parser, add_replace_option, replacement_mapping
from flexcosim.master.choices import ALGORITHMS, CORES, DEFAULT_ALGORITHM
from flexcosim.master.extrapolation import EXTRAPOLATION_ORDERS
from flexcosim.runs.limits import MAX_RUN_STEPS, MAX_RUNS, MAX_STEPS
from flexcosim.system.model import ParameterValue

EXTRAPOLATION_HELP = ("order K of the master's input extrapolation: 0 holds the exchanged "
                      "values (the default), 1 or 2 hold the mean over the step of a polynomial "
                      "of degree K through the last K + 1 (docs/cosimulation.md)")


INPUT_DERIVATIVES_HELP = ("pass the time derivatives of the exchanged values to the inputs of "
                          "FMUs that declare canInterpolateInputs (the native build; FMI 2.0 "
                          "input derivatives, docs/cosimulation.md#input-derivatives)")


class CliError(Exception):
    """An error to report to the user in one line."""


def _cmd_build(args: argparse.Namespace) -> None:
    # deferred: a command imports only the machinery it runs (start-up time)
    from flexcosim.packaging.project import build_all

    for path in build_all(Path(args.out)):
        print(path)


def load_system(path: str, assignments: list[str] | None = None,
                replacements: list[str] | None = None):
    """Read an .ssp/.ssd (or unpacked folder), replace the ``--replace`` components
    (flexcosim.cli.replacing, each note printed) and apply ``component.variable=value``
    overrides, each checked against the FMU (flexcosim.cli.run_command.apply_assignments)."""
    # deferred: a command imports only the machinery it runs (start-up time)
    from flexcosim.cli.replacing import apply_replacements
    from flexcosim.cli.run_command import apply_assignments
    from flexcosim.system.archive_path import archive_path_problem
    from flexcosim.system.system_cache import read_archive

    problem = archive_path_problem(Path(path))
    if problem:
        raise CliError(problem)
    system = read_archive(path)  # an archive read before: from the cache
    for note in apply_replacements(system, replacements):
        print(note)
    apply_assignments(system, assignments or [])
    return system


def _cmd_run(args: argparse.Namespace) -> None:
    # deferred: a command imports only the machinery it runs (start-up time)
    from flexcosim.cli.run_command import check_outputs, run_command

    output = Path(args.output) if args.output else Path(Path(args.ssp).stem + ".csv")
    check_outputs(args, output)
    run_command(args, load_system(args.ssp, args.set, args.replace), output)


def _cmd_paper(args: argparse.Namespace) -> None:
    # deferred: a command imports only the machinery it runs (start-up time)
    from flexcosim.paper.examples import run_example, write_metrics, write_outputs
    from flexcosim.runs.checks import check_output_folder
    from flexcosim.runs.progress import ProgressBar

    out = Path(args.out) if args.out else Path("results") / f"example{args.example}"
    replace = replacement_mapping(args.replace)
    if replace and not args.robustness:
        raise CliError(f"--replace {args.replace[0]}: only with --robustness (the paper's "
                       "figures and metrics are of its own laws)")
    check_output_folder(out)  # before any law runs
    if args.sensing:  # docs/paper-examples.md#under-sensing
        _paper_sensing(args, out)
        return
    bar = ProgressBar(f"example {args.example}")
    result = run_example(args.example, Path(args.build), step_size=args.step,
                         stop_time=args.stop_time, progress=bar, native=args.native)
    bar.close()
    for path in write_outputs(result, out):
        print(path)
    if args.robustness:  # docs/robustness.md#what-the-maps-show
        # deferred: a command imports only the machinery it runs (start-up time)
        from flexcosim.paper.robustness import robustness_section

        bar = ProgressBar(f"example {args.example} robustness")
        paths, rows = robustness_section(args.example, Path(args.build), out / "robustness",
                                         progress=bar, native=args.native,
                                         stop_time=args.stop_time, replace=replace)
        bar.close()
        for path in [*paths, *write_metrics(result, out, rows)]:
            print(path)
    failed = [run for run in result.runs if run.error]
    if failed:
        raise CliError("; ".join(f"law {run.law}: {run.error}" for run in failed))


def _paper_sensing(args: argparse.Namespace, out: Path) -> None:
    """`flexcosim paper --sensing P ...`: the example under each profile into OUT/<profile>/,
    and OUT/sensing.md comparing the laws and the paper's claims across the profiles."""
    # deferred: a command imports only the machinery it runs (start-up time)
    from flexcosim.files import write_atomically
    from flexcosim.paper.examples import check_claims, run_example, write_outputs
    from flexcosim.paper.sensing import profile_parameters, sensed_archive, sensing_table
    from flexcosim.runs.progress import ProgressBar

    for profile in args.sensing:  # every option checked before anything runs
        profile_parameters(profile)
    sensed_archive(Path(args.build), args.example, "atsmc")
    results, claims, failed = {}, {}, []
    for profile in args.sensing:
        bar = ProgressBar(f"example {args.example}, {profile}")
        result = run_example(args.example, Path(args.build), step_size=args.step,
                             stop_time=args.stop_time, progress=bar, native=args.native,
                             sensing=profile)
        bar.close()
        for path in write_outputs(result, out / profile):
            print(path)
        results[profile], claims[profile] = result, check_claims(result)
        failed += [f"{profile}, law {run.law}: {run.error}" for run in result.runs if run.error]
    lines = [f"# Example {args.example} under sensing", "",
             "Each profile's SensorModel parameters: docs/paper-examples.md#under-sensing. "
             "RMS error over t >= 5 s; total variation of u per second over the run.", "",
             *sensing_table(results, claims)]
    write_atomically(out / "sensing.md", ("\n".join(lines) + "\n").encode("utf-8"))
    print(out / "sensing.md")
    if failed:
        raise CliError("; ".join(failed))


def _overrides(assignments: list[str] | None) -> dict[str, ParameterValue]:
    """``--set component.variable=value`` options as {reference: value text}; the study, sweep
    or map reads each text as its variable's type when it checks it (flexcosim.system.settings)."""
    # deferred: a command imports only the machinery it runs (start-up time)
    from flexcosim.system.settings import parse_assignment

    return dict(parse_assignment(text) for text in assignments or [])


def _archive(args: argparse.Namespace, path: str | None = None) -> Path:
    """The archive of a study, sweep or map (``path``, default the SSP argument): the one
    given, or with --native its native twin."""
    path = args.ssp if path is None else path
    if not args.native:
        return Path(path)
    # deferred: a command imports only the machinery it runs (start-up time)
    from flexcosim.packaging.native import native_archive

    return native_archive(path)


def _cmd_study(args: argparse.Namespace):
    # deferred: a command imports only the machinery it runs (start-up time)
    from flexcosim.figures.plots import study_figures
    from flexcosim.studies.step_size import StudyConfig, run_study, summary_lines, write_results

    config = StudyConfig(ssp=_archive(args), steps=args.steps, algorithms=args.algorithms,
                         extrapolation=args.extrapolation,
                         input_derivatives=args.input_derivatives,
                         controller_steps=args.controller_steps, stop_time=args.stop_time,
                         reference_step=args.reference_step, transient=args.transient,
                         bound=args.bound, error_grid=args.error_grid,
                         parameters=_overrides(args.set), **_roles_and_limits(args))
    return _execute_and_report(args, "study", run_study, config, write_results, study_figures,
                        summary_lines)


def _cmd_stability(args: argparse.Namespace) -> None:
    """Predicted stability limits (flexcosim.studies.stability); --measure adds the
    verdicts of the same steps run through the FMUs, as a study's runs."""
    # deferred: a command imports only the machinery it runs (start-up time)
    from flexcosim.runs.setup import Roles
    from flexcosim.studies import stability as sc

    ssp = _archive(args)
    system = load_system(str(ssp), args.set, args.replace)
    roles = Roles.for_system(system, plant=args.plant, controller=args.controller,
                             reference=args.reference)
    sc.check_replaced_roles(replacement_mapping(args.replace), roles.plant, roles.controller)
    config = sc.StabilityConfig(ssp, args.steps, args.algorithms, args.controller_multiples,
                                args.extrapolation, args.extrapolate_at, args.theta_op,
                                roles.plant, roles.controller)
    sc.check_config(config, system, args.growth_time if args.measure else None, args.max_steps)
    prediction = sc.predict(config, system)
    out = Path(args.out) if args.out else Path("results") / f"stability-{Path(args.ssp).stem}"
    if args.measure:
        # deferred: a command imports only the machinery it runs (start-up time)
        from flexcosim.studies.step_size import StudyConfig, run_study, write_results

        study = StudyConfig(ssp=ssp, steps=args.steps, algorithms=args.algorithms,
                            stop_time=args.stop_time, reference_step=min(args.steps),
                            transient=args.transient, bound=args.bound,
                            parameters=_overrides(args.set), **_roles_and_limits(args))
        kept: dict = {}

        def write(result, folder: Path) -> list[Path]:
            kept["runs"] = result.runs
            return write_results(result, folder)

        _execute_and_report(args, "stability", run_study, study, write, lambda r, o: [],
                            lambda r: [])
        sc.attach_bounded(prediction, kept["runs"])
        sc.attach_growth(prediction, sc.measure_growth(config, args.growth_time,
                                                       replacement_mapping(args.replace)))
    paths = sc.write_tables(prediction, out)
    if not args.no_plots:
        paths += sc.radius_figure(prediction, out)
    for path in paths:
        print(path)
    for line in sc.summary_lines(prediction):
        print(line)


def _roles_and_limits(args: argparse.Namespace) -> dict:
    """The role, limit and --replace options shared by study and sweep, as config fields."""
    # deferred: a command imports only the machinery it runs (start-up time)
    from flexcosim.runs.checks import Limits

    return {"plant": args.plant, "controller": args.controller, "reference": args.reference,
            "limits": Limits(runs=args.max_runs, steps=args.max_steps),
            "replace": replacement_mapping(args.replace)}


def _execute_and_report(args: argparse.Namespace, kind: str, run, config, write, figures,
                        summary):
    """The common tail of study and sweep: execute with a progress bar, write, plot, report.

    SIGINT and SIGTERM stop the workers and exit with 130 or 143; the finished runs stay in
    OUT/runs.jsonl and the same command resumes. The FMUs' messages of each run are in its
    record (runs.jsonl), and on the terminal with --verbose.
    """
    # deferred: a command imports only the machinery it runs (start-up time)
    from flexcosim.runs.batch import Interrupted, interruptible
    from flexcosim.runs.executor import make_executor
    from flexcosim.runs.progress import ProgressBar

    out = Path(args.out) if args.out else Path("results") / f"{kind}-{Path(args.ssp).stem}"
    bar = ProgressBar(kind)

    def show_log(spec, record: dict) -> None:
        if args.verbose and record.get("log"):
            bar.close()
            lines = "".join(f"  {line}\n" for line in record["log"])
            sys.stderr.write(f"run {record['key']} ({spec.algorithm}, h = {spec.step:g} s):\n{lines}")

    try:
        with interruptible(), make_executor(workers=args.workers,
                                            scheduler=args.scheduler) as executor:
            if getattr(executor, "capped_from", None):
                print(f"flexcosim {kind}: --workers {executor.capped_from}: using "
                      f"{executor.workers}, one per core this process may use (more processes "
                      "than cores only take turns)", file=sys.stderr)
            result = run(config, out=out, executor=executor, progress=bar, on_record=show_log)
    except Interrupted as interruption:
        bar.close()
        journal = out / "runs.jsonl"
        finished = journal.read_text(errors="replace").count("\n") if journal.is_file() else 0
        print(f"flexcosim {kind}: interrupted by {interruption}: {finished} finished runs are kept "
              f"in {journal}; the same command resumes", file=sys.stderr)
        raise SystemExit(interruption.exit_status) from None
    bar.close()
    paths = write(result, out)
    if not args.no_plots:
        paths += figures(result, out)
    for path in paths:
        print(path)
    for line in summary(result):
        print(line)
    return result


def _cmd_sweep(args: argparse.Namespace):
    # deferred: a command imports only the machinery it runs (start-up time)
    from flexcosim.figures.plots import sweep_figures
    from flexcosim.studies.sweep import SweepConfig, parse_variation, run_sweep, summary_lines, write_results

    config = SweepConfig(ssp=_archive(args), variations=[parse_variation(v) for v in args.vary],
                         samples=args.samples, seed=args.seed, levels=args.grid,
                         algorithm=args.algorithm, step=args.step, stop_time=args.stop_time,
                         extrapolation=args.extrapolation,
                         controller_step=args.controller_step, transient=args.transient,
                         bound=args.bound, parameters=_overrides(args.set),
                         **_roles_and_limits(args))
    return _execute_and_report(args, "sweep", run_sweep, config, write_results, sweep_figures,
                        summary_lines)


def _cmd_robustness(args: argparse.Namespace):
    # deferred: a command imports only the machinery it runs (start-up time)
    from flexcosim.figures.robustness import robustness_figures
    from flexcosim.studies.robustness import (
        RobustnessConfig,
        VerdictOptions,
        parse_axis,
        parse_scale,
        run_robustness,
        step_axis,
        summary_lines,
        write_results,
    )

    axes = [parse_axis(text) for text in args.axis or []]
    axes += [parse_scale(text) for text in args.scale or []]
    if args.steps:
        axes.append(step_axis(args.steps))
    options = VerdictOptions(bound=args.bound, window=args.window, band=args.band,
                             drift=args.drift)
    config = RobustnessConfig(archives=[_archive(args, p) for p in args.ssp], axes=axes, step=args.step,
                              stop_time=args.stop_time, algorithm=args.algorithm,
                              extrapolation=args.extrapolation,
                              plant=args.plant, controller=args.controller,
                              reference=args.reference, resolution=args.resolution,
                              options=options, parameters=_overrides(args.set),
                              combined=args.combined or 0,
                              combined_axes=args.combined_axes.split(",") if args.combined_axes
                              else None,
                              limits=_roles_and_limits(args)["limits"],
                              replace=replacement_mapping(args.replace))
    args.out = args.out or str(Path("results") / "robustness")
    return _execute_and_report(args, "robustness", run_robustness, config, write_results,
                        robustness_figures, summary_lines)


def _add_robustness_parser(sub) -> None:
    """The ``robustness`` subcommand: maps of the bounded region, one axis at a time."""
    command = sub.add_parser("robustness", help="where each controller variant stays bounded: "
                                                "one axis at a time, boundaries bisected")
    command.add_argument("ssp", nargs="+", help=".ssp archives, one controller variant each")
    command.add_argument("--axis", action="append", metavar="COMPONENT.VARIABLE=LOW:HIGH[:N]",
                         help="a parameter varied alone around the nominal point (repeatable; "
                              "N grid points, default 7, log-spaced when HIGH >= 10 LOW > 0)")
    command.add_argument("--scale", action="append", metavar="NAME=C.V1,C.V2:LOW:HIGH[:N]",
                         help="one factor multiplying the nominal values of several parameters")
    command.add_argument("--steps", type=float, nargs="+", metavar="H",
                         help="the macro step as an axis: these steps, boundary bisected")
    command.add_argument("--resolution", type=float, default=0.02,
                         help="bisect each boundary to this fraction of the axis span "
                              "(of its log span when log-spaced; default 0.02)")
    command.add_argument("--window", type=float,
                         help="final window of the verdict [s] (default: the last quarter)")
    command.add_argument("--bound", type=float, default=1.0,
                         help="diverged: max |e| over the final window above this [rad] "
                              "(default 1), or a non-finite value / FMU error")
    command.add_argument("--band", type=float, default=0.02,
                         help="settling band on |e| [rad] (default 0.02)")
    command.add_argument("--drift", type=float, default=0.05,
                         help="report the adaptive gain drifting when it changes by more than "
                              "this fraction over the final window (default 0.05)")
    command.add_argument("--step", type=float, help="macro step [s]; default: the archive's")
    command.add_argument("--stop-time", type=float, help="default: the DefaultExperiment's stopTime")
    command.add_argument("--algorithm", choices=ALGORITHMS, default=DEFAULT_ALGORITHM,
                         help="coupling scheme of every run (map each scheme in its own --out)")
    command.add_argument("--combined", type=int, metavar="N",
                         help="also vary the axes together: every corner of their ranges and N "
                              "points of a space-filling (Halton) sample; the share bounded per "
                              "archive in combined-shares.csv")
    command.add_argument("--combined-axes", metavar="AXIS,AXIS,...",
                         help="the axes --combined varies together (default: every axis)")
    command.add_argument("--extrapolation", type=int, default=0, choices=EXTRAPOLATION_ORDERS,
                         metavar="K", help=EXTRAPOLATION_HELP)
    _add_role_options(command)
    _add_limit_options(command)
    command.add_argument("--set", action="append", metavar="COMPONENT.VARIABLE=VALUE",
                         help="override a parameter in every run (repeatable)")
    command.add_argument("--native", action="store_true",
                         help="use the native (C) FMUs: each archive's twin of the same name in native/ "
                              "beside it, as `flexcosim build` writes them (same results, faster)")
    command.add_argument("--out", help="output folder (default results/robustness); "
                                       "runs.jsonl there makes a restart resume")
    command.add_argument("--workers", type=int, help="local worker processes (default: one per core)")
    command.add_argument("--scheduler", metavar="ADDRESS",
                         help="run on a Dask cluster (one archive: it travels with the work)")
    command.add_argument("--no-plots", action="store_true", help="write results only")
    command.add_argument("-v", "--verbose", action="store_true",
                         help="show the FMUs' messages of each run on the terminal")
    command.set_defaults(func=_cmd_robustness)


def _add_role_options(command: argparse.ArgumentParser) -> None:
    """--plant, --controller, --reference: which component plays each role."""
    for role in ("plant", "controller", "reference"):
        command.add_argument(f"--{role}", metavar="COMPONENT",
                             help=f"the {role} component (default: the one named {role}, else the "
                                  f"one whose FMU has the {role}'s signals)")
    add_replace_option(command)


def _add_limit_options(command: argparse.ArgumentParser) -> None:
    """--max-runs, --max-steps: the size of a batch refused before anything runs."""
    command.add_argument("--max-runs", type=int, default=MAX_RUNS,
                         help=f"refuse more runs than this (default {MAX_RUNS})")
    command.add_argument("--max-steps", type=float, default=MAX_STEPS,
                         help=f"refuse more macro steps over all runs (default {MAX_STEPS:g})")


def _add_execution_options(command: argparse.ArgumentParser) -> None:
    """Options shared by study and sweep: the run's analysis and where it executes."""
    command.add_argument("--stop-time", type=float, help="default: the DefaultExperiment's stopTime")
    command.add_argument("--transient", type=float,
                         help="transient window excluded from RMS/max and boundedness [s] "
                              "(default: a quarter of the stop time)")
    command.add_argument("--bound", type=float, default=1.0,
                         help="a run is bounded if max |theta - r| after the transient stays "
                              "below this [rad] (default 1)")
    _add_role_options(command)
    _add_limit_options(command)
    command.add_argument("--set", action="append", metavar="COMPONENT.VARIABLE=VALUE",
                         help="override a parameter in every run (repeatable)")
    command.add_argument("--native", action="store_true",
                         help="use the native (C) FMUs: the archive of the same name in native/ beside "
                              "the given one, as `flexcosim build` writes it (same results, faster)")
    command.add_argument("--out", help="output folder; runs.jsonl there makes a restart resume")
    command.add_argument("--workers", type=int, help="local worker processes (default: one per core)")
    command.add_argument("--scheduler", metavar="ADDRESS",
                         help="run on a Dask cluster (tcp://host:8786); the .ssp travels with the work")
    command.add_argument("--no-plots", action="store_true", help="write results only")
    command.add_argument("-v", "--verbose", action="store_true",
                         help="show the FMUs' messages of each run on the terminal (they are always "
                              "in the run's record in runs.jsonl)")


class OneLineParser(argparse.ArgumentParser):
    """argparse with usage errors in one line (the usage stays in --help)."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _add_build_parser(sub: argparse._SubParsersAction) -> None:
    """`flexcosim build`: where the FMUs are written."""
    build = sub.add_parser("build", help="build the FMUs into DIR/fmus/")
    build.add_argument("--out", default="build", help="output folder (default: build)")
    build.set_defaults(func=_cmd_build)


def _add_run_parser(sub: argparse._SubParsersAction) -> None:
    """`flexcosim run`: one co-simulation of an SSP system."""
    run = sub.add_parser("run", help="run one co-simulation of an SSP system")
    run.add_argument("ssp", help=".ssp archive, .ssd file or unpacked SSP folder")
    run.add_argument("--stop-time", type=float, help="default: the DefaultExperiment's stopTime")
    run.add_argument("--step", type=float, help="macro step [s]; default: the OSP annotation")
    run.add_argument("--algorithm", choices=ALGORITHMS, default=DEFAULT_ALGORITHM,
                     help="coupling (default gauss-seidel: no delay through the controller feedthrough)")
    run.add_argument("--output", help="result file, its format by extension: .csv (FMPy's "
                     "format), .mat (MAT v4, Dymola/OpenModelica layout) or .npz; "
                     "default: <name>.csv")
    run.add_argument("--output-interval", type=float, help="recording interval [s] (multiple of the step)")
    run.add_argument("--plot", help="figure of the main signals: a .png (or .pdf, .svg) file")
    run.add_argument("--set", action="append", metavar="COMPONENT.VARIABLE=VALUE",
                     help="override a parameter (repeatable)")
    run.add_argument("--component-step", action="append", metavar="COMPONENT=N",
                     help="multi-rate: COMPONENT steps every N macro steps (repeatable)")
    add_replace_option(run)
    run.add_argument("--core", choices=CORES, default="auto",
                     help="stepping loop: compiled C (built with cc on first use), the Python "
                          "loop, or auto (compiled when a C compiler is there; the default)")
    run.add_argument("--extrapolation", type=int, default=0, choices=EXTRAPOLATION_ORDERS,
                     metavar="K", help=EXTRAPOLATION_HELP)
    run.add_argument("--input-derivatives", action="store_true", help=INPUT_DERIVATIVES_HELP)
    run.add_argument("--real-time", type=float, nargs="?", const=1.0, metavar="FACTOR",
                     help="pace the macro steps to the wall clock, FACTOR times real time "
                          "(default 1); the summary adds the factor achieved, the overruns "
                          "and the jitter of the step starts (docs/cosimulation.md)")
    run.add_argument("--max-steps", type=float, default=MAX_RUN_STEPS,
                     help=f"refuse runs of more base steps than this (default {MAX_RUN_STEPS:g})")
    run.add_argument("--log", metavar="FILE", help="write the FMUs' log messages to FILE")
    run.add_argument("-v", "--verbose", action="store_true",
                     help="show the FMUs' log messages on the terminal")
    _add_adaptive_options(run)
    run.set_defaults(func=_cmd_run)


def _add_adaptive_options(run: argparse.ArgumentParser) -> None:
    """`flexcosim run --adaptive`: error-controlled macro steps (docs/cosimulation.md)."""
    group = run.add_argument_group("adaptive macro step")
    group.add_argument("--adaptive", action="store_true",
                       help="adapt the macro step to an error estimate, with rollback; the step "
                            "log goes to <output>.steps.csv")
    group.add_argument("--rtol", type=float, help="relative tolerance (default 1e-4)")
    group.add_argument("--atol", type=float,
                       help="absolute tolerance, in each exchanged signal's unit (default 1e-4)")
    group.add_argument("--min-step", type=float, help="default: the base step / 1000")
    group.add_argument("--max-step", type=float, help="default: 100 base steps")
    group.add_argument("--initial-step", type=float, help="default: the base step")
    group.add_argument("--error-estimate", choices=("prediction", "doubling", "extrapolation"),
                       default="prediction",
                       help="each input's prediction against the value delivered at the step's "
                            "end (default; no extra doSteps), step doubling, or half the jump "
                            "of the held inputs")
    group.add_argument("--no-rollback", action="store_true",
                       help="never restore FMU states: accept and shrink (what FMUs without "
                            "canGetAndSetFMUstate get)")


def _add_paper_parser(sub: argparse._SubParsersAction) -> None:
    """`flexcosim paper`: the paper's figures and metrics for one example."""
    paper = sub.add_parser("paper", help="the paper's figures and a metrics table for one example")
    paper.add_argument("--example", type=int, required=True, choices=[1, 2])
    paper.add_argument("--out", help="output folder (default: results/example<N>)")
    paper.add_argument("--build", default="build", help="where `flexcosim build` wrote (default: build)")
    paper.add_argument("--step", type=float, help="macro step [s] (default: the archive's, 1 ms)")
    paper.add_argument("--stop-time", type=float, help="default: the archive's, 20 s")
    paper.add_argument("--native", action="store_true",
                       help="use the native (C) FMUs: the archives of BUILD/ssp/native "
                            "(same results, faster)")
    paper.add_argument("--robustness", action="store_true",
                       help="also map laws 1-4 and the robust variants under Gauss-Seidel and "
                            "Jacobi (about 1,500 runs of 20 s, resumable) into "
                            "OUT/robustness/<scheme>, with the boundedness claims")
    add_replace_option(paper)
    paper.add_argument("--sensing", nargs="+", metavar="PROFILE",
                       help="run the example's archives with the sensor under each profile "
                            "(ideal, encoder, encoder+noise, encoder+noise+delay) into "
                            "OUT/<profile>, and OUT/sensing.md comparing them (example 1)")
    paper.set_defaults(func=_cmd_paper)


def _add_study_parser(sub: argparse._SubParsersAction) -> None:
    """`flexcosim study`: the step-size study."""
    study = sub.add_parser("study", help="step-size study: accuracy, stability and control "
                                         "quality against the macro step")
    study.add_argument("ssp", help=".ssp archive (or .ssd file / unpacked SSP folder)")
    study.add_argument("--steps", type=float, nargs="+", required=True, metavar="H",
                       help="macro steps [s]")
    study.add_argument("--algorithms", nargs="+", choices=ALGORITHMS,
                       default=list(ALGORITHMS), help="coupling schemes (default: all)")
    study.add_argument("--controller-steps", type=float, nargs="+", metavar="C",
                       help="controller sample times [s], each an integer multiple of every H "
                            "(default: the controller steps with the macro step)")
    study.add_argument("--extrapolation", type=int, nargs="+", default=[0],
                       choices=EXTRAPOLATION_ORDERS, metavar="K",
                       help=EXTRAPOLATION_HELP + "; several make one more axis of the grid")
    study.add_argument("--input-derivatives", action="store_true",
                       help=INPUT_DERIVATIVES_HELP + "; every series and the reference run")
    study.add_argument("--reference-step", type=float,
                       help="step of the Gauss-Seidel reference run (default: smallest H / 10)")
    study.add_argument("--error-grid", type=float, metavar="DT",
                       help="common grid of the errors [s], signals interpolated onto it "
                            "(default: the least common multiple of the runs' sample spacings)")
    _add_execution_options(study)
    study.set_defaults(func=_cmd_study)


def _add_sweep_parser(sub: argparse._SubParsersAction) -> None:
    """`flexcosim sweep`: a Monte Carlo or grid sweep of parameters."""
    sweep = sub.add_parser("sweep", help="Monte Carlo or grid sweep of parameters: robustness")
    sweep.add_argument("ssp", help=".ssp archive (or .ssd file / unpacked SSP folder)")
    sweep.add_argument("--vary", action="append", required=True,
                       metavar="COMPONENT.VARIABLE=LOW:HIGH|V1,V2,...",
                       help="a varied parameter (repeatable): range (typed after the FMU variable) "
                            "or value set; 'step=...' varies the macro step")
    sampling = sweep.add_mutually_exclusive_group(required=True)
    sampling.add_argument("--samples", type=int, help="Monte Carlo: number of samples")
    sampling.add_argument("--grid", type=int, metavar="K",
                          help="full grid: K levels per range (value sets: all values)")
    sweep.add_argument("--seed", type=int, default=0, help="Monte Carlo seed (default 0)")
    sweep.add_argument("--algorithm", choices=ALGORITHMS, default=DEFAULT_ALGORITHM)
    sweep.add_argument("--step", type=float, help="macro step [s]; default: the archive's")
    sweep.add_argument("--extrapolation", type=int, default=0, choices=EXTRAPOLATION_ORDERS,
                       metavar="K", help=EXTRAPOLATION_HELP)
    sweep.add_argument("--controller-step", type=float,
                       help="controller sample time [s], an integer multiple of the step")
    _add_execution_options(sweep)
    sweep.set_defaults(func=_cmd_sweep)


def _add_stability_parser(sub: argparse._SubParsersAction) -> None:
    """`flexcosim stability`: predicted stability limits of a linear law's loop."""
    command = sub.add_parser("stability", help="predicted largest stable macro step of a linear "
                                              "law (4, 5): spectral radius of the one-step map")
    command.add_argument("ssp", help=".ssp archive (or .ssd file / unpacked SSP folder)")
    command.add_argument("--steps", type=float, nargs="+", required=True, metavar="H",
                         help="macro steps [s]: the radius at each; the limit is bisected "
                              "after the first step found unstable")
    command.add_argument("--algorithms", nargs="+", choices=ALGORITHMS,
                         default=list(ALGORITHMS), help="coupling schemes (default: all)")
    command.add_argument("--controller-multiples", type=int, nargs="+", default=[1], metavar="M",
                         help="multi-rate: the controller steps every M macro steps (default 1)")
    command.add_argument("--extrapolation", type=int, nargs="+", default=[0], metavar="K",
                         help="degree of the polynomial extrapolating the plant's torque from "
                              "the last K+1 exchanged values (default 0: zero-order hold)")
    command.add_argument("--extrapolate-at", type=float, default=0.5, metavar="S",
                         help="where the held torque is evaluated, in steps after the newest "
                              "value (default 0.5: the step's midpoint)")
    command.add_argument("--theta-op", type=float, default=0.0,
                         help="operating point: the hub angle the plant is linearised at "
                              "[rad] (default 0, the centre of the reference)")
    command.add_argument("--measure", action="store_true",
                         help="also run every step and scheme through the FMUs: whether a "
                              "perturbation of theta0 decays (two runs of --growth-time), and "
                              "whether the run stays bounded (a study's runs, stored in --out)")
    command.add_argument("--growth-time", type=float, default=200.0, metavar="T",
                         help="length of the perturbation runs [s] (default 200: the slowest "
                              "modes near the limit change by a few percent in 20 s)")
    _add_execution_options(command)
    command.set_defaults(func=_cmd_stability)


def make_parser(parser_class: type[argparse.ArgumentParser] | None = None,
                only: str | None = None) -> argparse.ArgumentParser:
    """The argument parser of every subcommand (``parser_class``: the Python API's, which
    raises instead of exiting; the subcommands take the class of the parser); ``only``: of
    that subcommand alone."""
    parser = (parser_class or OneLineParser)(
        prog="flexcosim",
        description="Co-simulation of a flexible-link robot with the NESO-ATSMC controller.",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    for name, add in SUBCOMMANDS.items():
        if only is None or name == only:
            add(sub)
    for each in (parser, *sub.choices.values()):
        each._negative_number_matcher = NEGATIVE_NUMBER  # type: ignore[attr-defined]
    return parser


#: what argparse takes for a negative number rather than an option: also ``-1e-3``, ``-.5e2``
#: and ``-inf`` (Python < 3.13 knows only ``-1`` and ``-1.5``), so that ``--atol -1e-3``
#: reaches the option's own check
NEGATIVE_NUMBER = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$|^-(inf|infinity|nan)$",
                             re.IGNORECASE)


SUBCOMMANDS = {"build": _add_build_parser, "run": _add_run_parser, "paper": _add_paper_parser,
               "study": _add_study_parser, "sweep": _add_sweep_parser,
               "robustness": _add_robustness_parser, "stability": _add_stability_parser,
               "export": add_export_parser}


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``flexcosim`` console script. A command line naming a subcommand
    builds that subcommand's parser only (the others' options are not needed to parse it)."""
    argv = sys.argv[1:] if argv is None else list(argv)
    only = argv[0] if argv and argv[0] in SUBCOMMANDS else None
    command = only or "command"
    try:
        args = make_parser(only=only).parse_args(argv)
        command = args.command
        args.func(args)
    except (CliError, OSError, ValueError, RuntimeError, KeyError) as error:
        print(f"flexcosim {command}: error: {error}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"flexcosim {command}: interrupted", file=sys.stderr)
        return 130
    return 0


def console() -> None:
    """The ``flexcosim`` console script: ``main``; after ``flexcosim run`` the process ends
    without the interpreter's teardown of every module (about 30 ms of CPU, a sixth of a short
    run; docs/cosimulation.md, "Start-up"), its output flushed: the result file is closed and
    renamed into place by then, and a run starts no thread, pool or atexit handler."""
    status = main()
    if sys.argv[1:2] == ["run"]:
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (OSError, ValueError):
                pass
        os._exit(status)
    sys.exit(status)


if __name__ == "__main__":
    console()
