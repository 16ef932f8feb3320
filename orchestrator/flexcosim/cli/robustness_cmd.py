"""``flexcosim robustness``: its arguments, the library's maps (flexcosim.api.batches) and their report."""

from __future__ import annotations

import argparse
from pathlib import Path

from flexcosim.cli.common import EXTRAPOLATION_HELP, add_limit_options, add_role_options, report_batch
from flexcosim.master.choices import ALGORITHMS, DEFAULT_ALGORITHM
from flexcosim.master.extrapolation import EXTRAPOLATION_ORDERS


def cmd_robustness(args: argparse.Namespace):
    """Maps of the bounded region with a progress bar; the paths written and the summary."""
    # deferred: a command imports only the machinery it runs (start-up time)
    from flexcosim.api.batches import robustness_batch
    from flexcosim.api.options import RobustnessOptions
    from flexcosim.studies.robustness import summary_lines

    options = RobustnessOptions.from_namespace(args)
    options.out = args.out or str(Path("results") / "robustness")
    return report_batch(args, "robustness", robustness_batch, args.ssp, options, summary_lines)

def add_robustness_parser(sub) -> None:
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
    add_role_options(command)
    add_limit_options(command)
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
    command.set_defaults(func=cmd_robustness)
