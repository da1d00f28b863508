"""Ranking planned grasps by the contacts the closed hand really makes, without physics.

After closing, the links that touch the object are known: their collision points within ``touch``
of the surface (`touching_points`). The planner's own force-closure test on those points (one
barycentre per touching link, `GraspPlanner.check_force_closure`) says whether the grasp the hand
makes can resist any wrench, which the predicted contacts' test does not (the optimiser stops the
links centimetres from them; docs/results/closing_speed_session15.md has the split of physics
success by both tests). `rank_score` orders candidates: uncrossed fingers first (no link pair
cutting deeper than `SELF_PENETRATION_LIMIT` into another on the hand's collision hulls), then
realised force closure, then no penetration into the object above `PENETRATION_LIMIT` (measured
both ways), then the `opposition` of the touching links (whether
two of them push against each other: a closed grasp without it squeezes the object out, and on
hands whose closed grasps rarely have force closure, such as the Shadow, it is what tells the
candidates apart; docs/results/shadow_session22.md), and the number of touching links last.
"""

from __future__ import annotations

from typing import NamedTuple

import torch
from jaxtyping import Float
from torch import Tensor

from ..hand.gripper import Gripper
from .objects import GraspObject

__all__ = [
    "PENETRATION_LIMIT",
    "SELF_PENETRATION_LIMIT",
    "TouchingPoints",
    "opposition",
    "rank_score",
    "touching_points",
]

SELF_PENETRATION_LIMIT = 0.002
"""Penetration depth between two links [m] above which a grasp counts as having crossed fingers."""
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


@torch.no_grad()
def opposition(
    obj: GraspObject, T_object_palm: Float[Tensor, "B 4 4"], touching: TouchingPoints, num_links: int
) -> Tensor:
    """(B,) in [-1, 1]: the largest -n_a·n_b over pairs of touching links a ≠ b, n a link's mean
    outward normal of the object (its signed-distance gradient) at the link's touching points.
    1: two links push straight against each other; 0: at right angles; -1: fewer than two links
    touch. Per link, not per finger, so that it needs nothing but the gripper's links."""
    B = len(touching.points)
    T = T_object_palm.to(touching.points.device, touching.points.dtype)
    batch, point = touching.near.nonzero(as_tuple=True)
    x = touching.points[batch, point]
    _, gradient = obj.signed_distance_and_gradient(
        (x[:, None, :] @ T[batch, :3, :3].transpose(1, 2))[:, 0] + T[batch, :3, 3]
    )
    per_link = torch.zeros(B * num_links, 3, device=x.device, dtype=x.dtype)
    slot = batch * num_links + touching.links[batch, point]
    per_link.index_add_(0, slot, torch.nn.functional.normalize(gradient.to(x.dtype), dim=-1))
    per_link = per_link.reshape(B, num_links, 3)
    present = per_link.norm(dim=-1) > 0
    unit = torch.nn.functional.normalize(per_link, dim=-1)
    pair = present[:, :, None] & present[:, None, :]
    pair &= ~torch.eye(num_links, dtype=torch.bool, device=x.device)
    dots = -(unit @ unit.transpose(1, 2))
    return torch.where(pair, dots, torch.full_like(dots, -1.0)).flatten(1).amax(dim=1)


def rank_score(
    realised_force_closure: Tensor,
    self_penetration: Tensor,
    penetration: Tensor,
    opposed: Tensor,
    touching_links: Tensor,
    num_links: int,
) -> Tensor:
    """(B,) score, higher is better: 8 for uncrossed fingers, the deepest self-penetration (B,)
    [m] within `SELF_PENETRATION_LIMIT`; 4 for force closure of the realised contacts (B,) bool;
    2 for the deepest penetration into the object (B,) [m] within `PENETRATION_LIMIT`; up to 0.99
    for the `opposition` of the touching links ((B,) in [-1, 1]); and up to 0.01 for the share of
    links touching the object ((B,) counts over ``num_links``), so that each criterion outranks the
    next. A candidate with crossed fingers is returned only when all of its group cross."""
    return (
        8.0 * (self_penetration <= SELF_PENETRATION_LIMIT).float()
        + 4.0 * realised_force_closure.float()
        + 2.0 * (penetration <= PENETRATION_LIMIT).float()
        + 0.99 * (opposed.float() + 1.0) / 2.0
        + 0.01 * touching_links.float() / max(num_links, 1)
    )
