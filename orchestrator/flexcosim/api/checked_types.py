"""The types of a command's options, checked before anything else: one line for a wrong one.

A keyword argument of the wrong type is refused with the keyword, the value and the type
allowed (``adaptive=0: expected True or False``), never read as something else: ``0`` is not
``False``, ``"false"`` is not a flag, ``[0.1, 0.3]`` is not a stop time. The allowed types are
the annotations of the options' dataclass (flexcosim.api.options), read once per class.
Numbers: an ``int`` is a ``float`` (but a bool is neither); numpy's scalars are accepted.
See docs/python-api.md#bad-input.
"""

from __future__ import annotations

import numbers
import os
import types
import typing
from collections.abc import Mapping, Sequence
from dataclasses import fields
from functools import cache
from typing import Any, Union, get_args, get_origin


class OptionTypeError(TypeError):
    """An option whose value has the wrong type, in one line naming the keyword."""


def _is_bool(value: Any) -> bool:
    return isinstance(value, bool) or type(value).__name__ == "bool_"  # numpy.bool_


def _scalar(value: Any, kind: Any) -> bool:
    """Whether ``value`` is of the plain type ``kind``."""
    if kind is Any or kind is object:
        return True
    if kind is type(None):
        return value is None
    if kind is bool:
        return _is_bool(value)
    if kind is float:
        return isinstance(value, numbers.Real) and not _is_bool(value)
    if kind is int:
        return isinstance(value, numbers.Integral) and not _is_bool(value)
    if kind is str:
        return isinstance(value, str)
    if kind is os.PathLike:
        return isinstance(value, os.PathLike)
    return isinstance(value, kind) if isinstance(kind, type) else True


def matches(value: Any, kind: Any) -> bool:
    """Whether ``value`` has the annotated type ``kind`` (unions, lists, sequences and
    mappings of plain types, their items checked too)."""
    origin = get_origin(kind)
    if origin in (Union, types.UnionType):
        return any(matches(value, option) for option in get_args(kind))
    if origin is typing.Literal:
        return value in get_args(kind)
    if origin in (list, Sequence, tuple):
        item = (get_args(kind) or (Any,))[0]
        if type(value).__name__ == "ndarray" and getattr(value, "ndim", 0) == 1:
            value = value.tolist()  # a numpy vector of steps is a list of numbers
        return (isinstance(value, (list, tuple)) and not isinstance(value, str)
                and all(matches(v, item) for v in value))
    if origin in (dict, Mapping):
        key, item = get_args(kind) or (Any, Any)
        return isinstance(value, Mapping) and all(
            matches(k, key) and matches(v, item) for k, v in value.items())
    return _scalar(value, kind)


def describe(kind: Any) -> str:
    """The annotated type in words, for the refusal."""
    origin = get_origin(kind)
    if origin in (Union, types.UnionType):
        return " or ".join(dict.fromkeys(describe(option) for option in get_args(kind)))
    if origin is typing.Literal:
        return " or ".join(repr(v) for v in get_args(kind))
    if origin in (list, Sequence, tuple):
        item = (get_args(kind) or (Any,))[0]
        plural = {float: "numbers", int: "integers", str: "texts", bool: "True or False values"}
        return f"a list of {plural.get(item, describe(item))}"
    if origin in (dict, Mapping):
        return "a mapping {name: value}"
    names = {bool: "True or False", float: "a number", int: "an integer", str: "a text",
             os.PathLike: "a path", type(None): "None"}
    return names.get(kind, getattr(kind, "__name__", str(kind)))


@cache
def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)  # the annotations read in the class's own module


def check_types(options: Any) -> None:
    """OptionTypeError in one line for the first field of the dataclass ``options`` whose value
    does not have its annotated type."""
    hints = _hints(type(options))
    for field in fields(options):
        value = getattr(options, field.name)
        if not matches(value, hints[field.name]):
            raise OptionTypeError(f"{field.name}={value!r}: expected {describe(hints[field.name])}")
