"""Bounds on the collision points (goag.hand.motion_bounds): clusters and joint reach."""

from __future__ import annotations

import pytest
import torch
import trimesh

from goag.hand.gripper import Gripper
from goag.hand.motion_bounds import cluster_points
from goag.plan.objects import GraspObject


def test_clusters_partition_the_points_within_their_spheres(tiny_hand: Gripper):
    surface = tiny_hand.collision_surface
    clusters = cluster_points(surface.points, surface.link_index, size=16)
    assert clusters.points.shape[1] == 16
    # Every point is in some cluster of its own link, inside that cluster's sphere.
    distance = (clusters.points - clusters.centre[:, None]).norm(dim=2)
    assert (distance <= clusters.radius[:, None]).all()
    for i, (point, link) in enumerate(zip(surface.points, surface.link_index, strict=True)):
        mine = clusters.points[clusters.link == link]
        assert (mine == point).all(dim=2).any(), i
    assert len(clusters.link) >= len(surface.points) / 16
    with pytest.raises(ValueError, match="size"):
        cluster_points(surface.points, surface.link_index, size=0)


def test_a_cluster_bound_is_below_its_points_distances(tiny_hand: Gripper):
    # A ball whose distance grid covers the whole hand: beyond its grid a distance is only
    # approximate (`goag.plan.sdf`), so the bound is checked where the distance is a distance.
    mesh = trimesh.creation.icosphere(subdivisions=3, radius=0.12)
    mesh.apply_translation((0.12, 0.0, 0.05))
    obj = GraspObject.from_mesh(mesh, name="ball")
    clusters = tiny_hand.collision_clusters
    for q in tiny_hand.sample_q(4, torch.Generator().manual_seed(0)):
        poses = tiny_hand.link_poses(q[None])[0][clusters.link]
        centre = (poses[:, :3, :3] @ clusters.centre[:, :, None]).squeeze(-1) + poses[:, :3, 3]
        points = clusters.points @ poses[:, :3, :3].transpose(1, 2) + poses[:, None, :3, 3]
        bound = obj.signed_distance(centre) - clusters.radius
        assert (bound <= obj.signed_distance(points).amin(dim=1) + 2e-4).all()


@pytest.mark.parametrize("name", ["tiny", "allegro", "barrett", "shadow"])
def test_no_point_moves_faster_than_its_joint_reach(name: str, tiny_hand: Gripper):
    gripper = tiny_hand if name == "tiny" else Gripper.from_name(name)
    reach = gripper.joint_reach
    q = gripper.sample_q(64, torch.Generator().manual_seed(1))
    owner = gripper.collision_surface.link_index
    with torch.no_grad():
        base = gripper.collision_surface_at(q)[0]
        for d in range(gripper.num_joints):
            dq = torch.zeros_like(q)
            dq[:, d] = 1e-3
            moved = gripper.collision_surface_at(q - dq)[0]  # q − dq stays within the limits more often
            speed = (moved - base).norm(dim=2) / 1e-3
            inside = (q[:, d] - 1e-3 >= gripper.lower[d])[:, None]
            assert (torch.where(inside, speed, 0.0) <= reach[d, owner] * 1.01 + 1e-6).all(), (
                gripper.joint_names[d]
            )
