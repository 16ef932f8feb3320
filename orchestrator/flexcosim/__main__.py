"""``python -m flexcosim``: the flexcosim command (docs/commands.md)."""

from flexcosim.cli.console import console

console()
