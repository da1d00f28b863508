"""Where goag finds grippers and objects and where it keeps caches: every root in one place.

Each root is read from the environment once, when goag is imported:

- ``GOAG_GRIPPERS_ROOT``: folder of the registered grippers (``<root>/<name>/gripper.toml``);
  default the ``grippers/`` folder beside the package (the shipped hands of a source checkout).
- ``GOAG_OBJECTS_ROOT``: folder of the demo objects and object-set files (``demo.txt``); default
  the ``objects/`` folder beside the package.
- ``GOAG_CACHE_DIR``: folder of every cache goag writes (SDF grids, convex decompositions,
  configuration libraries, the training data and runs of ``goag train``), one sub-folder per
  kind; default ``$XDG_CACHE_HOME/goag``, else ``~/.cache/goag``. Nothing is cached into the
  source tree or the current folder.

With a non-editable install (the package in site-packages, no ``grippers/`` or ``objects/``
beside it) set the first two to a checkout's folders or your own.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

__all__ = [
    "CACHE_DIR",
    "GRIPPERS_ROOT",
    "OBJECTS_ROOT",
    "SOURCE_ROOT",
    "cache_dir",
    "grippers_root",
    "objects_root",
    "training_dir",
]

SOURCE_ROOT: Path = Path(__file__).resolve().parents[1]
"""The folder holding the ``goag`` package (a checkout's root for an editable install)."""


def _from_env(name: str, default: Path) -> Path:
    value = os.environ.get(name)
    return Path(value).expanduser().resolve() if value else default.resolve()


def grippers_root() -> Path:
    """``$GOAG_GRIPPERS_ROOT``, else ``grippers/`` beside the package."""
    return _from_env("GOAG_GRIPPERS_ROOT", SOURCE_ROOT / "grippers")


def objects_root() -> Path:
    """``$GOAG_OBJECTS_ROOT``, else ``objects/`` beside the package."""
    return _from_env("GOAG_OBJECTS_ROOT", SOURCE_ROOT / "objects")


def cache_dir() -> Path:
    """``$GOAG_CACHE_DIR``, else ``$XDG_CACHE_HOME/goag``, else ``~/.cache/goag``."""
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return _from_env("GOAG_CACHE_DIR", Path(base).expanduser() / "goag")


GRIPPERS_ROOT: Path = grippers_root()
"""Folder of the registered grippers, as found at import (see :func:`grippers_root`)."""
OBJECTS_ROOT: Path = objects_root()
"""Folder of the demo objects, as found at import (see :func:`objects_root`)."""
CACHE_DIR: Path = cache_dir()
"""Folder of goag's caches, as found at import (see :func:`cache_dir`)."""


def training_dir(gripper_folder: Path | str) -> Path:
    """Where ``goag train`` keeps the data and the runs of one gripper folder:
    ``<cache>/train/<name>-<hash of the folder's absolute path>``, so that two folders of the
    same name (under two ``GOAG_GRIPPERS_ROOT``) never share them."""
    folder = Path(gripper_folder).expanduser().resolve()
    key = hashlib.sha256(str(folder).encode()).hexdigest()[:8]
    return CACHE_DIR / "train" / f"{folder.name}-{key}"
