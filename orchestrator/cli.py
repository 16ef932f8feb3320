"""The ``flexcosim`` command line: argparse subcommands, each a thin call into a module.

Errors are one line on stderr and a non-zero exit status, never a traceback.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import sys
from pathlib import Path

from orchestrator.system import parse_value


class CliError(Exception):
    """An error to report to the user in one line."""


def _cmd_build(args: argparse.Namespace) -> None:
    from orchestrator.build import build_all

    for path in build_all(Path(args.out)):
        print(path)


def _parse_assignment(text: str) -> tuple[str, str]:
    reference, sep, value = text.partition("=")
    if not sep or "." not in reference:
        raise CliError(f"--set {text}: expected component.variable=value")
    return reference.strip(), value.strip()


def load_system(path: str, assignments: list[str] | None = None):
    """Read an .ssp/.ssd (or unpacked folder) and apply ``component.variable=value`` overrides."""
    from orchestrator.ssp import read_system

    if not Path(path).exists():
        raise CliError(f"{path}: no such file or folder")
    system = read_system(path)
    for text in assignments or []:
        reference, value = _parse_assignment(text)
        system.set_parameter(reference, parse_value(value))
    return system


def _cmd_run(args: argparse.Namespace) -> None:
    from orchestrator.master import Master
    from orchestrator.progress import ProgressBar
    from orchestrator.recorder import write_csv

    system = load_system(args.ssp, args.set)
    for text in args.component_step or []:
        name, _, multiple = text.partition("=")
        if name not in system.components or not multiple.isdigit() or int(multiple) < 1:
            raise CliError(f"--component-step {text}: expected COMPONENT=N with N a positive integer")
        system.components[name].step_multiple = int(multiple)
    master = Master(system, step_size=args.step, algorithm=args.algorithm,
                    output_interval=args.output_interval)
    bar = ProgressBar(f"{Path(args.ssp).name}")  # keeps the real standard error
    # flexcosim's FMUs also print their error messages to the process's standard error, for
    # hosts that do not log (fmus/common/fmu_glue.py); here the message already reaches the
    # one-line error below through the FMU's log, so it is held back to keep that one line.
    fmu_stderr = io.StringIO()
    with contextlib.redirect_stderr(fmu_stderr):
        result = master.run(stop_time=args.stop_time, progress=bar)
    bar.close()
    if result.error is None and fmu_stderr.getvalue():
        sys.stderr.write(fmu_stderr.getvalue())
    output = Path(args.output) if args.output else Path(Path(args.ssp).stem + ".csv")
    write_csv(result.data, output)
    print(f"{output}: {len(result.data)} rows, {result.n_steps} steps of {result.step_size:g} s "
          f"({result.algorithm}) in {result.wall_time:.2f} s")
    if args.plot:
        from orchestrator.plotting import plot_run

        print(plot_run(result.data, args.plot, title=f"{Path(args.ssp).name} ({result.algorithm}, "
                                                      f"h = {result.step_size:g} s)"))
    if result.error is not None:
        raise CliError(f"{result.error} (the {len(result.data)} rows recorded up to then are in "
                       f"{output})")


def _cmd_paper(args: argparse.Namespace) -> None:
    from orchestrator.paper import run_example, write_outputs
    from orchestrator.progress import ProgressBar

    out = Path(args.out) if args.out else Path("results") / f"example{args.example}"
    bar = ProgressBar(f"example {args.example}")
    result = run_example(args.example, Path(args.build), step_size=args.step,
                         stop_time=args.stop_time, progress=bar)
    bar.close()
    for path in write_outputs(result, out):
        print(path)
    failed = [run for run in result.runs if run.error]
    if failed:
        raise CliError("; ".join(f"law {run.law}: {run.error}" for run in failed))


def _overrides(assignments: list[str] | None) -> dict[str, float | int | bool | str]:
    """``--set component.variable=value`` options as a dict."""
    pairs = [_parse_assignment(text) for text in assignments or []]
    return {reference: parse_value(value) for reference, value in pairs}


def _cmd_study(args: argparse.Namespace) -> None:
    from orchestrator.plotting import study_figures
    from orchestrator.study import StudyConfig, run_study, summary_lines, write_results

    config = StudyConfig(ssp=Path(args.ssp), steps=args.steps, algorithms=args.algorithms,
                         controller_steps=args.controller_steps, controller=args.controller,
                         stop_time=args.stop_time, reference_step=args.reference_step,
                         transient=args.transient, bound=args.bound, error_grid=args.error_grid,
                         parameters=_overrides(args.set))
    _execute_and_report(args, "study", run_study, config, write_results, study_figures,
                        summary_lines)


def _execute_and_report(args: argparse.Namespace, kind: str, run, config, write, figures,
                        summary) -> None:
    """The common tail of study and sweep: execute with a progress bar, write, plot, report."""
    from orchestrator.executor import make_executor
    from orchestrator.progress import ProgressBar

    out = Path(args.out) if args.out else Path("results") / f"{kind}-{Path(args.ssp).stem}"
    bar = ProgressBar(kind)
    with make_executor(workers=args.workers, scheduler=args.scheduler) as executor:
        result = run(config, out=out, executor=executor, progress=bar)
    bar.close()
    paths = write(result, out)
    if not args.no_plots:
        paths += figures(result, out)
    for path in paths:
        print(path)
    for line in summary(result):
        print(line)


def _cmd_sweep(args: argparse.Namespace) -> None:
    from orchestrator.plotting import sweep_figures
    from orchestrator.sweep import SweepConfig, parse_variation, run_sweep, summary_lines, write_results

    config = SweepConfig(ssp=Path(args.ssp), variations=[parse_variation(v) for v in args.vary],
                         samples=args.samples, seed=args.seed, levels=args.grid,
                         algorithm=args.algorithm, step=args.step, stop_time=args.stop_time,
                         controller=args.controller, controller_step=args.controller_step,
                         transient=args.transient, bound=args.bound,
                         parameters=_overrides(args.set))
    _execute_and_report(args, "sweep", run_sweep, config, write_results, sweep_figures,
                        summary_lines)


def _cmd_robustness(args: argparse.Namespace) -> None:
    from orchestrator.robustness import (
        RobustnessConfig,
        VerdictOptions,
        parse_axis,
        parse_scale,
        run_robustness,
        step_axis,
        summary_lines,
        write_results,
    )
    from orchestrator.robustness_plot import robustness_figures

    axes = [parse_axis(text) for text in args.axis or []]
    axes += [parse_scale(text) for text in args.scale or []]
    if args.steps:
        axes.append(step_axis(args.steps))
    options = VerdictOptions(bound=args.bound, window=args.window, band=args.band,
                             drift=args.drift)
    config = RobustnessConfig(archives=[Path(p) for p in args.ssp], axes=axes, step=args.step,
                              stop_time=args.stop_time, algorithm=args.algorithm,
                              controller=args.controller, resolution=args.resolution,
                              options=options, parameters=_overrides(args.set))
    args.out = args.out or str(Path("results") / "robustness")
    _execute_and_report(args, "robustness", run_robustness, config, write_results,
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
    command.add_argument("--algorithm", choices=["jacobi", "gauss-seidel"], default="gauss-seidel")
    command.add_argument("--controller", default="controller",
                         help="the controller component (default: controller)")
    command.add_argument("--set", action="append", metavar="COMPONENT.VARIABLE=VALUE",
                         help="override a parameter in every run (repeatable)")
    command.add_argument("--out", help="output folder (default results/robustness); "
                                       "runs.jsonl there makes a restart resume")
    command.add_argument("--workers", type=int, help="local worker processes (default: one per core)")
    command.add_argument("--scheduler", metavar="ADDRESS",
                         help="run on a Dask cluster (one archive: it travels with the work)")
    command.add_argument("--no-plots", action="store_true", help="write results only")
    command.set_defaults(func=_cmd_robustness)


def _add_execution_options(command: argparse.ArgumentParser) -> None:
    """Options shared by study and sweep: the run's analysis and where it executes."""
    command.add_argument("--stop-time", type=float, help="default: the DefaultExperiment's stopTime")
    command.add_argument("--transient", type=float,
                         help="transient window excluded from RMS/max and boundedness [s] "
                              "(default: a quarter of the stop time)")
    command.add_argument("--bound", type=float, default=1.0,
                         help="a run is bounded if max |theta - r| after the transient stays "
                              "below this [rad] (default 1)")
    command.add_argument("--controller", default="controller",
                         help="the controller component (default: controller)")
    command.add_argument("--set", action="append", metavar="COMPONENT.VARIABLE=VALUE",
                         help="override a parameter in every run (repeatable)")
    command.add_argument("--out", help="output folder; runs.jsonl there makes a restart resume")
    command.add_argument("--workers", type=int, help="local worker processes (default: one per core)")
    command.add_argument("--scheduler", metavar="ADDRESS",
                         help="run on a Dask cluster (tcp://host:8786); the .ssp travels with the work")
    command.add_argument("--no-plots", action="store_true", help="write results only")


class OneLineParser(argparse.ArgumentParser):
    """argparse with usage errors in one line (the usage stays in --help)."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def make_parser() -> argparse.ArgumentParser:
    """The argument parser of every subcommand."""
    parser = OneLineParser(
        prog="flexcosim",
        description="Co-simulation of a flexible-link robot with the NESO-ATSMC controller.",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    build = sub.add_parser("build", help="build the FMUs into DIR/fmus/")
    build.add_argument("--out", default="build", help="output folder (default: build)")
    build.set_defaults(func=_cmd_build)

    run = sub.add_parser("run", help="run one co-simulation of an SSP system")
    run.add_argument("ssp", help=".ssp archive, .ssd file or unpacked SSP folder")
    run.add_argument("--stop-time", type=float, help="default: the DefaultExperiment's stopTime")
    run.add_argument("--step", type=float, help="macro step [s]; default: the OSP annotation")
    run.add_argument("--algorithm", choices=["jacobi", "gauss-seidel"], default="gauss-seidel",
                     help="coupling (default gauss-seidel: no delay through the controller feedthrough)")
    run.add_argument("--output", help="CSV file (FMPy format); default: <name>.csv")
    run.add_argument("--output-interval", type=float, help="recording interval [s] (multiple of the step)")
    run.add_argument("--plot", help="PNG file with the main signals")
    run.add_argument("--set", action="append", metavar="COMPONENT.VARIABLE=VALUE",
                     help="override a parameter (repeatable)")
    run.add_argument("--component-step", action="append", metavar="COMPONENT=N",
                     help="multi-rate: COMPONENT steps every N macro steps (repeatable)")
    run.set_defaults(func=_cmd_run)

    paper = sub.add_parser("paper", help="the paper's figures and a metrics table for one example")
    paper.add_argument("--example", type=int, required=True, choices=[1, 2])
    paper.add_argument("--out", help="output folder (default: results/example<N>)")
    paper.add_argument("--build", default="build", help="where `flexcosim build` wrote (default: build)")
    paper.add_argument("--step", type=float, help="macro step [s] (default: the archive's, 1 ms)")
    paper.add_argument("--stop-time", type=float, help="default: the archive's, 20 s")
    paper.set_defaults(func=_cmd_paper)

    study = sub.add_parser("study", help="step-size study: accuracy, stability and control "
                                         "quality against the macro step")
    study.add_argument("ssp", help=".ssp archive (or .ssd file / unpacked SSP folder)")
    study.add_argument("--steps", type=float, nargs="+", required=True, metavar="H",
                       help="macro steps [s]")
    study.add_argument("--algorithms", nargs="+", choices=["jacobi", "gauss-seidel"],
                       default=["jacobi", "gauss-seidel"], help="coupling schemes (default: both)")
    study.add_argument("--controller-steps", type=float, nargs="+", metavar="C",
                       help="controller sample times [s], each an integer multiple of every H "
                            "(default: the controller steps with the macro step)")
    study.add_argument("--reference-step", type=float,
                       help="step of the Gauss-Seidel reference run (default: smallest H / 10)")
    study.add_argument("--error-grid", type=float, metavar="DT",
                       help="common grid of the errors [s], signals interpolated onto it "
                            "(default: the least common multiple of the runs' sample spacings)")
    _add_execution_options(study)
    study.set_defaults(func=_cmd_study)

    sweep = sub.add_parser("sweep", help="Monte Carlo or grid sweep of parameters: robustness")
    sweep.add_argument("ssp", help=".ssp archive (or .ssd file / unpacked SSP folder)")
    sweep.add_argument("--vary", action="append", required=True,
                       metavar="COMPONENT.VARIABLE=LOW:HIGH|V1,V2,...",
                       help="a varied parameter (repeatable): uniform range or value set")
    sampling = sweep.add_mutually_exclusive_group(required=True)
    sampling.add_argument("--samples", type=int, help="Monte Carlo: number of samples")
    sampling.add_argument("--grid", type=int, metavar="K",
                          help="full grid: K levels per range (value sets: all values)")
    sweep.add_argument("--seed", type=int, default=0, help="Monte Carlo seed (default 0)")
    sweep.add_argument("--algorithm", choices=["jacobi", "gauss-seidel"], default="gauss-seidel")
    sweep.add_argument("--step", type=float, help="macro step [s]; default: the archive's")
    sweep.add_argument("--controller-step", type=float,
                       help="controller sample time [s], an integer multiple of the step")
    _add_execution_options(sweep)
    sweep.set_defaults(func=_cmd_sweep)
    _add_robustness_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``flexcosim`` console script."""
    args = make_parser().parse_args(argv)
    try:
        args.func(args)
    except (CliError, OSError, ValueError, RuntimeError, KeyError) as error:
        print(f"flexcosim {args.command}: error: {error}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"flexcosim {args.command}: interrupted", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
