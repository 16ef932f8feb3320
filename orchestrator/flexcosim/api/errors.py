"""The one error the Python API raises: a refused option or a failed command, in one line.

Its text is the command line's line (``flexcosim run: error: --set plant.m_tip=-1: ...``),
so that a script and a shell user read the same words (docs/python-api.md#bad-input).
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

from flexcosim.api.checked_types import OptionTypeError


class FlexcosimError(Exception):
    """A refused option or a failed command: ``command`` (``"run"``, ``"study"``, ...),
    ``message`` (the reason), ``str()`` the command line's one line."""

    def __init__(self, command: str, message: str) -> None:
        super().__init__(f"flexcosim {command}: error: {message}")
        self.command = command
        self.message = message


#: What the library's own checks and the rooms below it raise for bad input (one line each).
REFUSALS: tuple[type[Exception], ...] = (OSError, ValueError, RuntimeError, KeyError)


@contextlib.contextmanager
def refusals(command: str) -> Iterator[None]:
    """Inside the block, a refusal of a room below (a ValueError naming the option, an
    OSError of a file, ...) becomes a FlexcosimError of ``command`` with the same text."""
    try:
        yield
    except FlexcosimError:
        raise
    except (*REFUSALS, OptionTypeError) as error:
        raise FlexcosimError(command, str(error)) from None
