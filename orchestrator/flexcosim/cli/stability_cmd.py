"""``flexcosim stability``: its arguments, the library's prediction (flexcosim.api.batches) and its report."""

from __future__ import annotations

import argparse

from flexcosim.cli.common import add_execution_options, default_out, report_batch
from flexcosim.master.choices import ALGORITHMS


def cmd_stability(args: argparse.Namespace) -> None:
    """Predicted stability limits; with --measure the verdicts of the same steps run through
    the FMUs (a study's runs); the paths written and the summary printed."""
    # deferred: a command imports only the machinery it runs (start-up time)
    from flexcosim.api.batches import stability_batch
    from flexcosim.api.options import StabilityOptions
    from flexcosim.studies.stability import summary_lines

    options = StabilityOptions.from_namespace(args)
    options.out = default_out(args, "stability")
    report_batch(args, "stability", stability_batch, args.ssp, options, summary_lines)

def add_stability_parser(sub: argparse._SubParsersAction) -> None:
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
    add_execution_options(command)
    command.set_defaults(func=cmd_stability)
