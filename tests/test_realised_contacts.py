"""benchmarks/realised_contacts.py: the links that touch an object, as contacts on its surface."""

from __future__ import annotations

import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import torch
import trimesh

from goag.hand.gripper import Gripper
from goag.plan.objects import GraspObject

sys.path.insert(0, str(Path(__file__).parents[1] / "benchmarks"))
from realised_contacts import realised_contacts, touch_distances  # noqa: E402

RADIUS = 0.02


@pytest.fixture(scope="module")
def hand() -> Gripper:
    return Gripper.from_name("barrett")


@pytest.fixture(scope="module")
def ball() -> GraspObject:
    mesh = trimesh.creation.icosphere(subdivisions=3, radius=RADIUS)
    return GraspObject.from_mesh(mesh, name="ball", num_points=2048, cache_dir=None)


def _grasps(hand: Gripper, gap: float) -> SimpleNamespace:
    """The open hand with the ball (centred at the object origin) on the palm axis, ``gap`` beyond the
    outermost surface sample within 1 cm of that axis."""
    normal = np.asarray(hand.config.palm_normal, dtype=np.float64)
    normal /= np.linalg.norm(normal)
    q = hand.open_q[None]
    with torch.no_grad():
        x = hand.surface_at(q)[0][0].double().cpu().numpy()
    offset = x - np.asarray(hand.config.palm_center)
    height = offset @ normal
    near_axis = np.linalg.norm(offset - height[:, None] * normal, axis=1) < 0.01
    top = height[near_axis].max()
    centre = np.asarray(hand.config.palm_center) + normal * (top + gap + RADIUS)
    T = np.eye(4)
    T[:3, 3] = -centre  # x_object = x_palm - centre
    return SimpleNamespace(q=q.cpu().numpy(), T_object_palm=T[None])


def _contacts(hand: Gripper, ball: GraspObject, gap: float):
    x, phi = touch_distances(hand, _grasps(hand, gap), ball)  # type: ignore[arg-type]
    return realised_contacts(hand, ball, x, phi, touch=0.003)


def test_a_ball_against_the_palm_is_touched_on_its_surface(hand, ball):
    sets, counts = _contacts(hand, ball, gap=0.0005)
    assert counts[0] >= 1
    points, normals = sets[0]
    assert points.shape == normals.shape == (counts[0], 3)
    np.testing.assert_allclose(np.linalg.norm(points, axis=1), RADIUS, atol=1e-3)  # on the surface
    assert (np.einsum("ij,ij->i", points, normals) > 0).all()  # outward normals


def test_a_ball_far_from_the_hand_is_not_touched(hand, ball):
    sets, counts = _contacts(hand, ball, gap=0.3)
    assert counts[0] == 0 and sets[0][0].shape == (0, 3)
