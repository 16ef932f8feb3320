"""How a caller stops a run from outside: a ``threading.Event``, a callback, or the command
line's signal flag, all read by the master between steps (never inside an FMI call).

The library installs no signal handler: a GUI, a web server or a thread pool sets an event
(``stop=threading.Event()``) or passes a function returning True when the run should end;
the command line installs its SIGINT/SIGTERM handlers at its top and passes their flag
(flexcosim.master.stepping.StopRequest). The run then ends at the next step with the rows
recorded so far (docs/python-api.md#stopping-a-run).
"""

from __future__ import annotations

import threading
from collections.abc import Callable

from flexcosim.api.checked_types import OptionTypeError
from flexcosim.master.stepping import StopRequest

#: What ``stop=`` takes: an event, a callback, the command line's flag, or None.
Stop = threading.Event | Callable[[], bool] | StopRequest | None

#: The "signal" a stop by event or callback reports (no signal: the caller asked).
STOPPED_BY_CALLER = 0


class _CallerStop(StopRequest):
    """A StopRequest whose flag is the caller's event or callback, read at each step."""

    def __init__(self, asked: Callable[[], bool]) -> None:  # no flag of its own to set
        self._asked = asked

    @property  # type: ignore[override]
    def signal(self) -> int | None:
        return STOPPED_BY_CALLER if self._asked() else None


def stop_request(stop: Stop) -> StopRequest | None:
    """The master's stop request for ``stop`` (None: the run is never stopped from outside)."""
    if stop is None or isinstance(stop, StopRequest):
        return stop
    if isinstance(stop, threading.Event):
        return _CallerStop(stop.is_set)
    if callable(stop):
        return _CallerStop(lambda: bool(stop()))
    raise OptionTypeError(f"stop={stop!r}: expected a threading.Event, a callable or None")
