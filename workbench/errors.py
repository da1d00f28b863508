"""The errors the workbench raises for refused actions."""

from __future__ import annotations

from goag.errors import GoagError


class WorkbenchError(GoagError):
    """An action was refused or failed; the message is meant for the panel (or, for the
    launcher's ``--object``, the command line: a ``GoagError``)."""
