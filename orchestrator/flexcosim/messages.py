"""One-line messages: every error flexcosim reports is a single line for the command line."""

from __future__ import annotations


def one_line(error: BaseException | str, with_type: bool = False) -> str:
    """``error``'s text on one line (whitespace collapsed); its type name when it has no text.

    ``with_type``: prefix the type name (``ValueError: ...``), for errors raised in a worker
    whose kind the reader cannot guess from the text.
    """
    text = " ".join(str(error).split())
    if isinstance(error, str):
        return text
    name = type(error).__name__
    if not text:
        return name
    return f"{name}: {text}" if with_type else text
