"""Parts registered by name: the planner's swappable stages (`goag.plan.contact_sources`,
`goag.plan.closing`) each keep a table of their implementations, filled by a class decorator."""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol, TypeVar

from .errors import GoagError


class _Named(Protocol):
    name: str


P = TypeVar("P", bound=type[_Named])


def registrar(table: dict[str, type], kind: str) -> Callable[[P], P]:
    """A class decorator that enters a class in ``table`` under its ``name``; a name taken already
    raises (``kind`` names the part in the message, e.g. "contact source")."""

    def register(part: P) -> P:
        if part.name in table:
            raise GoagError(f"a {kind} named {part.name!r} is registered already")
        table[part.name] = part
        return part

    return register
