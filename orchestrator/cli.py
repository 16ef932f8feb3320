"""The ``flexcosim`` command line: argparse subcommands, each a thin call into a module.

Errors are one line on stderr and a non-zero exit status, never a traceback.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import sys
from pathlib import Path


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


def _parse_value(value: str) -> float | int | bool | str:
    for convert in (int, float):
        try:
            return convert(value)
        except ValueError:
            pass
    if value.lower() in ("true", "false"):
        return value.lower() == "true"
    return value


def load_system(path: str, assignments: list[str] | None = None):
    """Read an .ssp/.ssd (or unpacked folder) and apply ``component.variable=value`` overrides."""
    from orchestrator.ssp import read_system

    if not Path(path).exists():
        raise CliError(f"{path}: no such file or folder")
    system = read_system(path)
    for text in assignments or []:
        reference, value = _parse_assignment(text)
        system.set_parameter(reference, _parse_value(value))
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
