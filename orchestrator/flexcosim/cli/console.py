"""The ``flexcosim`` console script and ``python -m flexcosim``: Ctrl-C from the very start.

This module imports nothing of flexcosim at its top, so that an interrupt while the command's
machinery is still being imported (the first tenth of a second or so) ends, like one later,
with one line and exit status 130 instead of a traceback (docs/commands.md).
"""

from __future__ import annotations

import sys

INTERRUPTED = 130  # 128 + SIGINT, what a shell reports for a process ended by Ctrl-C


def console() -> None:
    """Run :func:`flexcosim.cli.main.console`; a KeyboardInterrupt before it catches its own
    is one line and status 130."""
    try:
        # deferred: the import itself is what an early Ctrl-C interrupts
        from flexcosim.cli.main import console as run_console

        run_console()
    except KeyboardInterrupt:
        try:
            sys.stderr.write("flexcosim: interrupted\n")
            sys.stderr.flush()
        except (OSError, ValueError):
            pass
        raise SystemExit(INTERRUPTED) from None
