"""Kinematics, geometry and loading of grippers (goag.hand.gripper)."""

from __future__ import annotations

import tomllib
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch
import trimesh
import yourdfpy

from goag.errors import GripperError
from goag.hand.derive import derived_closing_directions, palm_clearance
from goag.hand.gripper import Gripper, GripperConfig, available_grippers

SHIPPED = ("allegro", "barrett", "shadow")

# Reference numbers copied from the measured fact sheets (shared/gripper_facts/, not present in a
# fresh clone): allegro_hand_right.json, barrett_bh8_282.json, shadow_hand_right.json; keys
# dof.q_zero_clipped_to_limits / dof.q_mid (non-zero joints only) and, per finger of
# fingertips, tip_link_origin_in_distal_link → tip_link_origin_in_palm_at_q_zero / _at_q_mid
# and extremity_point_in_distal_link → extremity_in_palm_at_q_zero / _at_q_mid. Each point row
# is (distal link, point in its frame, expected in the palm frame at q_zero, at q_mid) [m].
FACTS = {
    "allegro": {
        "q_zero": {"joint_12.0": 0.263},
        "q_mid": {
            "joint_1.0": 0.707, "joint_2.0": 0.7675, "joint_3.0": 0.6955, "joint_5.0": 0.707,
            "joint_6.0": 0.7675, "joint_7.0": 0.6955, "joint_9.0": 0.707, "joint_10.0": 0.7675,
            "joint_11.0": 0.6955, "joint_12.0": 0.8295, "joint_13.0": 0.529, "joint_14.0": 0.7275,
            "joint_15.0": 0.7785,
        },
        "points": [
            ("link_3.0", [0.0, 0.0, 0.0387], [0.0, 0.056355, 0.145397], [0.105256, 0.046927, 0.037631]),
            ("link_3.0", [0.0, 0.0, 0.038054], [0.0, 0.056299, 0.144753], [0.104723, 0.046959, 0.037994]),
            ("link_7.0", [0.0, 0.0, 0.0387], [0.0, 0.0, 0.1482], [0.105256, 0.0, 0.040023]),
            ("link_7.0", [0.0, 0.0, 0.038054], [0.0, 0.0, 0.147554], [0.104723, 0.0, 0.040387]),
            ("link_11.0", [0.0, 0.0, 0.0387], [0.0, -0.056355, 0.145397], [0.105256, -0.046927, 0.037631]),
            ("link_11.0", [0.0, 0.0, 0.038054], [0.0, -0.056299, 0.144753], [0.104723, -0.046959, 0.037994]),
            ("link_15.0", [0.0, 0.0, 0.0543], [0.029083, 0.17277, -0.086514], [0.088683, 0.05412, 0.000446]),
            ("link_15.0", [0.0, 0.0, 0.053896], [0.028978, 0.172381, -0.08648], [0.088526, 0.054221, 8.8e-05]),
        ],
    },
    "barrett": {
        "q_zero": {},
        "q_mid": {"bh_j32_joint": 1.22, "bh_j11_joint": 1.5708, "bh_j12_joint": 1.22, "bh_j22_joint": 1.22},
        "points": [
            ("bh_finger_13_link", [-0.047104, 0.034968, 0.001291], [-0.023708, -0.16704, 0.097068], [-0.058074, -0.001291, 0.170381]),
            ("bh_finger_23_link", [-0.047104, 0.034968, 0.001291], [0.026292, -0.16704, 0.097068], [0.058074, 0.001292, 0.170381]),
            ("bh_finger_33_link", [-0.047104, 0.034968, 0.001291], [-0.001291, 0.16704, 0.097068], [-0.001291, 0.033074, 0.170381]),
        ],
    },
    "shadow": {
        "q_zero": {},
        # The wrist values (WRJ1/WRJ2) move only the forearm and wrist in the palm frame; goag
        # locks them at 0. FFJ1 = FFJ2 etc. matches goag's J1-follows-J2 coupling.
        "q_mid": {
            "WRJ2": -0.174533, "WRJ1": -0.10472, "FFJ3": 0.654498, "FFJ2": 0.785398, "FFJ1": 0.785398,
            "MFJ3": 0.654498, "MFJ2": 0.785398, "MFJ1": 0.785398, "RFJ3": 0.654498, "RFJ2": 0.785398,
            "RFJ1": 0.785398, "LFJ5": 0.392699, "LFJ3": 0.654498, "LFJ2": 0.785398, "LFJ1": 0.785398,
            "THJ4": 0.610865, "THJ1": 0.654498,
        },
        "points": [
            ("ffdistal", [0.0, 0.0, 0.026], [0.033, 0.0, 0.191], [0.033, -0.072808, 0.118136]),
            ("ffdistal", [-1e-06, 0.003313, 0.0314], [0.032999, 0.003313, 0.1964], [0.032999, -0.079109, 0.117477]),
            ("mfdistal", [0.0, 0.0, 0.026], [0.011, 0.0, 0.195], [0.011, -0.072808, 0.122136]),
            ("mfdistal", [5.1e-05, 0.002195, 0.031453], [0.011051, 0.002195, 0.200453], [0.011051, -0.07847, 0.120558]),
            ("rfdistal", [0.0, 0.0, 0.026], [-0.011, 0.0, 0.191], [-0.011, -0.072808, 0.118136]),
            ("rfdistal", [5.1e-05, 0.002195, 0.031453], [-0.010949, 0.002195, 0.196453], [-0.010949, -0.07847, 0.116558]),
            ("lfdistal", [0.0, 0.0, 0.026], [-0.033, 0.0, 0.1826], [-0.006993, -0.086807, 0.091525]),
            ("lfdistal", [5.1e-05, 0.002195, 0.031453], [-0.032949, 0.002195, 0.188053], [-0.005226, -0.091677, 0.088745]),
            ("thdistal", [0.0, 0.0, 0.0275], [0.102943, -0.00858, 0.097943], [0.075345, -0.061244, 0.094021]),
            ("thdistal", [-4.4e-05, 0.006152, 0.034524], [0.11226, -0.008536, 0.098559], [0.081188, -0.066552, 0.099008]),
        ],
    },
}  # fmt: skip


def _q(gripper: Gripper, values: dict[str, float]) -> torch.Tensor:
    """(1, D) joint values from a name → value table (other joints 0); coupled/locked names are
    skipped, since the gripper derives them."""
    q = torch.zeros(1, gripper.num_joints)
    for name, value in values.items():
        if name in gripper.joint_names:
            q[0, gripper.joint_names.index(name)] = value
    return q


def _yourdfpy(gripper: Gripper) -> yourdfpy.URDF:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return yourdfpy.URDF.load(str(gripper.urdf_path), build_scene_graph=True, load_meshes=False)


# Kinematics ---------------------------------------------------------------------------------


@pytest.mark.parametrize("name", SHIPPED)
def test_fk_matches_yourdfpy(name: str, load_gripper) -> None:
    gripper = load_gripper(name)
    ref = _yourdfpy(gripper)
    q = gripper.sample_q(4, torch.Generator().manual_seed(7))
    poses = gripper.link_poses(q).double().numpy()
    full = gripper.full_joint_values(q).double().numpy()
    actuated = set(ref.actuated_joint_names)
    worst = 0.0
    for b in range(len(q)):
        cfg = {
            n: float(v) for n, v in zip(gripper.movable_joint_names, full[b], strict=True) if n in actuated
        }
        ref.update_cfg(cfg)
        for i, link in enumerate(gripper.link_names):
            T = ref.get_transform(frame_to=link, frame_from=gripper.palm_link)
            worst = max(worst, float(np.abs(T - poses[b, i]).max()))
    assert worst < 1e-5, f"{name}: FK differs from yourdfpy by {worst:.2e}"


@pytest.mark.parametrize("name", SHIPPED)
@pytest.mark.parametrize("pose", ["q_zero", "q_mid"])
def test_fk_matches_fact_sheet(name: str, pose: str, load_gripper) -> None:
    gripper = load_gripper(name)
    facts = FACTS[name]
    poses = gripper.link_poses(_q(gripper, facts[pose]))[0].double().numpy()
    column = 2 if pose == "q_zero" else 3
    for row in facts["points"]:
        T = poses[gripper.link_index(row[0])]
        got = T[:3, :3] @ np.asarray(row[1]) + T[:3, 3]
        error = float(np.linalg.norm(got - np.asarray(row[column])))
        assert error < 1e-3, f"{name} {row[0]} at {pose}: {error * 1000:.3f} mm from the fact sheet"


def test_barrett_distal_joints_follow_proximal(load_gripper) -> None:
    gripper = load_gripper("barrett")
    q = gripper.sample_q(8, torch.Generator().manual_seed(1))
    full = gripper.full_joint_values(q)
    col = {n: i for i, n in enumerate(gripper.movable_joint_names)}
    qi = {n: i for i, n in enumerate(gripper.joint_names)}
    assert gripper.num_joints == 4
    for finger in ("1", "2", "3"):
        proximal = q[:, qi[f"bh_j{finger}2_joint"]]
        torch.testing.assert_close(full[:, col[f"bh_j{finger}3_joint"]], 0.344262 * proximal)
    torch.testing.assert_close(full[:, col["bh_j21_joint"]], q[:, qi["bh_j11_joint"]])


def test_shadow_j1_follows_j2_and_wrist_is_locked(load_gripper) -> None:
    gripper = load_gripper("shadow")
    assert {"WRJ1", "WRJ2", "FFJ1", "MFJ1", "RFJ1", "LFJ1"}.isdisjoint(gripper.joint_names)
    assert gripper.num_joints == 18
    q = gripper.sample_q(8, torch.Generator().manual_seed(2))
    full = gripper.full_joint_values(q)
    col = {n: i for i, n in enumerate(gripper.movable_joint_names)}
    for finger in ("FF", "MF", "RF", "LF"):
        torch.testing.assert_close(full[:, col[f"{finger}J1"]], full[:, col[f"{finger}J2"]])
    assert torch.all(full[:, col["WRJ1"]] == 0) and torch.all(full[:, col["WRJ2"]] == 0)


def test_tiny_hand_mimic_tag(tiny_hand: Gripper) -> None:
    assert tiny_hand.couplings == {"finger2_j2": ("finger2_j1", 0.5, 0.0)}
    q = tiny_hand.sample_q(3, torch.Generator().manual_seed(0))
    full = tiny_hand.full_joint_values(q)
    col = tiny_hand.movable_joint_names.index("finger2_j2")
    torch.testing.assert_close(full[:, col], 0.5 * q[:, tiny_hand.joint_names.index("finger2_j1")])


@pytest.mark.parametrize("name", SHIPPED)
def test_batched_equals_looped(name: str, load_gripper) -> None:
    gripper = load_gripper(name)
    q = gripper.sample_q(5, torch.Generator().manual_seed(3))
    batched = gripper.link_poses(q)
    looped = torch.cat([gripper.link_poses(q[i : i + 1]) for i in range(len(q))])
    torch.testing.assert_close(batched, looped, atol=1e-6, rtol=0)
    points, normals = gripper.handprint_at(q)
    for i in range(len(q)):
        p, n = gripper.handprint_at(q[i : i + 1])
        torch.testing.assert_close(points[i], p[0], atol=1e-6, rtol=0)
        torch.testing.assert_close(normals[i], n[0], atol=1e-6, rtol=0)


def _check_link_pose_gradient(gripper: Gripper, seed: int) -> None:
    """Autograd through `Gripper.link_poses` (pytorch-kinematics' analytical backward) against
    central differences of a random weighting of every link pose [R | t]. The chain is float32, so
    torch.autograd.gradcheck (float64) does not apply; a step of 1e-3 rad errs by ~1e-4 here."""
    gen = torch.Generator().manual_seed(seed)
    weights = torch.randn(len(gripper.link_names), 3, 4, generator=gen)
    q0 = gripper.lower + (gripper.upper - gripper.lower) * (
        0.2 + 0.6 * torch.rand(gripper.num_joints, generator=gen)
    )

    def f(q: torch.Tensor) -> torch.Tensor:
        return (gripper.link_poses(q[None])[0, :, :3, :] * weights).sum()

    q = q0.clone().requires_grad_(True)
    (grad,) = torch.autograd.grad(f(q), q)
    eps = 1e-3
    with torch.no_grad():
        fd = torch.stack(
            [(f(q0 + eps * e) - f(q0 - eps * e)) / (2 * eps) for e in torch.eye(gripper.num_joints)]
        )
    torch.testing.assert_close(grad, fd, atol=2e-3, rtol=2e-2)


@pytest.mark.parametrize("name", [*SHIPPED, "tiny_hand"])
def test_link_pose_gradient_matches_finite_differences(name: str, load_gripper, tiny_hand) -> None:
    # Revolute, coupled (Barrett, Shadow, the tiny hand's mimic tag) and locked joints (Shadow's wrist).
    _check_link_pose_gradient(tiny_hand if name == "tiny_hand" else load_gripper(name), seed=4)


def test_link_pose_gradient_with_a_joint_that_moves_the_palm(wristed_hand) -> None:
    assert wristed_hand.joint_names == ["wrist", "knuckle"] and "base" in wristed_hand.link_names
    _check_link_pose_gradient(wristed_hand, seed=5)


# Handprint ----------------------------------------------------------------------------------


@pytest.mark.parametrize("name", SHIPPED)
def test_handprint_normals_unit_outward_and_facing(name: str, load_gripper) -> None:
    gripper = load_gripper(name)
    hp = gripper.handprint
    torch.testing.assert_close(hp.normals.norm(dim=1), torch.ones(len(hp.normals)), atol=1e-5, rtol=0)
    # Outward: a small step along the normal leaves the link (its merged, closed mesh). The step
    # is 0.1 mm: the Shadow palm's collision boxes overhang one another within a millimetre, so a
    # longer step from an outward face under an overhang enters the next box.
    for i, link in enumerate(gripper.link_names):
        sel = hp.link_index == i
        if not sel.any():
            continue
        mesh = gripper.link_meshes[link]
        body = mesh if mesh.is_watertight else mesh.convex_hull
        stepped = (hp.points[sel] + 1e-4 * hp.normals[sel]).double().numpy()
        inside = body.contains(stepped)
        assert not inside.any(), (
            f"{name}: {int(inside.sum())} handprint points of {link} face inwards or are buried"
        )
    # Grasping side: at the reference pose every normal faces the palm direction.
    _, normals = gripper.handprint_at(gripper.reference_q[None])
    facing = normals[0].double().numpy() @ gripper.palm_normal
    assert facing.min() > gripper.config.handprint_threshold


def test_handprint_labels_and_template(shipped: Gripper) -> None:
    hp = shipped.handprint
    assert hp.points.shape == (shipped.config.handprint_points, 3)
    assert hp.link_index.dtype == torch.long
    assert int(hp.link_index.min()) >= 0 and int(hp.link_index.max()) < len(shipped.link_names)
    assert torch.all(hp.link_index[1:] >= hp.link_index[:-1]), "handprint points are grouped by link"


# Smoke test over every registered gripper ---------------------------------------------------


def test_registered_gripper_smoke(registered: Gripper) -> None:
    g = registered
    gen = torch.Generator().manual_seed(0)
    q = g.sample_q(6, gen)
    assert q.shape == (6, g.num_joints)
    assert torch.all(q >= g.lower) and torch.all(q <= g.upper)
    poses = g.link_poses(q)
    assert poses.shape == (6, len(g.link_names), 4, 4) and torch.isfinite(poses).all()
    points, normals = g.handprint_at(q)
    assert points.shape == normals.shape == (6, len(g.handprint.points), 3)
    surface, _ = g.surface_at(q)
    assert surface.shape == (6, len(g.surface.points), 3)
    collides = g.self_collision(q)
    assert collides.shape == (6,) and collides.dtype == torch.bool
    assert not bool(g.self_collision(g.open_q[None])[0]), "the open pose must not self-collide"
    assert set(g.joint_names) <= set(g.movable_joint_names)


def test_available_grippers_lists_shipped() -> None:
    assert set(SHIPPED) <= set(available_grippers())


def test_unknown_gripper_lists_available() -> None:
    with pytest.raises(GripperError, match="available: .*allegro"):
        Gripper.from_name("no_such_hand")


# Loader errors, one tiny URDF each -----------------------------------------------------------

_LINK = '<link name="{name}"><collision><geometry><box size="0.01 0.01 0.01"/></geometry></collision></link>'


def _revolute(name: str, parent: str, child: str) -> str:
    return (
        f'<joint name="{name}" type="revolute"><parent link="{parent}"/><child link="{child}"/>'
        '<axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>'
    )


def test_error_missing_mesh_file(write_urdf) -> None:
    path = write_urdf(
        '<robot name="r"><link name="a"><visual><geometry><mesh filename="meshes/nowhere.stl"/></geometry>'
        f"</visual></link>{_LINK.format(name='b')}{_revolute('j', 'a', 'b')}</robot>"
    )
    with pytest.raises(GripperError, match=r"mesh file 'meshes/nowhere.stl' not found"):
        Gripper.from_urdf(path)


def test_error_no_movable_joints(write_urdf) -> None:
    path = write_urdf(
        f'<robot name="r">{_LINK.format(name="a")}{_LINK.format(name="b")}'
        '<joint name="j" type="fixed"><parent link="a"/><child link="b"/></joint></robot>'
    )
    with pytest.raises(GripperError, match="no movable joints"):
        Gripper.from_urdf(path)


def test_error_link_with_two_parents(write_urdf) -> None:
    links = "".join(_LINK.format(name=n) for n in "abc")
    path = write_urdf(
        f'<robot name="r">{links}{_revolute("j1", "a", "b")}{_revolute("j2", "a", "c")}'
        f"{_revolute('j3', 'b', 'c')}</robot>"
    )
    with pytest.raises(GripperError, match="link 'c' has two parents"):
        Gripper.from_urdf(path, palm_link="a")


def test_error_unknown_palm_link(tiny_hand_folder: Path) -> None:
    toml = tiny_hand_folder / "gripper.toml"
    toml.write_text(toml.read_text().replace('palm_link = "palm"', 'palm_link = "hand_base"'))
    with pytest.raises(GripperError, match="palm_link 'hand_base' is not a link"):
        Gripper.load(tiny_hand_folder)


def test_error_malformed_xml(write_urdf) -> None:
    path = write_urdf('<robot name="r"><link name="a"></robot>')
    with pytest.raises(GripperError, match="cannot parse the URDF"):
        Gripper.from_urdf(path)


def test_error_unknown_config_key(tiny_hand_folder: Path) -> None:
    toml = tiny_hand_folder / "gripper.toml"
    toml.write_text(toml.read_text() + "hand_print_threshold = 0.3\n")
    with pytest.raises(GripperError, match="unknown key 'hand_print_threshold'"):
        GripperConfig.from_toml(toml)


def test_training_configurations_default_per_gripper(tiny_hand_folder: Path) -> None:
    from goag.learn.recipe import train_configs

    toml = tiny_hand_folder / "gripper.toml"
    assert train_configs(None, Gripper.load(tiny_hand_folder)) == 1500
    toml.write_text(toml.read_text() + "train_configs = 40\n")
    g = Gripper.load(tiny_hand_folder)
    assert train_configs(None, g) == 40 and train_configs(7, g) == 7
    assert train_configs(None, Gripper.from_name("shadow")) == 3000  # what its shipped CVAE was trained on
    toml.write_text(toml.read_text().replace("train_configs = 40", "train_configs = 2.5"))
    with pytest.raises(GripperError, match=r"train_configs must be a whole number >= 1, got 2\.5"):
        GripperConfig.from_toml(toml)


# Vendor-style URDF ----------------------------------------------------------------------------


def test_vendor_urdf_with_package_and_relative_meshes_and_scale(tmp_path: Path) -> None:
    # pkg/urdf/hand.urdf refers to pkg/meshes/ by package:// and by '..', with meshes in mm.
    meshes = tmp_path / "pkg" / "meshes"
    meshes.mkdir(parents=True)
    trimesh.creation.box(extents=(20.0, 80.0, 80.0)).export(meshes / "palm.stl")
    trimesh.creation.box(extents=(16.0, 16.0, 40.0)).export(meshes / "finger.obj")
    urdf = tmp_path / "pkg" / "urdf" / "hand.urdf"
    urdf.parent.mkdir()
    urdf.write_text(
        '<robot name="vendor">'
        '<link name="base"><visual><geometry><mesh filename="package://pkg/meshes/palm.stl" scale="0.001 0.001 0.001"/>'
        "</geometry></visual></link>"
        '<link name="finger"><collision><origin xyz="0 0 0.02"/><geometry>'
        '<mesh filename="../meshes/finger.obj" scale="0.001 0.001 0.001"/></geometry></collision></link>'
        '<joint name="j" type="revolute"><parent link="base"/><child link="finger"/><origin xyz="0 0 0.04"/>'
        '<axis xyz="0 1 0"/><limit lower="0" upper="1.5" effort="1" velocity="1"/></joint></robot>'
    )
    gripper = Gripper.from_urdf(urdf, palm_normal=(1.0, 0.0, 0.0), handprint_points=256, surface_points=128)
    assert gripper.link_names == ["base", "finger"]
    np.testing.assert_allclose(gripper.link_meshes["base"].extents, [0.02, 0.08, 0.08], atol=1e-9)
    np.testing.assert_allclose(gripper.link_meshes["finger"].extents, [0.016, 0.016, 0.04], atol=1e-9)
    np.testing.assert_allclose(gripper.link_meshes["finger"].bounds[:, 2], [0.0, 0.04], atol=1e-9)
    tip = gripper.link_poses(torch.tensor([[0.0]]))[0, 1, :3, 3]
    torch.testing.assert_close(tip, torch.tensor([0.0, 0.0, 0.04]))
    # The geometry hash follows the mesh files' content, not how they are triangulated once loaded.
    before = gripper.geometry_hash
    assert (
        Gripper.from_urdf(
            urdf, palm_normal=(1.0, 0.0, 0.0), handprint_points=256, surface_points=128
        ).geometry_hash
        == before
    )
    trimesh.creation.box(extents=(16.0, 16.0, 42.0)).export(meshes / "finger.obj")
    changed = Gripper.from_urdf(urdf, palm_normal=(1.0, 0.0, 0.0), handprint_points=256, surface_points=128)
    assert changed.geometry_hash != before


def test_geometry_hash_ignores_the_triangulation_of_primitives(tiny_hand_folder: Path, monkeypatch) -> None:
    # A newer trimesh or boolean engine may triangulate the same spheres, cylinders and unions
    # differently; the shipped workspaces and checkpoints must stay valid.
    before = Gripper.load(tiny_hand_folder)
    finer = trimesh.creation.icosphere
    monkeypatch.setattr(trimesh.creation, "icosphere", lambda **kw: finer(**{**kw, "subdivisions": 3}))
    after = Gripper.load(tiny_hand_folder)
    assert sum(len(m.faces) for m in after.link_meshes.values()) != sum(
        len(m.faces) for m in before.link_meshes.values()
    )
    assert after.geometry_hash == before.geometry_hash


@pytest.mark.parametrize("name", ["allegro", "barrett", "shadow"])
def test_shipped_palm_centre_is_at_the_front_of_the_open_hand(name: str) -> None:
    # Sampled palm poses put palm_center on the object's dilated hull: nothing of the open hand
    # near the palm axis may reach further forward, or every grasp starts inside the object; and
    # the hand may not stay far behind it either, or every grasp starts with the palm off the
    # object (docs/results/palm_session25.md).
    clearance, link = palm_clearance(Gripper.from_name(name))
    assert clearance <= 0.002, f"{link} reaches {1000 * clearance:.1f} mm in front of palm_center"
    assert clearance >= -0.001, f"{link} stays {-1000 * clearance:.1f} mm behind palm_center"


def test_collision_surface_covers_corners_and_edges(tiny_hand: Gripper) -> None:
    points = tiny_hand.collision_surface.points.cpu().numpy()
    owner = tiny_hand.collision_surface.link_index.cpu().numpy()
    assert len(points) > 2048  # the area samples plus the edge points
    for i, name in enumerate(tiny_hand.link_names):
        mesh = tiny_hand.link_meshes[name]
        mine = points[owner == i]
        assert len(mine) > 0
        if len(mesh.vertices) == 8:  # a box: every corner is a test point, every edge ≤ 3 mm apart
            corners = np.linalg.norm(mine[None] - mesh.vertices[:, None], axis=-1).min(1)
            assert corners.max() < 1e-6
            edge = np.linspace(mesh.vertices[0], mesh.vertices[0] + [0.0, 0.0, mesh.extents[2]], 50)
            assert np.linalg.norm(mine[None] - edge[:, None], axis=-1).min(1).max() < 0.0016
    # Drawn after the handprint: the handprint and the surface samples stay those of the models.
    assert len(tiny_hand.surface.points) == tiny_hand.config.surface_points


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_closing_directions_close_the_hand(name: str, load_gripper) -> None:
    g = load_gripper(name)
    raw = tomllib.loads((g.folder / "gripper.toml").read_text())
    assert set(raw["closing"]) == set(g.joint_names), "gripper.toml lists every optimised joint"
    # Moving every closing joint its way brings the handprint towards the palm's front: the
    # fingertips get closer to a point in front of the palm, as when a hand closes on an object.
    signs = torch.tensor([g.closing_directions[n] for n in g.joint_names], dtype=torch.float32)
    q0 = g.lower + 0.25 * (g.upper - g.lower)
    q1 = g.clamp_q(q0 + 0.3 * signs * (g.upper - g.lower))
    target = torch.tensor(g.config.palm_center) + 0.06 * torch.tensor(g.palm_normal, dtype=torch.float32)
    before, _ = g.handprint_at(q0[None])
    after, _ = g.handprint_at(q1[None])
    moved = (after[0] - before[0]).norm(dim=1) > 1e-4
    assert (after[0][moved] - target).norm(dim=1).mean() < (before[0][moved] - target).norm(dim=1).mean()
    assert sum(v != 0 for v in g.closing_directions.values()) >= len(g.joint_names) // 2


def test_closing_directions_of_the_tiny_hand_and_an_override(tiny_hand_folder: Path) -> None:
    g = Gripper.load(tiny_hand_folder)
    derived = derived_closing_directions(g)
    assert set(derived) == set(g.joint_names) and set(derived.values()) <= {-1, 0, 1}
    first = g.joint_names[0]
    text = (tiny_hand_folder / "gripper.toml").read_text()
    (tiny_hand_folder / "gripper.toml").write_text(
        text + f'\n[closing]\n"{first}" = {-derived[first] or 1}\n'
    )
    assert Gripper.load(tiny_hand_folder).closing_directions[first] == (-derived[first] or 1)
    (tiny_hand_folder / "gripper.toml").write_text(text + '\n[closing]\n"no_such_joint" = 1\n')
    with pytest.raises(GripperError, match="no_such_joint"):
        Gripper.load(tiny_hand_folder)
    (tiny_hand_folder / "gripper.toml").write_text(text + f'\n[closing]\n"{first}" = 2\n')
    with pytest.raises(GripperError, match=r"\+1, -1 or 0"):
        Gripper.load(tiny_hand_folder)


def test_grippers_root_is_settable(tmp_path: Path) -> None:
    import os
    import subprocess
    import sys

    env = {**os.environ, "GOAG_GRIPPERS_ROOT": str(tmp_path)}
    out = subprocess.run(
        [
            sys.executable,
            "-c",
            "import goag.hand.gripper as g; print(g.GRIPPERS_ROOT, g.available_grippers())",
        ],
        capture_output=True,
        text=True,
        env=env,
        check=True,
    )
    assert out.stdout.split() == [str(tmp_path.resolve()), "[]"]


def test_with_config_equals_a_fresh_load(tiny_hand: Gripper) -> None:
    cfg = replace(
        tiny_hand.config,
        name="other",
        palm_normal=(0.0, 0.0, 1.0),
        handprint_threshold=-0.5,
        palm_center=(0.01, 0.0, 0.0),
        closing={tiny_hand.joint_names[0]: 0},
    )
    swapped = tiny_hand.with_config(cfg)
    fresh = Gripper(cfg, tiny_hand.folder)
    assert swapped.name == "other" and swapped.config == cfg
    for mine, theirs in ((swapped.handprint, fresh.handprint), (swapped.surface, fresh.surface)):
        for a, b in zip(mine, theirs, strict=True):
            torch.testing.assert_close(a, b)
    assert swapped.geometry_hash == fresh.geometry_hash != tiny_hand.geometry_hash
    assert swapped.closing_directions == fresh.closing_directions
    # The gripper it was made from keeps its own config and samples.
    again = Gripper.load(tiny_hand.folder)
    torch.testing.assert_close(tiny_hand.handprint.points, again.handprint.points)
    assert tiny_hand.geometry_hash == again.geometry_hash


def test_with_config_refuses_what_needs_a_new_load(tiny_hand: Gripper) -> None:
    with pytest.raises(GripperError, match="cannot change ignored_links, open_pose"):
        tiny_hand.with_config(
            replace(tiny_hand.config, open_pose={tiny_hand.joint_names[0]: 0.1}, ignored_links=("palm",))
        )
    with pytest.raises(GripperError, match="closing names 'no_such_joint'"):
        tiny_hand.with_config(replace(tiny_hand.config, closing={"no_such_joint": 1}))
