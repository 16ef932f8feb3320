"""``flexcosim paper`` and ``flexcosim build``: their arguments and what they print."""

from __future__ import annotations

import argparse
from pathlib import Path

from flexcosim.cli.common import CliError


def cmd_build(args: argparse.Namespace) -> None:
    """The FMUs and archives (flexcosim.api.library.build_fmus), one path a line."""
    # deferred: a command imports only the machinery it runs (start-up time)
    from flexcosim.api.library import build_fmus

    for path in build_fmus(args.out):
        print(path)


def cmd_paper(args: argparse.Namespace) -> None:
    """The paper's example: its runs, figures and metrics (and with --robustness its maps)."""
    # deferred: a command imports only the machinery it runs (start-up time)
    from flexcosim.paper.examples import run_example, write_metrics, write_outputs
    from flexcosim.runs.checks import check_output_folder
    from flexcosim.runs.progress import ProgressBar

    out = Path(args.out) if args.out else Path("results") / f"example{args.example}"
    check_output_folder(out)  # before any law runs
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
                                         stop_time=args.stop_time)
        bar.close()
        for path in [*paths, *write_metrics(result, out, rows)]:
            print(path)
    failed = [run for run in result.runs if run.error]
    if failed:
        raise CliError("; ".join(f"law {run.law}: {run.error}" for run in failed))


def add_build_parser(sub: argparse._SubParsersAction) -> None:
    """`flexcosim build`: where the FMUs are written."""
    build = sub.add_parser("build", help="build the FMUs into DIR/fmus/")
    build.add_argument("--out", default="build", help="output folder (default: build)")
    build.set_defaults(func=cmd_build)


def add_paper_parser(sub: argparse._SubParsersAction) -> None:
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
    paper.set_defaults(func=cmd_paper)
