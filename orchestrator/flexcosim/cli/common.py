"""What the commands of the command line share: the one-line error, help texts, the options
of every batch (roles, limits, execution) and the report of a batch (progress, paths, summary).

The batch report installs the SIGINT/SIGTERM handlers (flexcosim.runs.interruption) here, at
the command line's top, never in the library: an interrupted batch keeps its finished runs
in OUT/runs.jsonl and exits with 130 or 143; the same command resumes.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from flexcosim.cli.replacing import add_replace_option
from flexcosim.runs.limits import MAX_RUNS, MAX_STEPS

EXTRAPOLATION_HELP = ("order K of the master's input extrapolation: 0 holds the exchanged "
                      "values (the default), 1 or 2 hold the mean over the step of a polynomial "
                      "of degree K through the last K + 1 (docs/cosimulation.md)")


INPUT_DERIVATIVES_HELP = ("pass the time derivatives of the exchanged values to the inputs of "
                          "FMUs that declare canInterpolateInputs (the native build; FMI 2.0 "
                          "input derivatives, docs/cosimulation.md#input-derivatives)")


class CliError(Exception):
    """An error to report to the user in one line."""



def add_role_options(command: argparse.ArgumentParser) -> None:
    """--plant, --controller, --reference: which component plays each role."""
    for role in ("plant", "controller", "reference"):
        command.add_argument(f"--{role}", metavar="COMPONENT",
                             help=f"the {role} component (default: the one named {role}, else the "
                                  f"one whose FMU has the {role}'s signals)")
    add_replace_option(command)


def add_limit_options(command: argparse.ArgumentParser) -> None:
    """--max-runs, --max-steps: the size of a batch refused before anything runs."""
    command.add_argument("--max-runs", type=int, default=MAX_RUNS,
                         help=f"refuse more runs than this (default {MAX_RUNS})")
    command.add_argument("--max-steps", type=float, default=MAX_STEPS,
                         help=f"refuse more macro steps over all runs (default {MAX_STEPS:g})")


def add_execution_options(command: argparse.ArgumentParser) -> None:
    """Options shared by study and sweep: the run's analysis and where it executes."""
    command.add_argument("--stop-time", type=float, help="default: the DefaultExperiment's stopTime")
    command.add_argument("--transient", type=float,
                         help="transient window excluded from RMS/max and boundedness [s] "
                              "(default: a quarter of the stop time)")
    command.add_argument("--bound", type=float, default=1.0,
                         help="a run is bounded if max |theta - r| after the transient stays "
                              "below this [rad] (default 1)")
    add_role_options(command)
    add_limit_options(command)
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


def default_out(args: argparse.Namespace, kind: str) -> str:
    """OUT of a batch: ``--out``, or results/KIND-<archive name>."""
    return args.out or str(Path("results") / f"{kind}-{Path(args.ssp).stem}")


def report_batch(args: argparse.Namespace, kind: str, make: Callable[..., Any], target: Any,
                 options: Any, summary: Callable[[Any], list[str]]) -> Any:
    """Execute a batch of the library (flexcosim.api.batches) with a progress bar, print the
    paths it wrote and its summary; its result.

    SIGINT and SIGTERM stop the workers and exit with 130 or 143; the finished runs stay in
    OUT/runs.jsonl and the same command resumes. The FMUs' messages of each run are in its
    record (runs.jsonl), and on the terminal with --verbose.
    """
    # deferred: a command imports only the machinery it runs (start-up time)
    from flexcosim.api.batches import Hooks
    from flexcosim.runs.interruption import Interrupted, interruptible
    from flexcosim.runs.progress import ProgressBar

    options.check()
    out = Path(options.out)
    bar = ProgressBar(kind)

    def show_log(spec: Any, record: dict) -> None:
        if args.verbose and record.get("log"):
            bar.close()
            lines = "".join(f"  {line}\n" for line in record["log"])
            sys.stderr.write(f"run {record['key']} ({spec.algorithm}, h = {spec.step:g} s):\n{lines}")

    hooks = Hooks(progress=bar, on_record=show_log, notify=lambda line: print(line, file=sys.stderr),
                  note=print)
    try:
        with interruptible():
            batch = make(target, options, out, hooks)
    except Interrupted as interruption:
        bar.close()
        journal = out / "runs.jsonl"
        finished = journal.read_text(errors="replace").count("\n") if journal.is_file() else 0
        print(f"flexcosim {kind}: interrupted by {interruption}: {finished} finished runs are kept "
              f"in {journal}; the same command resumes", file=sys.stderr)
        raise SystemExit(interruption.exit_status) from None
    bar.close()
    for path in batch.paths:
        print(path)
    for line in summary(batch.result):
        print(line)
    return batch.result
