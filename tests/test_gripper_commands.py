"""The ``goag gripper list|check|add`` commands (goag.cli.gripper)."""

from __future__ import annotations

import tomllib
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import trimesh
from conftest import TINY_HAND_URDF

from goag.cli.gripper import (
    add_gripper,
    check_gripper,
    clearance_text,
    list_grippers,
    unknown_tags_text,
)
from goag.errors import GripperError
from goag.hand.derive import derived_closing_directions, derived_palm_center, palm_clearance
from goag.hand.gripper import Gripper, default_palm_link
from goag.hand.taxonomy import Taxonomy

VENDOR_URDF = TINY_HAND_URDF.replace(
    '<robot name="tiny_hand">',
    '<robot name="vendor_hand">\n  <link name="base"/>\n  <link name="flange"/>\n'
    '  <joint name="base_flange" type="fixed"><parent link="base"/><child link="flange"/></joint>\n'
    '  <joint name="flange_palm" type="fixed"><parent link="flange"/><child link="palm"/>'
    '<origin xyz="0 0 0.01"/></joint>',
).replace('<axis xyz="0 1 0"/>', '<axis xyz="0 1 0"/><joint_properties damping="0.1" friction="0"/>')
"""The tiny hand as vendors ship hands: its palm below empty ``base`` and ``flange`` frames, and a
``<joint_properties>`` tag (unknown to URDF) in each of its 6 revolute joints."""


def _vendor_package(root: Path) -> Path:
    """A vendor-style package: pkg/urdf/hand.urdf with meshes in millimetres under pkg/meshes,
    named once by package:// and once by a '..' path; returns the URDF."""
    meshes = root / "pkg" / "meshes"
    meshes.mkdir(parents=True)
    trimesh.creation.box(extents=(20.0, 80.0, 80.0)).export(meshes / "palm.stl")
    trimesh.creation.box(extents=(16.0, 16.0, 40.0)).export(meshes / "finger.obj")
    (meshes / "README.txt").write_text("a file next to the meshes, copied with their folder\n")
    urdf = root / "pkg" / "urdf" / "hand.urdf"
    urdf.parent.mkdir()
    urdf.write_text(
        '<robot name="vendor">\n'
        '  <link name="base"><visual><geometry>\n'
        '    <mesh filename="package://pkg/meshes/palm.stl" scale="0.001 0.001 0.001"/></geometry></visual></link>\n'
        '  <link name="finger"><collision><origin xyz="0 0 0.02"/><geometry>\n'
        '    <mesh filename="../meshes/finger.obj" scale="0.001 0.001 0.001"/></geometry></collision></link>\n'
        '  <joint name="j" type="revolute"><parent link="base"/><child link="finger"/><origin xyz="0 0 0.04"/>\n'
        '    <axis xyz="0 1 0"/><limit lower="0" upper="1.5" effort="1" velocity="1"/></joint>\n'
        "</robot>\n"
    )
    return urdf


# list ---------------------------------------------------------------------------------------


def test_list_shipped_grippers() -> None:
    text = list_grippers()
    lines = text.splitlines()
    assert lines[0].split()[:3] == ["name", "joints", "links"]
    rows = {line.split()[0]: line for line in lines[1:]}
    assert {"allegro", "barrett", "shadow"} <= set(rows)
    assert rows["barrett"].split()[1:3] == ["4/8", "10"]
    assert "6 types" in rows["allegro"]
    # The weights shipped in grippers/<name>/weights/; a CVAE whose card lists grasp types is typed.
    assert rows["allegro"].endswith("cvae (typed), links_mapper")


def test_list_empty_root(tmp_path: Path) -> None:
    assert "no grippers under" in list_grippers(tmp_path)


# check --------------------------------------------------------------------------------------


def test_check_shipped_gripper() -> None:
    text, code = check_gripper("barrett")
    assert code == 0, text
    assert "joints: 4 optimised of 8 movable" in text
    assert "bh_j13_joint" in text and "coupled: 0.344262 × bh_j12_joint" in text
    assert "bh_finger_13_link" in text and "handprint points" in text
    assert "taxonomy: 6 grasp types" in text and "f34: thumb" in text
    assert text.rstrip().endswith("OK")


def test_check_shows_locked_joints() -> None:
    text, code = check_gripper("shadow")
    assert code == 0, text
    assert "locked at 0" in text and "coupled: 1 × FFJ2" in text


def test_check_bare_urdf_guesses_the_palm_normal(tiny_hand_urdf: Path) -> None:
    text, code = check_gripper(tiny_hand_urdf)
    assert code == 0, text
    assert "palm normal [1, 0, 0]" in text
    assert "taxonomy: none for a bare URDF" in text


def test_check_broken_urdf_names_every_problem(write_urdf) -> None:
    path = write_urdf(
        '<robot name="r"><link name="a"><visual><geometry><mesh filename="meshes/gone.stl"/></geometry></visual>'
        '</link><link name="b"><collision><geometry><mesh filename="package://p/meshes/lost.obj"/></geometry>'
        '</collision></link><joint name="j" type="revolute"><parent link="a"/><child link="b"/>'
        '<axis xyz="0 0 1"/><limit lower="1" upper="-1" effort="1" velocity="1"/></joint></robot>'
    )
    text, code = check_gripper(path)
    assert code == 1
    assert "mesh file 'meshes/gone.stl' not found" in text
    assert "mesh file 'package://p/meshes/lost.obj' not found" in text
    assert "joint 'j': lower limit 1.0 is above the upper limit -1.0" in text
    assert "problems (3):" in text and "NOT USABLE" in text


def test_check_malformed_urdf(write_urdf) -> None:
    text, code = check_gripper(write_urdf('<robot name="r">\n  <link name="a">\n</robot>\n'))
    assert code == 1
    assert "malformed XML at line 3" in text


def test_check_unknown_gripper() -> None:
    with pytest.raises(GripperError, match=r"unknown gripper 'no_such_hand' \(available: allegro"):
        check_gripper("no_such_hand")


@pytest.mark.parametrize(
    ("clearance", "link", "text"),
    [
        (0.0012, "thumb", "the open hand (thumb) reaches 1.2 mm in front of palm_center"),
        (-0.0002, "palm", "the open hand (palm) stays 0.2 mm behind palm_center"),
        (-0.00001, "palm", "the open hand (palm) reaches palm_center"),
        (0.0, "", "nothing of the open hand lies on the palm or within"),
    ],
)
def test_palm_clearance_reads_in_words(clearance: float, link: str, text: str) -> None:
    assert clearance_text(clearance, link).startswith(text)


def test_check_reports_taxonomy_problems(tiny_hand_folder: Path) -> None:
    (tiny_hand_folder / "taxonomy.json").write_text(
        '{"format": "goag-taxonomy/1", "grasp_types": {"f34": {"regions": {"t": {"links": ["link_99"]}}}}}'
    )
    text, code = check_gripper(tiny_hand_folder)
    assert code == 1
    assert "taxonomy.json: grasp_types.f34.regions.t.links[0]: unknown link 'link_99'" in text


@pytest.mark.parametrize("offset", [0.005, -0.005])
def test_check_warns_when_palm_center_is_off_the_hand(tiny_hand_folder: Path, offset: float) -> None:
    # palm_center 5 mm in front of the open hand's front (a gap to every object) or 5 mm behind
    # it (every grasp starting inside the object): both are reported, with the move that fixes them.
    toml = tiny_hand_folder / "gripper.toml"
    front = derived_palm_center(Gripper.from_name("tiny_hand", root=tiny_hand_folder.parent))
    point = front + offset * np.array([1.0, 0.0, 0.0])  # the tiny hand's palm faces +x
    toml.write_text(toml.read_text() + f"palm_center = [{point[0]:.6f}, {point[1]:.6f}, {point[2]:.6f}]\n")
    text, code = check_gripper(tiny_hand_folder)
    assert code == 0, text
    if offset > 0:
        assert (
            "stays 5.0 mm behind palm_center" in text
            and "move palm_center 5.0 mm against palm_normal" in text
        )
    else:
        assert (
            "reaches 5.0 mm in front of palm_center" in text
            and "move palm_center 5.0 mm along palm_normal" in text
        )


def test_check_warns_about_missing_taxonomy(tiny_hand_folder: Path) -> None:
    text, code = check_gripper(tiny_hand_folder)
    assert code == 0, text
    assert "no taxonomy.json" in text


# add ----------------------------------------------------------------------------------------


def test_add_tiny_hand(tiny_hand_urdf: Path, tmp_path: Path) -> None:
    root = tmp_path / "registry"
    text = add_gripper(tiny_hand_urdf, "tiny", root=root, build_workspace=False)
    folder = root / "tiny"
    assert sorted(p.name for p in folder.iterdir()) == ["gripper.toml", "taxonomy.json", "tiny_hand.urdf"]
    assert not [p for p in root.iterdir() if p.name.startswith(".")], "no temporary folder left"
    config = tomllib.loads((folder / "gripper.toml").read_text())
    assert config["palm_link"] == "palm" and config["palm_normal"] == [1.0, 0.0, 0.0]
    assert "# CHECK" in (folder / "gripper.toml").read_text()
    gripper = Gripper.from_name("tiny", root=root)
    taxonomy = Taxonomy.for_gripper(gripper)
    assert taxonomy.region_names("f34") == ["thumb", "index"]
    # The palm point is placed, and the closing table written, from the gripper itself.
    np.testing.assert_allclose(config["palm_center"], derived_palm_center(gripper), atol=1e-4)
    assert palm_clearance(gripper)[0] <= 1e-3, "the open hand does not reach past palm_center"
    assert config["closing"] == derived_closing_directions(gripper)
    assert set(config["closing"]) == set(gripper.joint_names)
    for needle in (
        "palm_normal",
        "handprint_threshold",
        "finger names",
        "goag train --gripper tiny",
        "not built",
        "closing directions",
    ):
        assert needle in text
    with pytest.raises(GripperError, match="exists already"):
        add_gripper(tiny_hand_urdf, "tiny", root=root, build_workspace=False)


def test_add_copies_meshes_and_keeps_paths_working(tmp_path: Path) -> None:
    urdf = _vendor_package(tmp_path / "src")
    root = tmp_path / "registry"
    text = add_gripper(urdf, "vendor", root=root, build_workspace=False)
    folder = root / "vendor"
    assert (folder / "meshes" / "palm.stl").is_file() and (folder / "meshes" / "README.txt").is_file()
    assert (folder / "meshes" / "finger.obj").is_file()
    copied = (folder / "hand.urdf").read_text()
    assert 'filename="package://pkg/meshes/palm.stl"' in copied, "package:// references are kept"
    assert 'filename="meshes/finger.obj"' in copied and "../meshes" not in copied
    assert "'../meshes/finger.obj' rewritten to 'meshes/finger.obj'" in text
    gripper = Gripper.from_name("vendor", root=root)
    np.testing.assert_allclose(gripper.link_meshes["base"].extents, [0.02, 0.08, 0.08], atol=1e-9)
    np.testing.assert_allclose(gripper.config.palm_normal, [1.0, 0.0, 0.0])


def test_add_refuses_bad_input(tmp_path: Path, write_urdf, tiny_hand_urdf: Path) -> None:
    with pytest.raises(GripperError, match="invalid gripper name"):
        add_gripper(tiny_hand_urdf, "../escape", root=tmp_path / "r", build_workspace=False)
    with pytest.raises(
        GripperError, match=r"cannot add this URDF:\n  - palm_link 'hand' is not a link \(links: "
    ):
        add_gripper(tiny_hand_urdf, "tiny", root=tmp_path / "r", palm_link="hand", build_workspace=False)
    broken = write_urdf('<robot name="r"><link name="a"/></robot>', "broken.urdf")
    with pytest.raises(GripperError, match="cannot add this URDF:\n  - .*no movable joints"):
        add_gripper(broken, "broken", root=tmp_path / "r", build_workspace=False)
    assert not (tmp_path / "r" / "broken").exists() and not (tmp_path / "r" / "tiny").exists()


def test_add_builds_the_workspace_when_available(tiny_hand_urdf: Path, tmp_path: Path, monkeypatch) -> None:
    import goag.hand.workspace

    calls = []

    def fake_for_gripper(gripper: Gripper, progress: bool = True) -> SimpleNamespace:
        calls.append(gripper.name)
        return SimpleNamespace(num_points=64)

    monkeypatch.setattr(goag.hand.workspace.Workspace, "for_gripper", staticmethod(fake_for_gripper))
    text = add_gripper(tiny_hand_urdf, "tiny", root=tmp_path, build_workspace=True)
    assert calls == ["tiny"] and "workspace: 64 basis points built" in text


def test_the_palm_link_defaults_to_the_first_link_with_geometry_below_empty_frames(
    write_urdf, tiny_hand_urdf: Path
) -> None:
    assert default_palm_link(tiny_hand_urdf) == "palm"  # the root link carries geometry
    assert default_palm_link(write_urdf(VENDOR_URDF, "vendor.urdf")) == "palm"
    # An empty root with a light side branch (a camera frame with a mesh) and the hand below.
    side = VENDOR_URDF.replace(
        '<link name="flange"/>',
        '<link name="flange"/><link name="camera"><visual><geometry><sphere radius="0.01"/></geometry>'
        '</visual></link><joint name="base_camera" type="fixed"><parent link="base"/><child link="camera"/></joint>',
    )
    assert default_palm_link(write_urdf(side, "side.urdf")) == "palm"


def test_add_vendor_hand_under_an_empty_root_frame(
    write_urdf, tmp_path: Path, capfd: pytest.CaptureFixture[str]
) -> None:
    urdf = write_urdf(VENDOR_URDF, "vendor/hand.urdf")
    text = add_gripper(urdf, "vendor", root=tmp_path / "registry", build_workspace=False)
    config = tomllib.loads((tmp_path / "registry" / "vendor" / "gripper.toml").read_text())
    assert config["palm_link"] == "palm" and config["palm_normal"] == [1.0, 0.0, 0.0]
    assert "nearest the root link 'base'" in text
    # The parser's complaints are counted in one line, not printed once per joint and load.
    assert text.count("ignored 6 unknown URDF tags: joint_properties") == 1
    assert "Unknown tag" not in capfd.readouterr().err
    checked, code = check_gripper(tmp_path / "registry" / "vendor")
    assert code == 0, checked
    assert "ignored 6 unknown URDF tags: joint_properties" in checked
    clearance = checked.split("palm clearance: ")[1].splitlines()[0]
    assert clearance.startswith("the open hand (palm) ") and "-" not in clearance, clearance


def test_unknown_tags_text() -> None:
    assert unknown_tags_text({}) == ""
    assert unknown_tags_text({"b": 1}) == "ignored 1 unknown URDF tag: b"
    assert unknown_tags_text({"b": 2, "@a": 1}) == "ignored 3 unknown URDF tags: @a, b"
