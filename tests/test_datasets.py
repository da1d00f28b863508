"""Dataset folders (YCB, ContactDB/MultiDex) and set lists, built in tmp_path with tiny meshes."""

from __future__ import annotations

from pathlib import Path

import pytest
import trimesh

from goag.eval.datasets import (
    DatasetError,
    DatasetObject,
    find_contactdb_objects,
    find_objects,
    find_ycb_objects,
    is_dataset_entry,
    resolve_set_list,
)
from goag.hand.gripper import GRIPPERS_ROOT

MULTIDEX_CONTACTDB = ("apple", "camera", "cylinder_medium", "rubber_duck", "door_knob", "water_bottle")
MULTIDEX_YCB = ("baseball", "pear", "potted_meat_can", "tomato_soup_can")


def _mesh(path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    trimesh.creation.box(extents=(0.04, 0.05, 0.06)).export(path)
    return path


@pytest.fixture
def ycb_root(tmp_path: Path) -> Path:
    root = tmp_path / "ycb"
    _mesh(root / "011_banana" / "google_16k" / "textured.obj")
    _mesh(root / "011_banana" / "google_16k" / "nontextured.stl")
    _mesh(root / "011_banana" / "tsdf" / "textured.obj")
    _mesh(root / "055_baseball" / "google_16k" / "nontextured.stl")
    _mesh(root / "055_baseball" / "poisson" / "textured.obj")
    _mesh(root / "016_pear" / "poisson" / "nontextured.ply")
    _mesh(root / "077_odd" / "scans" / "deep" / "mesh.ply")
    _mesh(root / "077_odd" / "top.stl")
    (root / "000_empty" / "google_16k").mkdir(parents=True)
    _mesh(root / "tomato_soup_can" / "tomato_soup_can.stl")
    return root


@pytest.fixture
def contactdb_root(tmp_path: Path) -> Path:
    root = tmp_path / "contactdb"
    _mesh(root / "apple" / "apple.stl")
    _mesh(root / "rubber_duck" / "aaa_first.stl")
    _mesh(root / "rubber_duck" / "rubber_duck.stl")
    _mesh(root / "camera.stl")
    (root / "notes.txt").parent.mkdir(parents=True, exist_ok=True)
    (root / "notes.txt").write_text("not a mesh")
    return root


def test_ycb_picks_the_best_mesh_per_object(ycb_root: Path) -> None:
    found = {o.name: o for o in find_ycb_objects(ycb_root)}
    assert sorted(found) == ["banana", "baseball", "odd", "pear", "tomato_soup_can"]
    rel = {k: v.path.relative_to(ycb_root).as_posix() for k, v in found.items()}
    assert rel["banana"] == "011_banana/google_16k/textured.obj"
    assert rel["baseball"] == "055_baseball/google_16k/nontextured.stl"
    assert rel["pear"] == "016_pear/poisson/nontextured.ply"
    assert rel["odd"] == "077_odd/top.stl"
    assert rel["tomato_soup_can"] == "tomato_soup_can/tomato_soup_can.stl"
    assert {o.source for o in found.values()} == {"ycb"}


def test_contactdb_layouts(contactdb_root: Path) -> None:
    found = find_contactdb_objects(contactdb_root)
    assert [o.name for o in found] == ["apple", "camera", "rubber_duck"]
    rel = {o.name: o.path.relative_to(contactdb_root).as_posix() for o in found}
    assert rel == {
        "apple": "apple/apple.stl",
        "camera": "camera.stl",
        "rubber_duck": "rubber_duck/rubber_duck.stl",
    }


def test_auto_layout(ycb_root: Path, contactdb_root: Path, tmp_path: Path) -> None:
    assert {o.name for o in find_objects(ycb_root)} >= {"banana", "baseball"}
    assert [o.name for o in find_objects(contactdb_root)] == ["apple", "camera", "rubber_duck"]
    both = find_objects(tmp_path)  # holds ycb/ and contactdb/: read as each dataset
    assert {(o.source, o.name) for o in both} >= {("ycb", "banana"), ("contactdb", "apple")}


def test_missing_root_is_an_error(tmp_path: Path) -> None:
    with pytest.raises(DatasetError, match="not a folder"):
        find_ycb_objects(tmp_path / "nowhere")


def test_set_list_resolves_dataset_and_path_entries(
    ycb_root: Path, contactdb_root: Path, tmp_path: Path
) -> None:
    plain = _mesh(tmp_path / "lists" / "meshes" / "thing.obj")
    lst = tmp_path / "lists" / "set.txt"
    lst.write_text(
        "# a comment\ncontactdb/apple\n\nycb/055_baseball   # the id may stay\nycb/banana\nmeshes/thing.obj\n"
    )
    got = resolve_set_list(lst, {"ycb": ycb_root, "contactdb": contactdb_root})
    assert [(o.source, o.name) for o in got] == [
        ("contactdb", "apple"),
        ("ycb", "baseball"),
        ("ycb", "banana"),
        ("list", "thing"),
    ]
    assert got[3] == DatasetObject("thing", plain, "list")


def test_set_list_lists_every_missing_object(ycb_root: Path, contactdb_root: Path, tmp_path: Path) -> None:
    lst = tmp_path / "set.txt"
    lst.write_text("contactdb/apple\ncontactdb/appel\nycb/mustard_bottle\nmissing/file.obj\nbad/entry/name\n")
    with pytest.raises(DatasetError) as info:
        resolve_set_list(lst, {"ycb": ycb_root, "contactdb": contactdb_root})
    text = str(info.value)
    assert "4 of 5" in text
    assert "set.txt:2: 'contactdb/appel' not found in " + str(contactdb_root) in text
    assert "close names: apple" in text
    assert "set.txt:3: 'ycb/mustard_bottle'" in text and "google_16k/textured.obj" in text
    assert "set.txt:4" in text and str(tmp_path / "missing" / "file.obj") in text
    assert "set.txt:5" in text


def test_set_list_without_a_root_says_which_flag(tmp_path: Path, contactdb_root: Path) -> None:
    lst = tmp_path / "set.txt"
    lst.write_text("contactdb/apple\nycb/pear\n")
    with pytest.raises(DatasetError, match=r"set.txt:2: 'ycb/pear' needs the ycb dataset: pass --ycb-root"):
        resolve_set_list(lst, {"contactdb": contactdb_root, "ycb": None})
    with pytest.raises(DatasetError, match="no such set-list file"):
        resolve_set_list(tmp_path / "none.txt", {})


def test_multidex_test_list_resolves_against_a_multidex_folder(tmp_path: Path) -> None:
    lst = GRIPPERS_ROOT.parent / "objects" / "multidex_test.txt"
    for name in MULTIDEX_CONTACTDB:
        _mesh(tmp_path / "contactdb" / name / f"{name}.stl")
    for name in MULTIDEX_YCB:
        _mesh(tmp_path / "ycb" / name / f"{name}.stl")
    got = resolve_set_list(lst, {"contactdb": tmp_path / "contactdb", "ycb": tmp_path / "ycb"})
    assert [(o.source, o.name) for o in got] == [("contactdb", n) for n in MULTIDEX_CONTACTDB] + [
        ("ycb", n) for n in MULTIDEX_YCB
    ]


def test_is_dataset_entry() -> None:
    assert is_dataset_entry("ycb/pear")
    assert not is_dataset_entry("meshes/pear.obj")
    assert not is_dataset_entry("pear.STL")
