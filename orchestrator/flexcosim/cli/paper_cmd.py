"""``flexcosim paper`` and ``flexcosim build``: their arguments and what they print."""

from __future__ import annotations

import argparse
from pathlib import Path

from flexcosim.cli.common import CliError
from flexcosim.cli.replacing import add_replace_option, replacement_mapping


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

    if args.rig and not args.sensing:
        raise CliError("--rig: only with --sensing (the rig's archives are compared under the "
                       "sensing profiles)")
    default = "rig" if args.rig else f"example{args.example}"
    out = Path(args.out) if args.out else Path("results") / default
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
    try:
        sensed_archive(Path(args.build), args.example, "atsmc", args.rig)
    except ValueError as error:
        raise CliError(str(error)) from None
    title = "The laboratory rig" if args.rig else f"Example {args.example}"
    results, claims, failed = {}, {}, []
    for profile in args.sensing:
        bar = ProgressBar(f"example {args.example}, {profile}")
        result = run_example(args.example, Path(args.build), step_size=args.step,
                             stop_time=args.stop_time, progress=bar, native=args.native,
                             sensing=profile, rig=args.rig)
        bar.close()
        for path in write_outputs(result, out / profile):
            print(path)
        results[profile], claims[profile] = result, check_claims(result)
        failed += [f"{profile}, law {run.law}: {run.error}" for run in result.runs if run.error]
    lines = [f"# {title} under sensing", "",
             "Each profile's SensorModel parameters: docs/paper-examples.md#under-sensing. "
             "RMS error over t >= 5 s; total variation of u per second over the run.", "",
             *sensing_table(results, claims)]
    write_atomically(out / "sensing.md", ("\n".join(lines) + "\n").encode("utf-8"))
    print(out / "sensing.md")
    if failed:
        raise CliError("; ".join(failed))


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
    add_replace_option(paper)
    paper.add_argument("--sensing", nargs="+", metavar="PROFILE",
                       help="run the example's archives with the sensor under each profile "
                            "(ideal, encoder, encoder+noise, encoder+noise+delay) into "
                            "OUT/<profile>, and OUT/sensing.md comparing them (example 1)")
    paper.add_argument("--rig", action="store_true",
                       help="with --sensing and --example 1: the laboratory rig's archives "
                            "(rig-<law>.ssp) instead of Example 1's (default OUT: results/rig)")
    paper.set_defaults(func=cmd_paper)
