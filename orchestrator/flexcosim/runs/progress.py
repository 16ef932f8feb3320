"""A progress bar on standard error for runs that last more than a moment.

It stays silent for the first ``delay`` seconds (short runs print nothing) and when standard
error is not a terminal, except for a final line, so logs of CI runs stay readable.
"""

from __future__ import annotations

import sys
import time


class ProgressBar:
    """Call with a fraction in [0, 1]; ``close()`` ends the line."""

    def __init__(self, label: str, delay: float = 1.0, width: int = 30, stream=None) -> None:
        self.label = label
        self.delay = delay
        self.width = width
        self.stream = stream or sys.stderr
        self.start = time.perf_counter()
        self.shown = False
        self.interactive = hasattr(self.stream, "isatty") and self.stream.isatty()

    def __call__(self, fraction: float) -> None:
        elapsed = time.perf_counter() - self.start
        if elapsed < self.delay or not self.interactive:
            return
        filled = int(self.width * fraction)
        eta = elapsed / fraction - elapsed if fraction > 0 else 0.0
        self.stream.write(f"\r{self.label} [{'#' * filled}{'.' * (self.width - filled)}] "
                          f"{100 * fraction:5.1f} %  {elapsed:6.1f} s, {eta:5.1f} s left")
        self.stream.flush()
        self.shown = True

    def close(self) -> None:
        if self.shown:
            self.stream.write("\n")
            self.stream.flush()
