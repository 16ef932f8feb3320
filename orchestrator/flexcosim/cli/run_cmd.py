"""``flexcosim run``: its arguments, the library call (flexcosim.api.running) and the printing.

The command line's own part of a run: the default output ``<name>.csv``, SIGINT and SIGTERM
handlers installed here (they end the run at the next step, never inside an FMI call; the
rows recorded so far are written, and the exit status is 130 or 143), the FMUs' own error
prints kept off the terminal (in ``--log FILE``, or on the terminal with ``--verbose``), the
summary line and the one-line error. See docs/cosimulation.md#the-run-command.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import signal
import sys
from collections.abc import Callable, Iterator
from pathlib import Path

from flexcosim.cli.common import EXTRAPOLATION_HELP, INPUT_DERIVATIVES_HELP, CliError
from flexcosim.cli.replacing import add_replace_option
from flexcosim.master.choices import ALGORITHMS, CORES, DEFAULT_ALGORITHM
from flexcosim.master.extrapolation import EXTRAPOLATION_ORDERS
from flexcosim.master.stepping import StopRequest
from flexcosim.runs.limits import MAX_RUN_STEPS


@contextlib.contextmanager
def stop_on_signals() -> Iterator[tuple[StopRequest, Callable[[], None]]]:
    """SIGINT and SIGTERM set a stop request instead of raising inside an FMI call, from when
    the second item is called (as the run starts: a Ctrl-C during the imports and checks before
    is the console's one line and 130, with nothing written) to the end of the block."""
    request = StopRequest()
    previous: dict[int, object] = {}

    def install() -> None:
        for number in (signal.SIGINT, signal.SIGTERM):
            previous[number] = signal.signal(number, request)

    try:
        yield request, install
    finally:
        for number, handler in previous.items():
            signal.signal(number, handler)  # type: ignore[arg-type]


def cmd_run(args: argparse.Namespace) -> None:
    """Run with the library, print the summary (and the figures), exit as a shell expects."""
    # deferred: a command imports only the machinery it runs (start-up time)
    from flexcosim.api.options import RunOptions
    from flexcosim.api.running import execute, fmu_messages
    from flexcosim.runs.progress import ProgressBar

    options = RunOptions.from_namespace(args)
    output = Path(args.output) if args.output else Path(Path(args.ssp).stem + ".csv")
    options.output = output
    bar = ProgressBar(f"{Path(args.ssp).name}")  # keeps the real standard error
    fmu_stderr = io.StringIO()  # the FMUs print their errors to stderr too, for hosts without a log
    with stop_on_signals() as (stop, install):
        try:
            with contextlib.redirect_stderr(fmu_stderr):
                result = execute(args.ssp, options, progress=bar, stop=stop,
                                 captured=fmu_stderr.getvalue, notify=print, started=install)
        finally:
            bar.close()
    text = fmu_messages(result.master, fmu_stderr.getvalue())
    if args.verbose and text:
        sys.stderr.write(text)
    print(f"{output}: {result.summary}")
    if result.pacing is not None and result.pacing.warning():
        print(f"flexcosim run: warning: {result.pacing.warning()}", file=sys.stderr)
    for path in result.figures:
        print(path)
    recorded = f"the {result.master.n_rows} rows recorded up to then are in {output}"
    if result.master.interrupted is not None:
        print(f"flexcosim run: {result.interrupted} ({recorded})", file=sys.stderr)
        raise SystemExit(128 + result.master.interrupted.signal)
    if result.error is not None:
        raise CliError(f"{result.error} ({recorded})")
    if result.log_error:
        raise CliError(result.log_error)


def add_run_parser(sub: argparse._SubParsersAction) -> None:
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
    run.set_defaults(func=cmd_run)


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
