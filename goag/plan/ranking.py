"""Ranking planned grasps by the contacts the closed hand really makes, without physics.

After closing, the links that touch the object are known: their collision points within ``touch``
of the surface (`touching_points`). The planner's own force-closure test on those points (one
barycentre per touching link, `GraspPlanner.check_force_closure`) says whether the grasp the hand
makes can resist any wrench, which the predicted contacts' test does not (the optimiser stops the
links centimetres from them; docs/results/closing_speed_session15.md has the split of physics
success by both tests). `rank_score` orders candidates: realised force closure first, then a
valid hand (no self-penetration above `SELF_PENETRATION_LIMIT` and no penetration into the object
above `PENETRATION_LIMIT`, measured both ways), then more touching links.
"""

from __future__ import annotations

from typing import NamedTuple

import torch
from jaxtyping import Float
from torch import Tensor

from ..hand.gripper import Gripper
from .objects import GraspObject

__all__ = ["PENETRATION_LIMIT", "SELF_PENETRATION_LIMIT", "TouchingPoints", "rank_score", "touching_points"]

SELF_PENETRATION_LIMIT = 0.002
"""Self-penetration of a link pair [m] above which a grasp counts as having crossed fingers."""
PENETRATION_LIMIT = 0.002
"""Hand–object penetration [m] (either way, `goag.plan.closing.link_distances`) above which a
ranked grasp counts as entering the object: twice what closing presses in (``ClosingConfig.touch``)."""


class TouchingPoints(NamedTuple):
    """The hand's collision points at the planned joints, palm frame."""

    points: Tensor
    """(B, N, 3) collision points [m]."""
    near: Tensor
    """(B, N) bool: within ``touch`` of the object."""
    links: Tensor
    """(B, N) link index of each point."""


@torch.no_grad()
def touching_points(
    gripper: Gripper,
    obj: GraspObject,
    T_object_palm: Float[Tensor, "B 4 4"],
    q: Float[Tensor, "B D"],
    touch: float = 0.002,
) -> TouchingPoints:
    """The collision points (`Gripper.collision_surface`) at ``q`` and which lie within ``touch``
    [m] of the object (inside it included)."""
    q = gripper.check_q(q)
    T = T_object_palm.to(q.device, q.dtype)
    points = gripper.collision_surface_at(q)[0]
    near = obj.signed_distance(points @ T[:, :3, :3].transpose(1, 2) + T[:, None, :3, 3]) < touch
    return TouchingPoints(points, near, gripper.collision_surface.link_index.expand_as(near))


def rank_score(
    realised_force_closure: Tensor,
    self_penetration: Tensor,
    penetration: Tensor,
    touching_links: Tensor,
    num_links: int,
) -> Tensor:
    """(B,) score, higher is better: 4 for force closure of the realised contacts (B,) bool, 2 for
    a valid hand, its deepest self-penetration (B,) [m] within `SELF_PENETRATION_LIMIT` and its
    deepest penetration into the object (B,) [m] within `PENETRATION_LIMIT`, and the share of
    links touching the object ((B,) counts over ``num_links``), so that each criterion outranks the
    next."""
    valid = (self_penetration <= SELF_PENETRATION_LIMIT) & (penetration <= PENETRATION_LIMIT)
    return (
        4.0 * realised_force_closure.float()
        + 2.0 * valid.float()
        + touching_links.float() / max(num_links, 1)
    )
