"""SIGINT and SIGTERM in a batch (study, sweep, map): a flag, checked where it is safe.

The signal handler only records the signal (as ``flexcosim run`` does with its StopRequest);
it never raises. Raising from a handler can land inside ``concurrent.futures.wait`` while it
holds a futures lock, and the process then never exits. The loops that wait for runs poll
:func:`check` between short waits; it raises :class:`Interrupted` in the main thread at a
point where no lock is held, the caller cancels the pending runs and stops the workers, and
what is recorded stays in the store. A second signal while the first one is being handled
ends the process at once with the same status (every finished run is already on disk:
runs.jsonl lines are fsynced as each run ends). See docs/cosimulation.md.
"""

from __future__ import annotations

import contextlib
import contextvars
import os
import signal
import threading
from collections.abc import Callable, Iterator

#: How long a waiting loop blocks before it looks at the flag again [s].
POLL_INTERVAL = 0.2

_CAUGHT = (signal.SIGINT, signal.SIGTERM)
_pending: list[int] = []  # the signals received inside interruptible(), oldest first
#: the stop of the library's caller in this thread (stopped_by), read by check()
_caller_stop: contextvars.ContextVar[Callable[[], bool] | None] = contextvars.ContextVar(
    "flexcosim_caller_stop", default=None)


class Interrupted(KeyboardInterrupt):
    """SIGINT or SIGTERM arrived (``signum``), or the caller's stop (``signum`` 0: see
    :func:`stopped_by`): finished runs are stored, the rest is dropped."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name if signum else "a stop request")
        self.signum = signum

    @property
    def exit_status(self) -> int:
        """128 + the signal number: 130 for SIGINT, 143 for SIGTERM."""
        return 128 + self.signum


def _handler(signum: int, frame: object) -> None:
    """Record the signal; a second one while the first is handled ends the process now."""
    if _pending:
        os.write(2, f"\nflexcosim: {signal.Signals(signum).name} again: stopping at once "
                    "(finished runs are kept)\n".encode())
        os._exit(128 + _pending[0])
    _pending.append(signum)


def requested() -> int | None:
    """The signal received inside :func:`interruptible`, if any."""
    return _pending[0] if _pending else None


def check() -> None:
    """Raise :class:`Interrupted` if a signal arrived or the caller of this thread asked to
    stop (call it where no lock is held)."""
    if _pending:
        raise Interrupted(_pending[0])
    asked = _caller_stop.get()
    if asked is not None and asked():
        raise Interrupted(0)


@contextlib.contextmanager
def stopped_by(asked: Callable[[], bool] | None) -> Iterator[None]:
    """Inside the block, :func:`check` in this thread (and context) also raises
    :class:`Interrupted` once ``asked()`` is true: the library's stop without a signal
    handler (a threading.Event's ``is_set``, from a GUI or a server thread)."""
    token = _caller_stop.set(asked)
    try:
        yield
    finally:
        _caller_stop.reset(token)


@contextlib.contextmanager
def interruptible() -> Iterator[None]:
    """Inside the block, SIGINT and SIGTERM set the flag that :func:`check` turns into
    :class:`Interrupted` (main thread only; elsewhere the block runs unchanged). A signal
    that arrives after the last check is raised when the block ends."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {signum: signal.getsignal(signum) for signum in _CAUGHT}
    _pending.clear()
    for signum in _CAUGHT:
        signal.signal(signum, _handler)
    try:
        yield
        check()
    finally:
        for signum, action in previous.items():
            signal.signal(signum, action)
        _pending.clear()
