"""Settings dataclasses checked against their field annotations.

- :func:`check_choices`: every ``typing.Literal`` field of a settings dataclass (and of the settings
  dataclasses nested in it) holds one of its choices; a settings class calls it from
  ``__post_init__``, so that a value built in Python is checked as one given on the command line.
- :func:`convert_field`: a value given as text (``--planner field=value``) checked against, and
  converted to, the annotated type of a field (``1`` for a ``float`` field becomes ``1.0``; the name
  of a registered part, such as a closer, becomes that part with its default settings).
- :func:`check_device`: a device setting (``auto``, ``cpu``, ``cuda``, ``cuda:N``) resolved to a
  torch device that this machine has.

All raise :class:`~goag.errors.GoagError` with a message that names the field, what it expects
and what it got.
"""

from __future__ import annotations

import dataclasses
import functools
import re
import types
import typing
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal, Union

from .errors import GoagError

if TYPE_CHECKING:
    import torch


class _Mismatch(Exception):
    """A value that does not fit a type annotation."""


@functools.cache
def field_types(cls: type) -> dict[str, Any]:
    """The resolved type annotation of each field of the dataclass ``cls``."""
    hints = typing.get_type_hints(cls)
    return {f.name: hints.get(f.name, Any) for f in dataclasses.fields(cls)}


def describe_type(annotation: Any) -> str:
    """What a value of ``annotation`` looks like, for an error message (``one of 'a', 'b'``)."""
    origin = typing.get_origin(annotation)
    if origin is Literal:
        return "one of " + ", ".join(repr(choice) for choice in typing.get_args(annotation))
    if origin in (Union, types.UnionType):
        return " or ".join(describe_type(member) for member in typing.get_args(annotation))
    if annotation is None or annotation is type(None):
        return "None"
    names = {bool: "True or False", int: "an integer", float: "a number", str: "a string", Path: "a path"}
    if annotation in names:
        return names[annotation]
    if origin is tuple:
        return "a tuple"
    if isinstance(annotation, type) and _registered(annotation):
        return "one of " + ", ".join(repr(name) for name in _registered(annotation))
    return f"of type {getattr(annotation, '__name__', str(annotation))}"


def _convert(value: Any, annotation: Any) -> Any:
    """``value`` as ``annotation`` (ints as floats, strings as paths), or :class:`_Mismatch`."""
    if annotation is Any:
        return value
    if annotation is None or annotation is type(None):
        if value is None:
            return None
        raise _Mismatch
    origin, args = typing.get_origin(annotation), typing.get_args(annotation)
    if origin is Literal:
        for choice in args:
            if value == choice and type(value) is type(choice):
                return choice
        raise _Mismatch
    if origin in (Union, types.UnionType):
        for member in args:
            try:
                return _convert(value, member)
            except _Mismatch:
                pass
        raise _Mismatch
    if annotation is bool:
        if isinstance(value, bool):
            return value
        raise _Mismatch
    if annotation is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        raise _Mismatch
    if annotation is float:
        if isinstance(value, int | float) and not isinstance(value, bool):
            return float(value)
        raise _Mismatch
    if annotation is Path:
        if isinstance(value, str | Path):
            return Path(value)
        raise _Mismatch
    if origin is tuple:
        if not isinstance(value, tuple | list):
            raise _Mismatch
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(item, args[0]) for item in value)
        if args and len(args) != len(value):
            raise _Mismatch
        return (
            tuple(_convert(item, member) for item, member in zip(value, args, strict=True))
            if args
            else tuple(value)
        )
    if isinstance(annotation, type):
        if isinstance(value, annotation):
            return value
        registered = _registered(annotation)
        if isinstance(value, str) and value in registered:
            return registered[value]()
        raise _Mismatch
    return value  # an annotation this module does not check


def _registered(annotation: type) -> dict[str, type]:
    """The parts registered by name for a stage type (its ``registered()``, as `goag.plan.closing.Closer`
    has), which a setting may name; {} for any other type."""
    registered: Callable[[], dict[str, type]] | None = getattr(annotation, "registered", None)
    return registered() if callable(registered) else {}


def _has_literal(annotation: Any) -> bool:
    origin = typing.get_origin(annotation)
    if origin is Literal:
        return True
    return origin in (Union, types.UnionType) and any(_has_literal(a) for a in typing.get_args(annotation))


def _choice_problems(settings: Any, prefix: str) -> list[str]:
    problems = []
    for name, annotation in field_types(type(settings)).items():
        value = getattr(settings, name)
        if dataclasses.is_dataclass(value) and not isinstance(value, type):
            problems += _choice_problems(value, f"{prefix}.{name}")
        elif _has_literal(annotation):
            try:
                _convert(value, annotation)
            except _Mismatch:
                problems.append(f"{prefix}.{name} must be {describe_type(annotation)}; got {value!r}")
    return problems


def check_choices(settings: Any) -> None:
    """Raise :class:`GoagError` naming every ``Literal`` field of the dataclass ``settings``, or of a
    dataclass in one of its fields, whose value is not one of its choices (listing them)."""
    problems = _choice_problems(settings, type(settings).__name__)
    if problems:
        raise GoagError("; ".join(problems))


def convert_field(cls: type, name: str, value: Any) -> Any:
    """``value`` checked against the annotation of field ``name`` of the dataclass ``cls`` and
    converted to it; :class:`GoagError` (naming the field, the expected type and the value) when it
    does not fit."""
    annotation = field_types(cls)[name]
    try:
        return _convert(value, annotation)
    except _Mismatch:
        got = f"{value!r} ({type(value).__name__})"
        raise GoagError(f"{cls.__name__}.{name} must be {describe_type(annotation)}; got {got}") from None


DEVICE_CHOICES = "auto, cpu, cuda, cuda:N"
"""The device settings :func:`check_device` takes."""

_CUDA_INDEX = re.compile(r"^cuda(?::(\d+))?$")


def check_device(name: str, what: str = "device") -> torch.device:
    """The torch device named by a device setting: ``auto`` (the current CUDA device when one is
    visible, else the CPU), ``cpu``, ``cuda`` (the current CUDA device) or ``cuda:N``.

    Raises :class:`GoagError` (its message starting with ``what``, e.g. ``--device``) for any other
    name, listing the choices, and for a CUDA device this machine does not have, saying why (a
    torch built without CUDA, no visible device, or fewer devices than N + 1)."""
    import torch

    text = str(name).strip()
    if text == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if text == "cpu":
        return torch.device("cpu")
    match = _CUDA_INDEX.match(text)
    if match is None:
        raise GoagError(f"{what} {name!r}: not a device; expected one of {DEVICE_CHOICES}")
    if not torch.cuda.is_available():
        why = (
            f"this torch ({torch.__version__}) is built without CUDA"
            if torch.version.cuda is None
            else "no CUDA device is visible (check CUDA_VISIBLE_DEVICES and the driver)"
        )
        raise GoagError(f"{what} {text}: CUDA is not available: {why}; use cpu or auto")
    index = match.group(1)
    if index is None:
        return torch.device("cuda", torch.cuda.current_device())
    count = torch.cuda.device_count()
    if int(index) >= count:
        raise GoagError(
            f"{what} {text}: this machine has {count} CUDA device{'s' if count != 1 else ''} "
            f"(cuda:0 to cuda:{count - 1})"
        )
    return torch.device("cuda", int(index))
