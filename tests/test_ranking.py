"""goag.plan.ranking: the hand's collision points within touch of an object (`touching_points`) and
whether the touching links push against each other (`opposition`)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import trimesh

from goag.hand.gripper import Gripper
from goag.plan.objects import GraspObject
from goag.plan.ranking import TouchingPoints, opposition, touching_points

RADIUS = 0.02
TOUCH = 0.003


@pytest.fixture(scope="module")
def hand() -> Gripper:
    return Gripper.from_name("barrett")


@pytest.fixture(scope="module")
def ball() -> GraspObject:
    mesh = trimesh.creation.icosphere(subdivisions=3, radius=RADIUS)
    return GraspObject.from_mesh(mesh, name="ball", num_points=2048, cache_dir=None)


def _ball_on_palm_axis(hand: Gripper, gap: float) -> tuple[torch.Tensor, torch.Tensor]:
    """T_object_palm (1, 4, 4) and q (1, D): the open hand with the ball (centred at the object
    origin) on the palm axis, ``gap`` beyond the outermost collision point within 1 cm of that axis."""
    normal = np.asarray(hand.config.palm_normal, dtype=np.float64)
    normal /= np.linalg.norm(normal)
    q = hand.open_q[None]
    x = hand.collision_surface_at(q)[0][0].double().cpu().numpy()
    offset = x - np.asarray(hand.config.palm_center)
    height = offset @ normal
    near_axis = np.linalg.norm(offset - height[:, None] * normal, axis=1) < 0.01
    centre = np.asarray(hand.config.palm_center) + normal * (height[near_axis].max() + gap + RADIUS)
    T = torch.eye(4)[None]
    T[0, :3, 3] = torch.as_tensor(-centre)  # x_object = x_palm - centre
    return T, q


def _distance_from_centre(touching, T: torch.Tensor) -> np.ndarray:
    x = touching.points[0] @ T[0, :3, :3].T + T[0, :3, 3]
    return x.norm(dim=1).cpu().numpy()


def test_a_ball_against_the_palm_is_touched_by_the_points_within_touch(hand, ball):
    T, q = _ball_on_palm_axis(hand, gap=0.0005)
    touching = touching_points(hand, ball, T, q, touch=TOUCH)
    near = touching.near[0].cpu().numpy()
    assert near.shape == (len(hand.collision_surface.link_index),) and near.sum() >= 1
    r = _distance_from_centre(touching, T)
    # The field is a grid of the mesh's signed distance: allow 1 mm either way.
    assert (r[near] < RADIUS + TOUCH + 0.001).all()
    assert (r[~near] > RADIUS + TOUCH - 0.001).all()
    assert torch.equal(touching.links[0], hand.collision_surface.link_index)


def test_a_ball_far_from_the_hand_is_not_touched(hand, ball):
    T, q = _ball_on_palm_axis(hand, gap=0.3)
    assert not touching_points(hand, ball, T, q, touch=TOUCH).near.any()


def _touching_on_ball(directions: list[list[float]], links: list[int]) -> TouchingPoints:
    """One grasp touching the ball at ``RADIUS`` along each direction, by the given links; one
    point far from the ball, not touching, on link 0."""
    d = torch.tensor(directions + [[1.0, 0.0, 0.0]])
    points = torch.nn.functional.normalize(d, dim=1) * RADIUS
    points[-1] *= 10
    near = torch.ones(len(points), dtype=torch.bool)
    near[-1] = False
    return TouchingPoints(points[None], near[None], torch.tensor(links + [0])[None])


@pytest.mark.parametrize(
    ("directions", "links", "expected"),
    [
        ([[1, 0, 0], [-1, 0, 0]], [0, 1], 1.0),  # two links pushing against each other
        ([[1, 0, 0], [0, 1, 0]], [0, 1], 0.0),  # at right angles
        ([[1, 0, 0], [1, 0.2, 0]], [0, 1], -0.98),  # side by side
        ([[1, 0, 0], [-1, 0, 0]], [2, 2], -1.0),  # one link on both sides: no pair of links
        # link 2 by its mean normal, 45° off opposing link 0 (its point at -x alone would give 1)
        ([[1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, 0, 1]], [0, 1, 2, 2], 0.7071),
    ],
)
def test_opposition_is_the_most_opposed_pair_of_touching_links(ball, directions, links, expected):
    touching = _touching_on_ball(directions, links)
    value = opposition(ball, torch.eye(4)[None], touching, num_links=3)
    assert value.shape == (1,)
    assert value.item() == pytest.approx(expected, abs=0.05)


def test_opposition_is_measured_in_the_object_frame(ball):
    # The same contacts given in a palm frame turned and shifted from the object's: unchanged.
    touching = _touching_on_ball([[1, 0, 0], [-1, 0, 0], [0, 1, 0]], [0, 1, 2])
    T = torch.eye(4)[None]
    T[0, :3, :3] = torch.tensor([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    T[0, :3, 3] = torch.tensor([0.05, -0.02, 0.1])
    in_palm = (touching.points - T[:, None, :3, 3]) @ T[0, :3, :3]  # x_palm = Rᵀ(x_object - t)
    moved = TouchingPoints(in_palm, touching.near, touching.links)
    assert opposition(ball, T, moved, 3).item() == pytest.approx(1.0, abs=0.05)
    assert opposition(ball, torch.eye(4)[None], moved, 3).item() < 0.5  # the frame matters
    nobody = TouchingPoints(touching.points, torch.zeros_like(touching.near), touching.links)
    assert opposition(ball, torch.eye(4)[None], nobody, 3).item() == -1.0
