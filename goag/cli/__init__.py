"""The ``goag`` command line: ``goag <command> --help`` describes each command.

Commands: ``gripper list|check|add``, ``data``, ``train``, ``plan``, ``benchmark``, ``dataset``.
"""

from __future__ import annotations

import importlib
import sys

from ..errors import GoagError

COMMANDS = {
    "gripper": "goag.cli.gripper",
    "data": "goag.cli.data",
    "train": "goag.cli.train",
    "plan": "goag.cli.plan",
    "benchmark": "goag.cli.benchmark",
    "dataset": "goag.cli.dataset",
}
"""Command → the module whose ``run(args)`` parses its arguments and runs it. A module is imported
only for its command, so ``goag plan`` loads no training code."""


def main(argv: list[str] | None = None) -> None:
    """Entry point of the ``goag`` console script."""
    args = list(sys.argv[1:] if argv is None else argv)
    try:
        if args[:1] and args[0] in COMMANDS:
            importlib.import_module(COMMANDS[args[0]]).run(args[1:])
        else:
            print(__doc__)
            print(f"usage: goag {{{','.join(COMMANDS)}}} ...")
            raise SystemExit(0 if args[:1] in ([], ["-h"], ["--help"]) else 2)
    except GoagError as exc:  # bad input: one line naming it, no traceback, exit status 2 (a usage error)
        print(f"error: {exc}", file=sys.stderr)
        raise SystemExit(2) from None
