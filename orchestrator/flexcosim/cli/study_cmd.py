"""``flexcosim study``: its arguments, the library's study (flexcosim.api.batches) and its report."""

from __future__ import annotations

import argparse

from flexcosim.cli.common import (
    EXTRAPOLATION_HELP,
    INPUT_DERIVATIVES_HELP,
    add_execution_options,
    default_out,
    report_batch,
)
from flexcosim.master.choices import ALGORITHMS
from flexcosim.master.extrapolation import EXTRAPOLATION_ORDERS


def cmd_study(args: argparse.Namespace):
    """A step-size study with a progress bar; the paths written and the summary printed."""
    # deferred: a command imports only the machinery it runs (start-up time)
    from flexcosim.api.batches import study_batch
    from flexcosim.api.options import StudyOptions
    from flexcosim.studies.step_size import summary_lines

    options = StudyOptions.from_namespace(args)
    options.out = default_out(args, "study")
    return report_batch(args, "study", study_batch, args.ssp, options, summary_lines)

def add_study_parser(sub: argparse._SubParsersAction) -> None:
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
    add_execution_options(study)
    study.set_defaults(func=cmd_study)
