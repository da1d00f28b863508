"""Roots and the cache folder (goag.paths): read from the environment, used everywhere."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from goag import paths

REPO = Path(__file__).resolve().parent.parent


def test_defaults_are_beside_the_package_and_in_the_user_cache(monkeypatch: pytest.MonkeyPatch) -> None:
    for name in ("GOAG_GRIPPERS_ROOT", "GOAG_OBJECTS_ROOT", "GOAG_CACHE_DIR", "XDG_CACHE_HOME"):
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setenv("HOME", "/home/someone")
    assert paths.grippers_root() == (REPO / "grippers").resolve()
    assert paths.objects_root() == (REPO / "objects").resolve()
    assert paths.cache_dir() == Path("/home/someone/.cache/goag").resolve()
    monkeypatch.setenv("XDG_CACHE_HOME", "/var/cache/me")
    assert paths.cache_dir() == Path("/var/cache/me/goag").resolve()


def test_environment_variables_set_the_roots(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setenv("GOAG_GRIPPERS_ROOT", str(tmp_path / "g"))
    monkeypatch.setenv("GOAG_OBJECTS_ROOT", str(tmp_path / "o"))
    monkeypatch.setenv("GOAG_CACHE_DIR", str(tmp_path / "c"))
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "ignored"))
    assert paths.grippers_root() == tmp_path / "g"
    assert paths.objects_root() == tmp_path / "o"
    assert paths.cache_dir() == tmp_path / "c"


_PROBE = """
import json
import trimesh
import goag
from goag.eval.sim.decomposition import default_cache_dir
from goag.hand.gripper import GRIPPERS_ROOT
from goag.plan.objects import DEMO_OBJECTS, GraspObject
from goag.plan.sdf import DEFAULT_SDF_CACHE_DIR
GraspObject.from_mesh(trimesh.creation.icosphere(subdivisions=1, radius=0.05))
print(json.dumps({
    "grippers": str(GRIPPERS_ROOT), "demo": str(DEMO_OBJECTS), "sdf": str(DEFAULT_SDF_CACHE_DIR),
    "decompositions": str(default_cache_dir()), "grippers_listed": goag.available_grippers(),
}))
"""


def test_every_module_uses_the_roots_and_caches_go_to_the_cache_folder(tmp_path: Path) -> None:
    grippers, objects, cache = tmp_path / "grippers", tmp_path / "objects", tmp_path / "cache"
    (grippers / "mine").mkdir(parents=True)
    (grippers / "mine" / "gripper.toml").write_text("")
    env = {**os.environ, "GOAG_GRIPPERS_ROOT": str(grippers), "GOAG_OBJECTS_ROOT": str(objects)}
    env |= {"GOAG_CACHE_DIR": str(cache), "OMP_NUM_THREADS": "1"}
    out = subprocess.run(
        [sys.executable, "-c", _PROBE], env=env, cwd=tmp_path, capture_output=True, text=True, check=True
    )
    found = json.loads(out.stdout.strip().splitlines()[-1])
    assert found["grippers"] == str(grippers) and found["grippers_listed"] == ["mine"]
    assert found["demo"] == str(objects / "demo.txt")
    assert found["sdf"] == str(cache / "sdf")
    assert found["decompositions"] == str(cache / "decompositions")
    assert len(list((cache / "sdf").glob("sdf_*.npz"))) == 1, "the default SDF cache is the cache folder"


def test_two_gripper_folders_of_one_name_train_in_two_folders_under_the_cache(tmp_path: Path) -> None:
    a, b = tmp_path / "root_a" / "hand", tmp_path / "root_b" / "hand"
    assert paths.training_dir(a) != paths.training_dir(b)
    for folder in (a, b):
        work = paths.training_dir(folder)
        assert work.parent == paths.CACHE_DIR / "train" and work.name.startswith("hand-")
    assert paths.training_dir(a) == paths.training_dir(tmp_path / "root_b" / ".." / "root_a" / "hand")
