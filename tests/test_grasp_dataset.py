"""``goag dataset``: a complete, resumable, interrupt-safe dataset, the same whatever the workers.

An untrained Allegro planner with few optimiser steps (no weights needed): the dataset's
bookkeeping is under test, not the grasps' quality."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import pytest
import torch
from conftest import untrained_allegro

from goag.errors import GoagError
from goag.eval.grasp_dataset import DatasetCommand, chunk_seed, make_dataset
from goag.plan.grasps import Grasps

OBJECTS = Path(__file__).resolve().parents[1] / "objects"


@pytest.fixture(scope="module")
def object_set(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("set")
    (folder / "broken.obj").write_text("this is not a mesh\n")
    lst = folder / "set.txt"
    lst.write_text(f"{OBJECTS / 'sphere.obj'}\n{OBJECTS / 'box.obj'}\nbroken.obj\n")
    return lst


def _command(objects: Path, out: Path, **changes) -> DatasetCommand:
    torch.set_num_threads(1)  # the workers' setting: the in-process run must plan the same
    base = dict(
        gripper="allegro", objects=objects, grasps=3, chunk=2, batch_size=2, workers=1, progress=False
    )
    return replace(DatasetCommand(), **{**base, "out": out, **changes})


def _reproducible(out: Path) -> dict[str, bytes]:
    """Every file of a dataset but its timings, by path."""
    return {
        str(p.relative_to(out)): p.read_bytes()
        for p in out.rglob("*")
        if p.is_file() and p.name != "timings.json"
    }


def _files(out: Path) -> dict[str, tuple[int, bytes]]:
    return {
        str(p.relative_to(out)): (p.stat().st_mtime_ns, p.read_bytes()) for p in out.rglob("*") if p.is_file()
    }


def test_a_dataset_is_complete_lists_bad_objects_and_a_rerun_writes_nothing(object_set: Path, tmp_path: Path):
    out = tmp_path / "ds"
    summary = make_dataset(_command(object_set, out), untrained_allegro)
    assert sorted(summary.written) == ["box", "sphere"] and set(summary.objects) == {"box", "sphere"}
    assert list(summary.failed) == ["broken"] and "broken.obj" in summary.failed["broken"]
    for name in ("sphere", "box"):
        grasps = Grasps.load(out / name / "grasps.npz")
        assert len(grasps) == 3 and grasps.gripper == "allegro" and grasps.object_name == name
        rows = (out / name / "physics.csv").read_text().splitlines()
        assert rows[0].startswith("grasp,protocol,success,strict_success") and len(rows) == 1 + 3
        assert {r.split(",")[1] for r in rows[1:]} == {"goag-mj-close"}
        record = json.loads((out / name / "object.json").read_text())
        assert record["num_grasps"] == 3 and set(record["strict_success"]) == {"goag-mj-close"}
    written = json.loads((out / "summary.json").read_text())
    assert written["num_objects"] == 2 and written["num_grasps"] == 6 and "broken" in written["failed"]
    assert "broken" in (out / "summary.md").read_text()

    before = _files(out)
    again = make_dataset(_command(object_set, out), untrained_allegro)
    assert again.written == [] and set(again.objects) == {"box", "sphere"}
    assert _files(out) == before, "a run with nothing to add changed the folder"


def test_an_interrupted_dataset_completes_to_the_same_grasps(object_set: Path, tmp_path: Path):
    whole = tmp_path / "whole"
    make_dataset(_command(object_set, whole), untrained_allegro)

    out = tmp_path / "interrupted"

    def stop(label: str) -> None:
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        make_dataset(_command(object_set, out), untrained_allegro, on_written=stop)
    first = [p.name for p in out.iterdir() if p.is_dir()]
    assert len(first) == 1, f"one object was written before the interrupt, found {first}"
    # A folder an interrupted writer left under its temporary name is cleared by the next run.
    (out / ".partial-box").mkdir()
    (out / ".partial-box" / "grasps.npz").write_bytes(b"half")
    resumed = make_dataset(_command(object_set, out), untrained_allegro)
    assert resumed.written == [n for n in ("sphere", "box") if n not in first]
    assert not list(out.glob(".partial-*"))
    # The same files, byte for byte, but each object's timings.
    assert _reproducible(out) == _reproducible(whole)
    assert set(_reproducible(whole)) >= {"box/grasps.npz", "box/physics.csv", "summary.json", "dataset.json"}


def test_worker_processes_make_the_same_dataset(object_set: Path, tmp_path: Path):
    local = make_dataset(_command(object_set, tmp_path / "one"), untrained_allegro)
    pooled = make_dataset(_command(object_set, tmp_path / "two", workers=2), untrained_allegro)
    assert sorted(pooled.written) == sorted(local.written) and pooled.failed.keys() == local.failed.keys()
    assert _reproducible(tmp_path / "two") == _reproducible(tmp_path / "one")


def test_a_folder_of_other_settings_or_other_files_is_refused(object_set: Path, tmp_path: Path):
    out = tmp_path / "ds"
    make_dataset(_command(object_set, out, grasps=1, chunk=None), untrained_allegro)
    with pytest.raises(GoagError, match=r"other settings \(grasps_per_object: .*there 1, asked 2"):
        make_dataset(_command(object_set, out, grasps=2, chunk=None), untrained_allegro)
    other = tmp_path / "other"
    other.mkdir()
    (other / "notes.txt").write_text("mine")
    with pytest.raises(GoagError, match="not empty and holds no goag dataset"):
        make_dataset(_command(object_set, other), untrained_allegro)
    assert (other / "notes.txt").read_text() == "mine"
    with pytest.raises(GoagError, match="--grasps must be >= 1"):
        make_dataset(_command(object_set, tmp_path / "x", grasps=0), untrained_allegro)


def test_chunk_seeds_depend_on_the_object_and_the_chunk_only():
    assert chunk_seed(0, "mug", 0) == chunk_seed(0, "mug", 0)
    assert (
        len(
            {
                chunk_seed(0, "mug", 0),
                chunk_seed(0, "mug", 2),
                chunk_seed(0, "box", 0),
                chunk_seed(1, "mug", 0),
            }
        )
        == 4
    )
