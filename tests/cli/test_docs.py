"""The documentation says what the code does: the option tables of docs/commands.md are the
parser's own rendering, and the defaults the pages state are the code's."""

from __future__ import annotations

import inspect
from pathlib import Path

from flexcosim.cli import reference as cli_reference
from flexcosim.cli.main import make_parser
from flexcosim.master.choices import DEFAULT_ALGORITHM
from flexcosim.master.execution import Master

DOCS = Path(__file__).resolve().parents[2] / "docs"


def test_the_option_tables_of_docs_commands_are_current() -> None:
    """Renew with: python -m flexcosim.cli.reference --write docs/commands.md"""
    page = (DOCS / "commands.md").read_text()
    block = cli_reference.render(make_parser())
    assert cli_reference.replace_block(page, block) == page


def test_the_default_scheme_is_the_one_the_docs_name() -> None:
    """docs/cosimulation.md: 'Gauss-Seidel (the default)', for the Master and every command."""
    assert "### Gauss-Seidel (the default)" in (DOCS / "cosimulation.md").read_text()
    assert DEFAULT_ALGORITHM == "gauss-seidel"
    assert inspect.signature(Master).parameters["algorithm"].default == DEFAULT_ALGORITHM
    commands = cli_reference._subcommands(make_parser())
    for name, (_, command) in commands.items():
        action = command._option_string_actions.get("--algorithm")
        if action is not None:
            assert action.default == DEFAULT_ALGORITHM, name


def test_every_page_the_docs_index_lists_exists() -> None:
    index = (DOCS / "README.md").read_text()
    for page in DOCS.glob("*.md"):
        if page.name != "README.md":
            assert f"({page.name})" in index, f"docs/README.md does not list {page.name}"
