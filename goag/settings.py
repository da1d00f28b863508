"""Settings dataclasses: checked, read from the command line, and compared.

- :func:`check_choices`: every ``typing.Literal`` field of a settings dataclass (and of the settings
  dataclasses nested in it) holds one of its choices; a settings class calls it from
  ``__post_init__``, so that a value built in Python is checked as one given on the command line.
- :func:`settings_from_args`: a settings dataclass (a command, nested settings included) read from
  command-line arguments by tyro, every field a flag (``--planner.optimizer.iterations 300``);
  any rejected input is one line on stderr and exit status 2.
- :func:`changed_settings` and :func:`carry_changes`: the fields in which one settings value
  differs from another (``{"optimizer.iterations": 300}``), and those changes carried onto a third.
- :func:`check_device`: a device setting (``auto``, ``cpu``, ``cuda``, ``cuda:N``) resolved to a
  torch device that this machine has.

Everything is derived from the dataclasses' fields and annotations: no field is named here.
Checks raise :class:`~goag.errors.GoagError` with a message that names the field, what it expects
and what it got.
"""

from __future__ import annotations

import contextlib
import dataclasses
import difflib
import functools
import re
import sys
import types
import typing
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal, TypeVar, Union

from .errors import GoagError

if TYPE_CHECKING:
    import torch

T = TypeVar("T")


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
    return f"of type {getattr(annotation, '__name__', str(annotation))}"


def _fits(value: Any, annotation: Any) -> bool:
    """Whether ``value`` is one of the choices a ``Literal`` (or a union holding one) allows; other
    members of a union are taken to fit when ``value`` is an instance of them."""
    origin = typing.get_origin(annotation)
    if origin is Literal:
        return any(value == choice and type(value) is type(choice) for choice in typing.get_args(annotation))
    if origin in (Union, types.UnionType):
        return any(_fits(value, member) for member in typing.get_args(annotation))
    if annotation is None or annotation is type(None):
        return value is None
    if annotation is float:
        return isinstance(value, int | float) and not isinstance(value, bool)
    return isinstance(value, annotation) if isinstance(annotation, type) else True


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
        elif _has_literal(annotation) and not _fits(value, annotation):
            problems.append(f"{prefix}.{name} must be {describe_type(annotation)}; got {value!r}")
    return problems


def check_choices(settings: Any) -> None:
    """Raise :class:`GoagError` naming every ``Literal`` field of the dataclass ``settings``, or of a
    dataclass in one of its fields, whose value is not one of its choices (listing them)."""
    problems = _choice_problems(settings, type(settings).__name__)
    if problems:
        raise GoagError("; ".join(problems))


# Command-line arguments ---------------------------------------------------------------------------


class _Rejected(Exception):
    """Command-line input that tyro rejected, with the one-line message saying why."""


def _flag(argument: Any) -> str:
    return "/".join(argument.lowered.name_or_flags) or str(argument.lowered.metavar)


def _flags_of(cls: Any, prefix: str = "--") -> list[str]:
    """The flags tyro makes for the fields of the dataclass ``cls`` (nested ones included); what an
    unknown flag is compared with to suggest the intended one."""
    flags = []
    for name, annotation in field_types(cls).items():
        flag = prefix + name.replace("_", "-")
        members = (
            typing.get_args(annotation) if typing.get_origin(annotation) in (Union, types.UnionType) else ()
        )
        nested = [m for m in (annotation, *members) if dataclasses.is_dataclass(m)]
        for member in nested:
            flags += _flags_of(member, flag + ".")
        if not nested:
            flags += [flag, f"{prefix}no-{name.replace('_', '-')}"] if annotation is bool else [flag]
    return flags


def _one_line(event: Any, cls: type, prog: str) -> str | None:
    """The message of a parse failure (a ``tyro._errors`` event), or None to leave it to tyro."""
    from tyro import _errors as errors

    if isinstance(event, errors.UnrecognizedArgs):
        flags = [t for t in event.tokens if t.startswith("--")]
        known = _flags_of(cls) if dataclasses.is_dataclass(cls) else []
        close = [m for f in flags for m in difflib.get_close_matches(f.split("=")[0], known, n=1, cutoff=0.6)]
        hint = f"; did you mean {', '.join(close)}?" if close else ""
        plural = "s" if len(event.tokens) > 1 else ""
        return f"unrecognized argument{plural} {' '.join(event.tokens)}{hint} (see {prog} --help)"
    if isinstance(event, errors.InvalidChoice):
        return f"{_flag(event.argument)} {event.value!r}: expected one of {', '.join(event.choices)}"
    if isinstance(event, errors.BadValue):
        what = "takes no value" if event.reason == "fixed" else f"expects {event.argument.lowered.metavar}"
        got = f", got {event.offending_value!r}" if event.offending_value is not None else ""
        return f"{_flag(event.argument)} {what}{got}"
    if isinstance(event, errors.InstantiationFailure):
        if event.argument is None:  # raised by a settings class: its message names field and value
            return str(event.message)
        return f"{_flag(event.argument)}: expected {event.argument.lowered.metavar}; {event.message}"
    if isinstance(event, errors.MissingArgs):
        return "missing " + ", ".join(a.arg.display_name() for a in event.missing_arguments)
    return None


@contextlib.contextmanager
def _one_line_errors(cls: type, prog: str) -> Iterator[None]:
    # tyro's hook on its parse failures, in a private module of tyro 1.0: tyro calls it before it
    # prints its own (multi-line) error box, and an exception raised in it ends the parse.
    try:
        from tyro._errors import on_parse_error
    except ImportError:  # a tyro without the hook: its own error boxes, still exit status 2
        yield
        return

    def hook(event: Any) -> None:
        message = _one_line(event, cls, prog)
        if message is not None:
            raise _Rejected(" ".join(message.split()))

    with on_parse_error(hook):
        yield


def settings_from_args(
    cls: type[T],
    args: Sequence[str] | None = None,
    *,
    prog: str | None = None,
    description: str | None = None,
    default: T | None = None,
) -> T:
    """The settings dataclass ``cls`` read by tyro from ``args`` (default: ``sys.argv[1:]``).

    Every field is a flag, nested settings dataclasses included (``--planner.tau 0.7
    --planner.optimizer.iterations 300``); a field that is an optional settings dataclass is turned
    off by naming its ``none`` choice (``planner.closing:none``). Fields not given keep ``default``'s
    values (default: the class's own).

    Input tyro rejects (an unknown flag, a value of the wrong type or not among the choices) and a
    ``ValueError`` (a :class:`GoagError` included) raised by a settings class's ``__post_init__``
    print one line on stderr, ``error: ...`` naming the flag or field and the value, and exit with
    status 2, as argparse does; ``--help`` prints the help and exits with 0.

    One flag per boolean, the one that changes the default (``--planner.no-force-closure``), and
    the choice of an optional nested setting (``planner.closing:none``) may come before or after the
    other flags.
    """
    import tyro

    config = (tyro.conf.FlagCreatePairsOff, tyro.conf.CascadeSubcommandArgs)
    name = prog or Path(sys.argv[0]).name
    kwargs: dict[str, Any] = {} if default is None else {"default": default}
    try:
        with _one_line_errors(cls, name):
            return tyro.cli(cls, args=args, prog=name, description=description, config=config, **kwargs)
    except _Rejected as rejected:
        print(f"error: {rejected}", file=sys.stderr)
        raise SystemExit(2) from None


# Differences --------------------------------------------------------------------------------------


def _is_settings(value: Any) -> bool:
    return dataclasses.is_dataclass(value) and not isinstance(value, type)


def changed_settings(settings: Any, base: Any, prefix: str = "") -> dict[str, Any]:
    """The fields of the settings dataclass ``settings`` that differ from ``base`` (of the same
    class), by dotted path (``{"optimizer.iterations": 300, "closing": None}``): the leaves of the
    nested settings both have, and the whole value where only one of them is a settings dataclass
    or their classes differ."""
    changes: dict[str, Any] = {}
    for f in dataclasses.fields(settings):
        mine, theirs = getattr(settings, f.name), getattr(base, f.name)
        if mine == theirs:
            continue
        if _is_settings(mine) and type(mine) is type(theirs):
            changes.update(changed_settings(mine, theirs, f"{prefix}{f.name}."))
        else:
            changes[prefix + f.name] = mine
    return changes


def format_changes(changes: dict[str, Any]) -> list[str]:
    """:func:`changed_settings` as ``path=value`` strings (values as Python literals), for a report."""
    return [f"{path}={value!r}" for path, value in changes.items()]


def carry_changes(settings: T, base: T, onto: T) -> T:
    """``onto`` with the fields in which ``settings`` differs from ``base`` set as in ``settings``:
    a command's settings, given as changes from the defaults, applied to another starting point
    (the fields of nested settings one by one; a whole value where ``onto`` has a different kind)."""
    if settings == base:
        return onto
    same = type(settings) is type(base) is type(onto)
    if not (same and _is_settings(settings)):
        return settings
    updates = {
        f.name: carry_changes(getattr(settings, f.name), getattr(base, f.name), getattr(onto, f.name))
        for f in dataclasses.fields(settings)  # type: ignore[arg-type]
        if getattr(settings, f.name) != getattr(base, f.name)
    }
    return dataclasses.replace(onto, **updates)  # type: ignore[type-var]


# Devices ------------------------------------------------------------------------------------------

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
