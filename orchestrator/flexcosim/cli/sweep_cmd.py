"""``flexcosim sweep``: its arguments, the library's sweep (flexcosim.api.batches) and its report."""

from __future__ import annotations

import argparse

from flexcosim.cli.common import EXTRAPOLATION_HELP, add_execution_options, default_out, report_batch
from flexcosim.master.choices import ALGORITHMS, DEFAULT_ALGORITHM
from flexcosim.master.extrapolation import EXTRAPOLATION_ORDERS


def cmd_sweep(args: argparse.Namespace):
    """A parameter sweep with a progress bar; the paths written and the summary printed."""
    # deferred: a command imports only the machinery it runs (start-up time)
    from flexcosim.api.batches import sweep_batch
    from flexcosim.api.options import SweepOptions
    from flexcosim.studies.sweep import summary_lines

    options = SweepOptions.from_namespace(args)
    options.out = default_out(args, "sweep")
    return report_batch(args, "sweep", sweep_batch, args.ssp, options, summary_lines)

def add_sweep_parser(sub: argparse._SubParsersAction) -> None:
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
    add_execution_options(sweep)
    sweep.set_defaults(func=cmd_sweep)
