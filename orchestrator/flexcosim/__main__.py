"""``python -m flexcosim``: the flexcosim command (docs/commands.md)."""

from flexcosim.cli.main import console

console()
