"""Atomic writes: complete files, with the permissions a plain open() would give them."""

from __future__ import annotations

import os
import stat
from pathlib import Path

import pytest

from goag.files import atomic_write


def _mode(path: Path) -> int:
    return stat.S_IMODE(path.stat().st_mode)


def test_new_file_gets_the_umask_permissions_not_the_temporary_files(tmp_path: Path) -> None:
    mask = os.umask(0o022)
    os.umask(mask)
    plain = tmp_path / "plain.txt"
    plain.write_text("x")
    written = tmp_path / "sub" / "written.json"
    atomic_write(written, lambda f: f.write("{}\n"), binary=False)
    assert written.read_text() == "{}\n"
    assert _mode(written) == _mode(plain) == 0o666 & ~mask


def test_replacing_a_file_keeps_its_permissions_and_leaves_no_temporary(tmp_path: Path) -> None:
    path = tmp_path / "data.npz"
    path.write_bytes(b"old")
    os.chmod(path, 0o640)
    atomic_write(path, lambda f: f.write(b"new"))
    assert path.read_bytes() == b"new" and _mode(path) == 0o640
    assert [p.name for p in tmp_path.iterdir()] == ["data.npz"]


def test_a_failed_write_keeps_the_old_file(tmp_path: Path) -> None:
    path = tmp_path / "taxonomy.json"
    path.write_text("saved")

    def fail(f) -> None:
        f.write("half")
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError, match="disk full"):
        atomic_write(path, fail, binary=False)
    assert path.read_text() == "saved"
    assert [p.name for p in tmp_path.iterdir()] == ["taxonomy.json"]


def test_write_npz_gives_the_same_bytes_for_the_same_arrays(tmp_path: Path) -> None:
    import io
    import time

    import numpy as np

    from goag.files import write_npz

    arrays = {"q": np.arange(6, dtype=np.float32).reshape(2, 3), "valid": np.array([True, False])}
    first = io.BytesIO()
    write_npz(first, arrays)
    time.sleep(2.1)  # np.savez's zip timestamps have a 2-s resolution
    second = io.BytesIO()
    write_npz(second, arrays)
    assert first.getvalue() == second.getvalue()
    (tmp_path / "a.npz").write_bytes(first.getvalue())
    with np.load(tmp_path / "a.npz") as loaded:
        np.testing.assert_array_equal(loaded["q"], arrays["q"])
        assert loaded["valid"].dtype == bool and loaded["valid"].tolist() == [True, False]
