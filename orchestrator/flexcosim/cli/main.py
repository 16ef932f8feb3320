"""The ``flexcosim`` command line: argparse subcommands, each a thin layer over the library.

Each command has its room (``flexcosim.cli.<command>_cmd``: its arguments, the call into the
library flexcosim.api, its printing); this module puts the parser together and turns every
error into one line on stderr and a non-zero exit status, never a traceback.
"""

from __future__ import annotations

import argparse
import os
import re
import sys

from flexcosim import __version__
from flexcosim.api.errors import FlexcosimError
from flexcosim.cli.common import CliError
from flexcosim.cli.paper_cmd import add_build_parser, add_paper_parser
from flexcosim.cli.replacing import add_export_parser
from flexcosim.cli.robustness_cmd import add_robustness_parser
from flexcosim.cli.run_cmd import add_run_parser
from flexcosim.cli.stability_cmd import add_stability_parser
from flexcosim.cli.study_cmd import add_study_parser
from flexcosim.cli.sweep_cmd import add_sweep_parser

__all__ = ["SUBCOMMANDS", "CliError", "OneLineParser", "console", "main", "make_parser"]


class OneLineParser(argparse.ArgumentParser):
    """argparse with usage errors in one line (the usage stays in --help)."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def make_parser(parser_class: type[argparse.ArgumentParser] | None = None,
                only: str | None = None) -> argparse.ArgumentParser:
    """The argument parser of every subcommand (``parser_class``: another parser class; the
    subcommands take the class of the parser); ``only``: of that subcommand alone."""
    parser = (parser_class or OneLineParser)(
        prog="flexcosim",
        description="Co-simulation of a flexible-link robot with the NESO-ATSMC controller.",
    )
    parser.add_argument("--version", action="version", version=f"flexcosim {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    for name, add in SUBCOMMANDS.items():
        if only is None or name == only:
            add(sub)
    for each in (parser, *sub.choices.values()):
        each._negative_number_matcher = NEGATIVE_NUMBER  # type: ignore[attr-defined]
    return parser


#: what argparse takes for a negative number rather than an option: also ``-1e-3``, ``-.5e2``
#: and ``-inf`` (Python < 3.13 knows only ``-1`` and ``-1.5``), so that ``--atol -1e-3``
#: reaches the option's own check
NEGATIVE_NUMBER = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$|^-(inf|infinity|nan)$",
                             re.IGNORECASE)


SUBCOMMANDS = {"build": add_build_parser, "run": add_run_parser, "paper": add_paper_parser,
               "study": add_study_parser, "sweep": add_sweep_parser,
               "robustness": add_robustness_parser, "stability": add_stability_parser,
               "export": add_export_parser}


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``flexcosim`` console script. A command line naming a subcommand
    builds that subcommand's parser only (the others' options are not needed to parse it)."""
    argv = sys.argv[1:] if argv is None else list(argv)
    only = argv[0] if argv and argv[0] in SUBCOMMANDS else None
    command = only or "command"
    try:
        args = make_parser(only=only).parse_args(argv)
        command = args.command
        args.func(args)
    except FlexcosimError as error:
        print(error, file=sys.stderr)
        return 1
    except (CliError, OSError, ValueError, RuntimeError, KeyError) as error:
        print(f"flexcosim {command}: error: {error}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"flexcosim {command}: interrupted", file=sys.stderr)
        return 130
    return 0


def console() -> None:
    """The ``flexcosim`` console script: ``main``; after ``flexcosim run`` the process ends
    without the interpreter's teardown of every module (about 30 ms of CPU, a sixth of a short
    run; docs/cosimulation.md, "Start-up"), its output flushed: the result file is closed and
    renamed into place by then, and a run starts no thread, pool or atexit handler."""
    status = main()
    if sys.argv[1:2] == ["run"]:
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (OSError, ValueError):
                pass
        os._exit(status)
    sys.exit(status)


if __name__ == "__main__":
    console()
