"""``python -m flexcosim``: the flexcosim command (docs/commands.md)."""

import sys

from flexcosim.cli.main import main

sys.exit(main())
