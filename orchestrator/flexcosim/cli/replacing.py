"""The ``--replace COMPONENT=PATH.fmu`` option of every command that runs a system: parsed
into the mapping the library takes (flexcosim.system.replacement), with one-line refusals
(docs/cosimulation.md#bring-your-own-controller)."""

from __future__ import annotations

import argparse

from flexcosim.system.model import System

REPLACE_HELP = ("run the FMU PATH in place of the archive's COMPONENT, checked against its "
                "connections (names, causality, variability, units); the parameter values "
                "bound to COMPONENT are kept where PATH has a parameter of that name, the "
                "others dropped and listed (repeatable)")


def add_replace_option(command: argparse.ArgumentParser) -> None:
    """``--replace COMPONENT=PATH.fmu`` (repeatable) on ``command``."""
    command.add_argument("--replace", action="append", metavar="COMPONENT=PATH.fmu",
                         help=REPLACE_HELP)


def replacement_mapping(texts: list[str] | None) -> dict[str, str]:
    """The ``--replace`` options as {component: FMU path}; a component named twice is refused
    (flexcosim.system.replacement.replacement_mapping)."""
    if not texts:  # a run without --replace loads no SSP machinery (start-up time)
        return {}
    # deferred: the SSP package (lxml) only for a --replace
    from flexcosim.system.replacement import replacement_mapping as parsed

    return parsed(texts)


def apply_replacements(system: System, texts: list[str] | None) -> list[str]:
    """Apply the ``--replace`` options to ``system``; returns one note per replacement."""
    mapping = replacement_mapping(texts)
    if not mapping:
        return []
    # deferred: the SSP package (lxml) only for a --replace
    from flexcosim.system.replacement import replace_components

    return [done.note() for done in replace_components(system, mapping)]


def _cmd_export(args: argparse.Namespace) -> None:
    """``flexcosim export``: the archive with its replacements, as a new .ssp."""
    # deferred: the SSP package (lxml) only for an export
    from flexcosim.system.replacement import export_system

    path, done = export_system(args.ssp, args.out, replacement_mapping(args.replace))
    for replacement in done:
        print(replacement.note())
    print(path)


def add_export_parser(sub: argparse._SubParsersAction) -> None:
    """`flexcosim export`: write a system with replaced components as an .ssp archive."""
    export = sub.add_parser("export", help="write an archive's system, its components replaced "
                                           "by other FMUs, as a new .ssp archive")
    export.add_argument("ssp", help=".ssp archive, .ssd file or unpacked SSP folder")
    add_replace_option(export)
    export.add_argument("--out", required=True, metavar="NEW.ssp",
                        help="the archive to write (the new FMUs inside)")
    export.set_defaults(func=_cmd_export)
