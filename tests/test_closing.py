"""Closing the hand onto the object after the optimisation (goag.closing), on the tiny test hand."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import ClassVar

import numpy as np
import pytest
import torch
import trimesh

from goag.errors import GoagError
from goag.hand.gripper import Gripper
from goag.plan.closing import (
    CLOSERS,
    Closer,
    ClosingConfig,
    close_hand,
    closed_hand,
    link_distances,
    register_closer,
)
from goag.plan.objects import GraspObject
from goag.plan.planner import PlannerConfig
from goag.settings import settings_from_args


def _sphere(centre: tuple[float, float, float], radius: float) -> GraspObject:
    mesh = trimesh.creation.icosphere(subdivisions=3, radius=radius)
    mesh.apply_translation(centre)
    return GraspObject.from_mesh(mesh, name="sphere")


def _link_distances(gripper: Gripper, obj: GraspObject, q: torch.Tensor) -> np.ndarray:
    """(L,) per link at q (one grasp), from every point: the closest signed distance of its
    collision points to the object; for a link within 5 mm of it, the lower of that and of the
    object's collision points within 5 mm of its bounding sphere to its hull planes (capped at
    5 mm); the naive reference of `link_distances`."""
    template = gripper.collision_surface
    poses = gripper.link_poses(q)[0]
    pts = (poses[template.link_index, :3, :3] @ template.points[:, :, None]).squeeze(-1)
    pts = pts + poses[template.link_index, :3, 3]
    phi = obj.signed_distance(pts).numpy()
    owner = template.link_index.numpy()
    _, planes = gripper._collision_geometry
    centre, radius, _ = gripper.link_bounds
    x = torch.as_tensor(obj.collision_points, dtype=torch.float32)
    out = []
    for i in range(len(gripper.link_names)):
        hand = float(phi[owner == i].min())
        local = (x - poses[i, :3, 3]) @ poses[i, :3, :3]
        close = (local - centre[i]).norm(dim=1) <= radius[i] + 0.005
        if hand < 0.005 and close.any():
            inside = (local[close] @ planes[i, :, :3].T - planes[i, :, 3]).amax(dim=1).min()
            hand = min(hand, float(inside), 0.005)
        out.append(hand)
    return np.array(out)


EYE = torch.eye(4)[None]
# In front of the palm (+x), between the fingers' roots and their curled tips.
BALL = ((0.035, 0.0, 0.075), 0.022)


def test_each_digit_stops_at_first_touch(tiny_hand):
    obj = _sphere(*BALL)
    cfg = ClosingConfig()
    q0 = tiny_hand.open_q[None]
    closed = close_hand(tiny_hand, obj, EYE, q0, cfg)
    q = closed.q
    assert (q >= q0 - 1e-6).all(), "every tiny-hand joint closes upwards"
    distal = [
        tiny_hand.link_index(f"{d}_{part}") for d in ("finger1", "finger2") for part in ("distal", "tip")
    ]
    distances = link_distances(tiny_hand, obj, EYE, q)[0].numpy()
    # The two fingers reach the ball: each stops with a distal link within a coarse increment of it.
    for finger in ("finger1", "finger2"):
        links = [tiny_hand.link_index(f"{finger}_{p}") for p in ("proximal", "distal", "tip")]
        assert distances[links].min() < cfg.touch + 0.004, finger
    assert distances[distal].min() > cfg.touch - 0.0005
    assert float(closed.max_penetration[0]) < max(-cfg.touch, 0.0) + 0.0005
    # The thumb, on the side of the palm, never meets the ball and closes to its limits.
    thumb = [tiny_hand.joint_names.index(n) for n in ("thumb_j1", "thumb_j2")]
    assert torch.allclose(q[0, thumb], tiny_hand.upper[thumb])


def test_without_an_object_in_reach_every_closing_joint_reaches_its_limit(tiny_hand):
    far = _sphere((1.0, 0.0, 0.0), 0.02)
    q = close_hand(tiny_hand, far, EYE, tiny_hand.open_q[None]).q
    assert torch.allclose(q[0], tiny_hand.upper)


def test_touching_links_keep_their_joints_and_spread_joints_stay(tiny_hand_folder: Path):
    toml = tiny_hand_folder / "gripper.toml"
    toml.write_text(toml.read_text() + "\n[closing]\nthumb_j1 = 0\n")
    hand = Gripper.load(tiny_hand_folder)
    obj = _sphere(*BALL)
    first = close_hand(hand, obj, EYE, hand.open_q[None]).q
    again = close_hand(hand, obj, EYE, first).q
    # From a closed hand nothing moves by more than the last step of the first closing: each link
    # already touches (within the tolerance).
    step = float((hand.upper - hand.lower).max()) / 320
    assert torch.allclose(again, first, atol=2 * step + 1e-6)
    assert float(first[0, hand.joint_names.index("thumb_j1")]) == 0.0


def test_closing_as_a_type_keeps_the_links_it_does_not_admit_off_the_object(tiny_hand):
    """Issue 30: closing for a grasp type closes the joints that move its links; a finger it leaves
    out that touches the object (here both fingers closed on the ball first) opens to
    ``keep_off`` from it, while the admitted finger closes onto it."""
    obj = _sphere(*BALL)
    cfg = ClosingConfig()
    wrapped = close_hand(tiny_hand, obj, EYE, tiny_hand.open_q[None], cfg).q
    names = tiny_hand.joint_names
    finger2 = [i for i, n in enumerate(names) if n.startswith("finger2")]
    assert finger2, names

    def links(finger: str) -> list[int]:
        return [tiny_hand.link_index(f"{finger}_{p}") for p in ("proximal", "distal", "tip")]

    admitted = torch.ones(1, len(tiny_hand.link_names), dtype=torch.bool)
    admitted[0, links("finger2")] = False
    before = link_distances(tiny_hand, obj, EYE, wrapped)[0].numpy()
    assert before[links("finger2")].min() < 0.002, "finger2 starts on the ball"
    typed = close_hand(tiny_hand, obj, EYE, wrapped, cfg, admitted).q
    after = link_distances(tiny_hand, obj, EYE, typed)[0].numpy()
    assert after[links("finger2")].min() >= cfg.keep_off - 1e-4
    assert (typed[0, finger2] < wrapped[0, finger2] + 1e-6).all(), "finger2 opened, never closed"
    assert after[links("finger1")].min() < cfg.touch + 0.004, "finger1 still closes onto the ball"
    # Without keep_off the left-out finger only backs out of the object, so it stays on it.
    touching = close_hand(tiny_hand, obj, EYE, wrapped, dataclasses.replace(cfg, keep_off=0.0), admitted).q
    assert link_distances(tiny_hand, obj, EYE, touching)[0].numpy()[links("finger2")].min() < 0.002


def test_a_fingertip_type_closes_its_distal_links_and_stops_the_proximal_ones_short(tiny_hand):
    """A type admitting only the distal links and tips: the proximal phalanges stop ``keep_off``
    from the object while the distal joints close on."""
    obj = _sphere(*BALL)
    cfg = ClosingConfig()
    q0 = tiny_hand.open_q[None]
    admitted = torch.zeros(1, len(tiny_hand.link_names), dtype=torch.bool)
    for finger in ("finger1", "finger2"):
        for part in ("distal", "tip"):
            admitted[0, tiny_hand.link_index(f"{finger}_{part}")] = True
    q = close_hand(tiny_hand, obj, EYE, q0, cfg, admitted).q
    distances = link_distances(tiny_hand, obj, EYE, q)[0].numpy()
    proximal = [tiny_hand.link_index(f"{f}_proximal") for f in ("finger1", "finger2")]
    assert distances[proximal].min() >= cfg.keep_off - 1e-4
    assert distances[admitted[0].numpy()].min() < cfg.touch + 0.004


def test_a_batch_closes_like_single_grasps(tiny_hand):
    obj = _sphere(*BALL)
    q0 = torch.stack([tiny_hand.open_q, tiny_hand.open_q + 0.2])
    both = close_hand(tiny_hand, obj, EYE.expand(2, 4, 4), q0).q
    for b in range(2):
        alone = close_hand(tiny_hand, obj, EYE, q0[b : b + 1]).q
        assert torch.allclose(both[b], alone[0])


def test_bad_settings_and_shapes_are_refused(tiny_hand):
    with pytest.raises(GoagError, match="max_steps"):
        ClosingConfig(max_steps=0)
    with pytest.raises(GoagError, match="tolerance"):
        ClosingConfig(tolerance=0.0)
    with pytest.raises(GoagError, match="touch"):
        ClosingConfig(touch=-0.01)
    with pytest.raises(GoagError, match="T_object_palm"):
        close_hand(tiny_hand, _sphere(*BALL), torch.eye(4)[None].expand(2, 4, 4), tiny_hand.open_q[None])


def test_planner_setting_turns_closing_off_and_tunes_it():
    assert PlannerConfig().closing == ClosingConfig()
    assert settings_from_args(PlannerConfig, ["closing:none"]).closing is None
    tuned = settings_from_args(PlannerConfig, ["--closing.touch", "0.002"])
    assert tuned.closing == ClosingConfig(touch=0.002)


def test_a_closer_registered_in_one_place_is_chosen_by_name(tiny_hand):
    @register_closer
    @dataclasses.dataclass(frozen=True)
    class Opening(Closer):
        """Opens the hand: a closer easy to recognise."""

        name: ClassVar[str] = "opening"

        def close(self, gripper, obj, T_object_palm, q, links=None):
            return closed_hand(None, gripper, obj, T_object_palm, gripper.open_q.expand_as(q))

    try:
        assert CLOSERS["opening"] is Opening
        cfg = settings_from_args(PlannerConfig, ["closing:opening"])
        assert cfg.closing == Opening()
        q = tiny_hand.sample_q(2, torch.Generator().manual_seed(0))
        closed = closed_hand(cfg.closing, tiny_hand, _sphere(*BALL), EYE.expand(2, 4, 4), q)
        assert torch.equal(closed.q, tiny_hand.open_q.expand_as(q)) and (closed.evaluations == 0).all()
    finally:
        del CLOSERS["opening"]


def test_a_link_inside_the_object_backs_out_before_closing(tiny_hand):
    obj = _sphere(*BALL)
    cfg = ClosingConfig()
    closed = close_hand(tiny_hand, obj, EYE, tiny_hand.open_q[None], cfg).q
    # Push finger1 0.2 rad past its touching pose, into the ball.
    f1 = [tiny_hand.joint_names.index(n) for n in ("finger1_j1", "finger1_j2")]
    deep = closed.clone()
    deep[0, f1] += 0.2
    finger1 = [tiny_hand.link_index(f"finger1_{p}") for p in ("proximal", "distal", "tip")]
    assert link_distances(tiny_hand, obj, EYE, deep)[0, finger1].min() < -0.003
    again = close_hand(tiny_hand, obj, EYE, deep, cfg)
    # Backed out, then pressed onto the surface again like a finger that closed from outside.
    assert link_distances(tiny_hand, obj, EYE, again.q)[0, finger1].min() > cfg.touch - 0.0005
    assert float(again.max_penetration[0]) < max(-cfg.touch, 0.0) + 0.0005
    kept = close_hand(tiny_hand, obj, EYE, deep, ClosingConfig(release_steps=0))
    assert float(kept.max_penetration[0]) > 0.003


def test_link_distances_match_every_point(tiny_hand):
    obj = _sphere(*BALL)
    q = tiny_hand.sample_q(6, torch.Generator().manual_seed(3))
    fast = link_distances(tiny_hand, obj, EYE.expand(6, 4, 4), q).numpy()
    for b in range(6):
        np.testing.assert_allclose(fast[b], _link_distances(tiny_hand, obj, q[b : b + 1]), atol=1e-6)
    assert (fast < 0).any(), "some sampled links enter the ball: the test covers inside points"


def test_closing_takes_a_handful_of_evaluations(tiny_hand):
    closed = close_hand(tiny_hand, _sphere(*BALL), EYE, tiny_hand.open_q[None])
    assert int(closed.evaluations[0]) <= 20


def test_fingers_do_not_pass_through_a_thin_wall(tiny_hand):
    # A 6 mm plate across the fingers' path, in front of the palm: closing stops on it.
    wall = trimesh.creation.box(extents=(0.006, 0.2, 0.2))
    wall.apply_translation((0.03, 0.0, 0.1))
    obj = GraspObject.from_mesh(wall, name="wall")
    q = close_hand(tiny_hand, obj, EYE, tiny_hand.open_q[None]).q
    tips = [tiny_hand.link_index(f"{f}_tip") for f in ("finger1", "finger2")]
    poses = tiny_hand.link_poses(q)[0]
    assert (poses[tips, 0, 3] < 0.03).all(), "the fingertips stay on the palm side of the plate"
    assert float(link_distances(tiny_hand, obj, EYE, q).min()) > ClosingConfig().touch - 1e-4


def test_a_thin_plate_edge_does_not_enter_a_finger(tiny_hand):
    # A 2 mm plate edge-on in front of the fingers' distal links: its edge passes between the
    # fingers' collision points (3 mm apart along their edges). Measured the one way only (hand
    # points in the object), the closing let the edge 2.8 mm into a distal link; MuJoCo, which
    # collides the link's hull with the plate, reports that depth as the grasp's penetration.
    plate = trimesh.creation.box(extents=(0.07, 0.2, 0.002))
    plate.apply_translation((0.047, 0.0, 0.09))
    obj = GraspObject.from_mesh(plate, name="plate", cache_dir=None)
    cfg = ClosingConfig()
    closed = close_hand(tiny_hand, obj, EYE, tiny_hand.open_q[None], cfg)
    distances = link_distances(tiny_hand, obj, EYE, closed.q)[0]
    fingers = [tiny_hand.link_index(f"{f}_{p}") for f in ("finger1", "finger2") for p in ("distal", "tip")]
    assert float(distances[fingers].min()) > cfg.touch - 0.0003, "no link deeper than touch, both ways"
    assert float(distances[fingers].min()) < cfg.touch + 0.002, "the fingers did close onto the edge"
    assert float(closed.max_penetration[0]) == pytest.approx(-float(distances.min()), abs=1e-6)
