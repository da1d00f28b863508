"""Atomic file writing: nothing the user saved is lost half-written."""

from __future__ import annotations

import os
import stat
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


_UMASK = _umask()
"""The process's umask at import (reading it means setting it, so it is read once)."""


def atomic_write(path: Path, write: Callable[[IO[Any]], object], binary: bool = True) -> None:
    """Call ``write(file)`` on a temporary file beside ``path``, flush it to the disk, then rename
    it into place. Text is UTF-8 and written as given (no newline translation).

    The file gets the permissions a plain ``open(path, "w")`` would give it: those of the file it
    replaces, else 0o666 less the umask (the temporary file's own are 0o600, private to the user).
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    mode = stat.S_IMODE(path.stat().st_mode) if path.is_file() else 0o666 & ~_UMASK
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") if binary else os.fdopen(fd, "w", encoding="utf-8", newline="") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, mode)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def write_npz(stream: IO[bytes], arrays: dict[str, Any]) -> None:
    """``np.savez`` into ``stream`` with fixed zip timestamps: the same arrays give the same bytes
    (``np.savez`` stamps each member with the time of writing), so a file written again from the
    same data is byte for byte the one before. ``np.load`` reads it as any ``.npz``."""
    import zipfile

    import numpy as np

    with zipfile.ZipFile(stream, "w", compression=zipfile.ZIP_STORED, allowZip64=True) as archive:
        for name, value in arrays.items():
            member = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            with archive.open(member, "w", force_zip64=True) as out:
                np.lib.format.write_array(out, np.asanyarray(value), allow_pickle=False)
