"""Closing the hand onto the object after the joint optimisation.

The optimiser moves only the links that carry predicted contacts; a finger without one stays at the
open pose, and a finger whose contacts lie a little off the surface stops short of it. Closing moves
every closing joint (`Gripper.closing_directions`) from Q* towards its closing limit in small
increments, the way a hand controller closes until contact: a joint stops as soon as a link it moves
touches the object or another link, so a proximal joint stops at its phalanx's contact while the
distal joints go on wrapping. Spread joints (direction 0) keep their value. A coarse pass moves one
``1 / coarse_steps`` of each joint's range per increment, a fine pass then advances the stopped
joints in eighths of that, so each link stops within a fine increment of first touch.

Before closing, links that Q* leaves inside the object back out: the joints that move them open in
fine increments until they are out. The optimiser trades reaching contacts that lie inside the
object against entering it, and its penetration term sees only area samples, so a box-shaped
phalanx can end millimetres deep; closing then presses it back onto the surface like the others.

Touch is tested on the links' collision points (`Gripper.collision_surface`: area samples plus
edges and corners), so box-shaped links do not enter the object between samples; self-contact on
the gripper's self-collision pairs (`Gripper.pair_penetration`), counting only what the closing adds.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import torch
from jaxtyping import Float
from torch import Tensor

from ..errors import GoagError
from ..hand.gripper import Gripper
from .objects import GraspObject

__all__ = ["ClosedHand", "ClosingConfig", "close_hand"]


@dataclass(frozen=True)
class ClosingConfig:
    """Settings of `close_hand`."""

    touch: float = -0.001
    """A link touches the object when a collision point is closer than this to its surface [m];
    negative (the default): when it is this deep inside, so that a hand held at the planned joints
    presses on the object (measured in docs/results/closing.md)."""
    coarse_steps: int = 40
    """Increments of the coarse pass: each moves a joint by this fraction of its range."""
    fine_steps: int = 8
    """Increments of the fine pass, each an eighth of a coarse one, from where the joints stopped."""
    release_steps: int = 48
    """Fine increments a joint may open before closing while a link it moves is inside the object
    (0: links inside stay where Q* left them)."""
    self_contact: float = 0.001
    """Self-penetration a closing increment may add to a pair of links before both stop [m]."""

    def __post_init__(self) -> None:
        if not -0.005 <= self.touch <= 0.01:
            raise GoagError(f"ClosingConfig: touch must be in [-0.005, 0.01] m, got {self.touch}")
        if not self.self_contact >= 0:
            raise GoagError(f"ClosingConfig: self_contact must be >= 0 [m], got {self.self_contact}")
        if self.coarse_steps < 1 or self.fine_steps < 0 or self.release_steps < 0:
            raise GoagError(
                f"ClosingConfig: coarse_steps must be >= 1, fine_steps and release_steps >= 0, got "
                f"{self.coarse_steps}, {self.fine_steps}, {self.release_steps}"
            )


class ClosedHand(NamedTuple):
    q: Tensor
    """(B, D) joint values after closing."""
    max_penetration: Tensor
    """(B,) deepest penetration of a collision point into the object at ``q`` [m]."""


@torch.no_grad()
def close_hand(
    gripper: Gripper,
    obj: GraspObject,
    T_object_palm: Float[Tensor, "B 4 4"],
    q: Float[Tensor, "B D"],
    cfg: ClosingConfig = ClosingConfig(),
) -> ClosedHand:
    """Every closing joint advanced from ``q`` (B, D) until a link it moves touches the object or
    another link (or the joint reaches its closing limit)."""
    q = gripper.check_q(q).clone()
    B, D = q.shape
    if T_object_palm.shape != (B, 4, 4):
        raise GoagError(f"close_hand: T_object_palm must be ({B}, 4, 4), got {tuple(T_object_palm.shape)}")
    sign = torch.tensor(
        [gripper.closing_directions[name] for name in gripper.joint_names], dtype=q.dtype, device=q.device
    )
    moved_by = gripper.joint_link_moves.float().T  # (L, D): which joints move each link
    template = gripper.collision_surface
    pairs = gripper.collision_pairs
    pair_links = torch.tensor(pairs, dtype=torch.long, device=q.device).reshape(-1, 2)
    R, t = T_object_palm[:, :3, :3], T_object_palm[:, :3, 3]

    def distance(values: Tensor, rows: Tensor) -> Tensor:
        """(b, N) signed distance of the collision points at ``values`` (b, D) of grasps ``rows``."""
        points = gripper.collision_surface_at(values)[0]
        return obj.signed_distance(points @ R[rows].transpose(1, 2) + t[rows, None])

    def closest(values: Tensor, rows: Tensor) -> Tensor:
        """(b, L) signed distance of each link's closest collision point, grasps ``rows``."""
        phi = distance(values, rows)
        out = phi.new_full((len(rows), len(gripper.link_names)), torch.inf)
        return out.scatter_reduce_(1, template.link_index.expand(len(rows), -1), phi, "amin")

    def touching(values: Tensor, rows: Tensor, self_base: Tensor | None) -> Tensor:
        """(B, L) bool: links of grasps ``rows`` at ``values`` (one row each) within ``cfg.touch``
        of the object or newly in self-contact; the other grasps' rows are False. Only the grasps
        still closing are tested: each grasp's test depends on its own values alone."""
        near = closest(values, rows) < cfg.touch
        if self_base is not None:
            grown = gripper.pair_penetration(values, pairs) > self_base[rows] + cfg.self_contact
            b, p = grown.nonzero(as_tuple=True)
            pair = pair_links[p]
            near[b, pair[:, 0]] = True
            near[b, pair[:, 1]] = True
        out = torch.zeros(B, len(gripper.link_names), dtype=torch.bool, device=q.device)
        out[rows] = near
        return out

    span = gripper.upper - gripper.lower
    fine = 0.125 / cfg.coarse_steps
    every = torch.arange(B, device=q.device)
    rows = every
    for _ in range(cfg.release_steps):
        opening = (sign != 0) & ((closest(q[rows], rows) < 0.0).float() @ moved_by > 0)
        inside = opening.any(dim=1)
        if not inside.any():
            break
        rows, opening = rows[inside], opening[inside]
        q[rows] = gripper.clamp_q(q[rows] - opening * sign * fine * span)
    self_base = gripper.pair_penetration(q, pairs).clamp(min=0.0) if pairs else None
    active = (sign != 0).expand(B, D).clone()
    # Links already touching at Q* hold their joints from the start.
    active &= ~((touching(q, every, self_base).float() @ moved_by) > 0)
    for fraction, steps in ((1.0 / cfg.coarse_steps, cfg.coarse_steps), (fine, cfg.fine_steps)):
        stopped_by_touch = torch.zeros_like(active)
        for _ in range(steps):
            if not active.any():
                break
            trial = gripper.clamp_q(q + active * sign * fraction * span)
            rows = active.any(dim=1).nonzero().squeeze(1)
            blocked = (touching(trial[rows], rows, self_base).float() @ moved_by) > 0
            advance = active & ~blocked
            q = torch.where(advance, trial, q)
            at_limit = advance & ((trial == gripper.upper) | (trial == gripper.lower))
            stopped_by_touch |= active & blocked
            active &= ~blocked & ~at_limit
        active = stopped_by_touch
    return ClosedHand(q, torch.relu(-distance(q, every)).amax(dim=1))
