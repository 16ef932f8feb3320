"""The ``--replace COMPONENT=PATH.fmu`` option of every command that runs a system: parsed
into the mapping the library takes (flexcosim.system.replacement), with one-line refusals
(docs/cosimulation.md#bring-your-own-controller)."""

from __future__ import annotations

import argparse

from flexcosim.system.model import System, SystemDefinitionError

REPLACE_HELP = ("run the FMU PATH in place of the archive's COMPONENT, checked against its "
                "connections (names, causality, variability, units); the parameter values "
                "bound to COMPONENT are kept where PATH has a parameter of that name, the "
                "others dropped and listed (repeatable)")


def add_replace_option(command: argparse.ArgumentParser) -> None:
    """``--replace COMPONENT=PATH.fmu`` (repeatable) on ``command``."""
    command.add_argument("--replace", action="append", metavar="COMPONENT=PATH.fmu",
                         help=REPLACE_HELP)


def replacement_mapping(texts: list[str] | None) -> dict[str, str]:
    """The ``--replace`` options as {component: FMU path}; a component named twice is refused."""
    # deferred: the SSP package (lxml) only for a --replace
    from flexcosim.system.replacement import parse_replacement

    mapping: dict[str, str] = {}
    for text in texts or []:
        name, path = parse_replacement(text)
        if name in mapping:
            raise SystemDefinitionError(f"--replace {text}: '{name}' is already replaced by "
                                        f"{mapping[name]}; give each component once")
        mapping[name] = path
    return mapping


def apply_replacements(system: System, texts: list[str] | None) -> list[str]:
    """Apply the ``--replace`` options to ``system``; returns one note per replacement."""
    mapping = replacement_mapping(texts)
    if not mapping:
        return []
    # deferred: the SSP package (lxml) only for a --replace
    from flexcosim.system.replacement import replace_components

    return [done.note() for done in replace_components(system, mapping)]
