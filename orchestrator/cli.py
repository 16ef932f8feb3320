"""The ``flexcosim`` command line: argparse subcommands, each a thin call into a module.

Errors are one line on stderr and a non-zero exit status, never a traceback.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


class CliError(Exception):
    """An error to report to the user in one line."""


def _cmd_build(args: argparse.Namespace) -> None:
    from orchestrator.build import build_all

    for path in build_all(Path(args.out)):
        print(path)


def make_parser() -> argparse.ArgumentParser:
    """The argument parser of every subcommand."""
    parser = argparse.ArgumentParser(
        prog="flexcosim",
        description="Co-simulation of a flexible-link robot with the NESO-ATSMC controller.",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    build = sub.add_parser("build", help="build the FMUs into DIR/fmus/")
    build.add_argument("--out", default="build", help="output folder (default: build)")
    build.set_defaults(func=_cmd_build)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``flexcosim`` console script."""
    args = make_parser().parse_args(argv)
    try:
        args.func(args)
    except (CliError, OSError, ValueError, RuntimeError) as error:
        print(f"flexcosim {args.command}: error: {error}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"flexcosim {args.command}: interrupted", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
