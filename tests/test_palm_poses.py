"""Tests of goag.plan.palm_poses: sampling on the dilated hull, building and validating palm poses."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
import trimesh

from goag.plan.objects import GraspObject
from goag.plan.palm_poses import PalmPoseError, palm_pose_from, sample_palm_poses, validate_palm_poses
from goag.plan.sdf import SdfGridConfig

HALF = np.array([0.03, 0.02, 0.04])
PALM_NORMAL = np.array([0.0, 0.0, 1.0])


@pytest.fixture(scope="module")
def box() -> GraspObject:
    return GraspObject.from_mesh(
        trimesh.creation.box(extents=2 * HALF), cache_dir=None, sdf=SdfGridConfig(resolution=8)
    )


@pytest.fixture(scope="module")
def sphere_cloud() -> GraspObject:
    points = trimesh.sample.sample_surface(trimesh.creation.icosphere(3, radius=0.05), 2000, seed=0)[0]
    return GraspObject.from_point_cloud(points + [0.1, 0.0, -0.2])


def assert_rigid(poses: torch.Tensor) -> None:
    rotation = poses[:, :3, :3].double()
    identity = torch.eye(3, dtype=torch.float64).expand_as(rotation)
    torch.testing.assert_close(rotation.transpose(1, 2) @ rotation, identity, atol=1e-5, rtol=0)
    torch.testing.assert_close(torch.linalg.det(rotation), torch.ones(len(poses), dtype=torch.float64))
    torch.testing.assert_close(poses[:, 3], torch.tensor([0.0, 0.0, 0.0, 1.0]).expand(len(poses), 4))


@pytest.mark.parametrize("palm_normal", [PALM_NORMAL, np.array([1.0, 0.0, 0.0]), np.array([0.3, -2.0, 0.5])])
def test_box_poses_sit_on_the_dilated_faces_and_face_them(box: GraspObject, palm_normal: np.ndarray) -> None:
    poses = sample_palm_poses(box, 500, palm_normal=palm_normal, dilation=1.1, seed=1)
    assert poses.shape == (500, 4, 4) and poses.dtype == torch.float32
    assert_rigid(poses)
    positions = poses[:, :3, 3].double().numpy()
    dilated = 1.1 * HALF
    # On the dilated box: inside its closed extent and on one of its faces.
    assert np.all(np.abs(positions) <= dilated + 1e-6)
    on_face = np.isclose(np.abs(positions), dilated, atol=1e-6)
    assert np.all(on_face.sum(axis=1) >= 1)
    # The palm normal is mapped onto minus the outward normal of a face the point lies on.
    facing = poses[:, :3, :3].double().numpy() @ (palm_normal / np.linalg.norm(palm_normal))
    rows, axis = np.arange(len(positions)), np.argmax(np.abs(facing), axis=1)
    assert np.all(on_face[rows, axis])
    outward = np.zeros_like(positions)
    outward[rows, axis] = np.sign(positions[rows, axis])
    np.testing.assert_allclose(facing, -outward, atol=1e-5)


def test_positions_are_uniform_by_area(box: GraspObject) -> None:
    poses = sample_palm_poses(box, 6000, palm_normal=PALM_NORMAL, dilation=1.1, seed=2)
    positions = poses[:, :3, 3].double().numpy()
    axis = np.argmax(np.abs(positions) / (1.1 * HALF), axis=1)
    sizes = 2 * HALF
    areas = np.array([sizes[1] * sizes[2], sizes[0] * sizes[2], sizes[0] * sizes[1]])
    np.testing.assert_allclose(np.bincount(axis, minlength=3) / 6000, areas / areas.sum(), atol=0.03)


def test_point_cloud_poses_face_the_centre(sphere_cloud: GraspObject) -> None:
    centre = np.array([0.1, 0.0, -0.2])
    for dilation in (1.0, 1.1, 1.5):
        poses = sample_palm_poses(sphere_cloud, 200, palm_normal=PALM_NORMAL, dilation=dilation, seed=3)
        assert_rigid(poses)
        offsets = poses[:, :3, 3].double().numpy() - centre
        radius = np.linalg.norm(offsets, axis=1)
        # The hull of a sampled sphere is a polytope slightly inside it.
        assert np.all(radius <= dilation * 0.0501) and np.all(radius > dilation * 0.045)
        facing = poses[:, :3, 2].double().numpy()
        cosine = np.einsum("pi,pi->p", facing, -offsets / radius[:, None])
        assert np.all(cosine > 0.95)


def test_sampling_is_deterministic_for_a_seed(box: GraspObject) -> None:
    a = sample_palm_poses(box, 50, palm_normal=PALM_NORMAL, seed=7)
    b = sample_palm_poses(box, 50, palm_normal=PALM_NORMAL, seed=7)
    c = sample_palm_poses(box, 50, palm_normal=PALM_NORMAL, seed=8)
    torch.testing.assert_close(a, b, rtol=0, atol=0)
    assert not torch.allclose(a, c)
    assert sample_palm_poses(box, 0, palm_normal=PALM_NORMAL).shape == (0, 4, 4)


def test_given_roll_turns_about_the_approach(box: GraspObject) -> None:
    zero = sample_palm_poses(box, 20, palm_normal=PALM_NORMAL, seed=4, roll=0.0)
    turned = sample_palm_poses(box, 20, palm_normal=PALM_NORMAL, seed=4, roll=np.full(20, math.pi / 2))
    torch.testing.assert_close(zero[:, :3, 3], turned[:, :3, 3])
    torch.testing.assert_close(zero[:, :3, 2], turned[:, :3, 2], atol=1e-6, rtol=0)
    # A quarter turn about the approach a = z_palm maps the palm x axis to the palm y axis.
    torch.testing.assert_close(turned[:, :3, 0], zero[:, :3, 1], atol=1e-6, rtol=0)
    with pytest.raises(ValueError, match="roll"):
        sample_palm_poses(box, 20, palm_normal=PALM_NORMAL, roll=np.zeros(3))


def test_palm_pose_from_maps_palm_normal_onto_approach() -> None:
    rng = np.random.default_rng(0)
    position = torch.from_numpy(rng.normal(size=(64, 3)))
    approach = torch.from_numpy(rng.normal(size=(64, 3)))
    roll = torch.from_numpy(rng.uniform(-math.pi, math.pi, 64))
    palm_normal = np.array([0.0, -1.0, 0.0])
    poses = palm_pose_from(position, approach, roll, palm_normal=palm_normal)
    assert poses.shape == (64, 4, 4) and poses.dtype == torch.float64
    assert_rigid(poses.float())
    unit = approach / approach.norm(dim=1, keepdim=True)
    torch.testing.assert_close(poses[:, :3, :3] @ torch.from_numpy(palm_normal), unit)
    torch.testing.assert_close(poses[:, :3, 3], position)
    looped = torch.stack(
        [palm_pose_from(position[i], approach[i], roll[i], palm_normal=palm_normal) for i in range(64)]
    )
    torch.testing.assert_close(poses, looped)


@pytest.mark.parametrize("approach", [[0.0, 0.0, 1.0], [0.0, 0.0, -1.0], [1e-12, 0.0, -1.0]])
def test_palm_pose_from_handles_parallel_and_opposite_approaches(approach: list[float]) -> None:
    pose = palm_pose_from([0.0, 0.1, 0.2], approach, 0.3, palm_normal=PALM_NORMAL)
    assert_rigid(pose[None])
    expected = torch.tensor(approach, dtype=torch.float32)
    torch.testing.assert_close(pose[:3, 2], expected / expected.norm(), atol=1e-6, rtol=0)
    with pytest.raises(ValueError, match="non-zero"):
        palm_pose_from([0.0, 0.0, 0.0], [0.0, 0.0, 0.0], palm_normal=PALM_NORMAL)


def test_validate_palm_poses_accepts_rigid_poses(box: GraspObject) -> None:
    poses = sample_palm_poses(box, 5, palm_normal=PALM_NORMAL)
    torch.testing.assert_close(validate_palm_poses(poses), poses)
    single = validate_palm_poses(np.eye(4))
    assert single.shape == (1, 4, 4) and single.dtype == torch.float32


def _bad(edit) -> np.ndarray:
    poses = np.tile(np.eye(4), (3, 1, 1))
    edit(poses)
    return poses


@pytest.mark.parametrize(
    ("poses", "message"),
    [
        (np.eye(3), r"shape \(4, 4\) or \(n, 4, 4\)"),
        (np.zeros((2, 4, 3)), "shape"),
        (_bad(lambda T: T.__setitem__((1, 0, 3), np.nan)), "pose 1 has NaN"),
        (_bad(lambda T: T.__setitem__((2, 0, 0), 2.0)), "pose 2 rotation is not orthonormal"),
        (_bad(lambda T: T.__setitem__((0, 2, 2), -1.0)), "pose 0 rotation has determinant -1"),
        (_bad(lambda T: T.__setitem__((1, 3, 0), 0.5)), r"pose 1 last row is not \[0, 0, 0, 1\]"),
        (np.array([[[True] * 4] * 4]), "real numbers"),
    ],
)
def test_validate_palm_poses_rejects_bad_poses(poses: np.ndarray, message: str) -> None:
    with pytest.raises(PalmPoseError, match=message):
        validate_palm_poses(poses)


def test_flat_objects_get_poses_on_both_sides() -> None:
    rng = np.random.default_rng(0)
    sheet = GraspObject.from_point_cloud(np.c_[rng.uniform(-0.05, 0.05, (300, 2)), np.zeros(300)])
    poses = sample_palm_poses(sheet, 100, palm_normal=PALM_NORMAL, seed=0)
    assert_rigid(poses)
    facing_z = poses[:, 2, 2].numpy()
    assert np.all(np.abs(np.abs(facing_z) - 1) < 1e-5) and (facing_z > 0).any() and (facing_z < 0).any()
