"""The option tables of docs/commands.md, rendered from the command line's own parser.

The parser is the one source of every option, default and help text; docs/commands.md holds
its rendering between two markers, and a test checks that the page is current.
``python -m flexcosim.cli.reference --write docs/commands.md`` renews it.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from flexcosim.cli.main import make_parser

BEGIN = "<!-- options: generated from the parser; do not edit by hand -->"
END = "<!-- options: end -->"


def _subcommands(parser: argparse.ArgumentParser) -> dict[str, tuple[str, argparse.ArgumentParser]]:
    """{name: (its one-line help, its parser)} of every subcommand."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            helps = {choice.dest: choice.help for choice in action._choices_actions}
            return {name: (helps.get(name) or "", sub) for name, sub in action.choices.items()}
    return {}


def _usage_of(action: argparse.Action) -> str:
    if not action.option_strings:
        return f"`{action.metavar or action.dest}`"
    flag = max(action.option_strings, key=len)
    if action.nargs == 0:
        return f"`{flag}`"
    value = action.metavar or (("{" + ",".join(map(str, action.choices)) + "}") if action.choices
                               else action.dest.upper())
    many = " ..." if action.nargs in ("+", "*") else ""
    return f"`{flag} {value}{many}`"


def _default_of(action: argparse.Action) -> str:
    if action.nargs == 0 or action.default in (None, argparse.SUPPRESS):
        return ""
    if isinstance(action.default, list):
        return "`" + " ".join(map(str, action.default)) + "`"
    return f"`{action.default:g}`" if isinstance(action.default, float) else f"`{action.default}`"


def _cell(text: str | None) -> str:
    return " ".join((text or "").split()).replace("|", "\\|")


def render(parser: argparse.ArgumentParser) -> str:
    """Markdown: one table per subcommand, one row per option (usage, default, help)."""
    lines = [BEGIN]
    for name, (summary, command) in _subcommands(parser).items():
        lines += ["", f"### flexcosim {name}", "", _cell(summary[:1].upper() + summary[1:]) + ".", "",
                  "| option | default | what it does |", "|---|---|---|"]
        for action in command._actions:
            if isinstance(action, argparse._HelpAction):
                continue
            lines.append(f"| {_usage_of(action)} | {_default_of(action)} | {_cell(action.help)} |")
    lines += ["", END]
    return "\n".join(lines) + "\n"


def replace_block(page: str, block: str) -> str:
    """``page`` with the text between the markers replaced by ``block``."""
    head, found, rest = page.partition(BEGIN)
    if not found:
        raise ValueError(f"no '{BEGIN}' marker in the page")
    _, found, tail = rest.partition(END)
    if not found:
        raise ValueError(f"no '{END}' marker in the page")
    return head + block.rstrip("\n") + tail


def main(argv: list[str] | None = None) -> int:
    """``--write PAGE``: renew the page's block; without it, print the block."""

    args = argv if argv is not None else sys.argv[1:]
    block = render(make_parser())
    if args[:1] == ["--write"] and len(args) == 2:
        page = Path(args[1])
        page.write_text(replace_block(page.read_text(), block))
        print(page)
    else:
        sys.stdout.write(block)
    return 0


if __name__ == "__main__":
    sys.exit(main())
