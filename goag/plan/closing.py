"""Closing the hand onto the object after the joint optimisation.

The optimiser moves only the links that carry predicted contacts; a finger without one stays at the
open pose, and a finger whose contacts lie a little off the surface stops short of it. Closing moves
every closing joint (`Gripper.closing_directions`) from Q* towards its closing limit, the way a hand
controller closes until contact: a joint stops as soon as a link it moves touches the object or
another link, so a proximal joint stops at its phalanx's contact while the distal joints go on
wrapping. Spread joints (direction 0) keep their value.

Closing as a grasp type (``links``, the links the type admits) closes only the joints that move
one of them, and every other link a joint moves keeps ``keep_off`` from the object: it backs out to
that distance and stops there while closing. So a finger the type leaves out opens out of the way,
and a fingertip grasp's proximal phalanges stop short while its distal joints close on.

Before closing, links that Q* leaves inside the object back out: the joints that move them open
until they are out. The optimiser trades reaching contacts that lie inside the object against
entering it, and its penetration term sees only area samples, so a box-shaped phalanx can end
millimetres deep; closing then presses it back onto the surface like the others.

**Conservative advancement.** Each step moves every active joint by the largest amount that cannot
carry a link through its clearance: with ``c_l`` the room link ``l`` has left (its closest collision
point's signed distance minus ``touch``, and half the room left to each link it may collide with)
and ``reach[d, l]`` the most a point of ``l`` moves per unit of joint ``d``
(`Gripper.joint_reach`), joint ``d`` advances by

    Δq_d = span_d · min_{l moved by d} c_l / Σ_{d' active, moving l} span_d' · reach[d', l],

so that no link moves by more than its room, whatever the joints do together. The step shrinks
as the gap does, and a link is touching once its room is below ``tolerance``; its joints then stop.
Backing out uses the same rule with the depth a link is inside as its room, opening. Distances are
read on clusters of collision points (`Gripper.collision_clusters`): a cluster whose bounding sphere
is far from the object is settled by one lookup at its centre; only clusters near the object, and
link pairs whose bounding spheres nearly meet, are tested point by point. Forward kinematics runs
once per step, for the grasps still closing, and serves both tests.

Touch is tested both ways: the links' collision points (`Gripper.collision_surface`: area samples
plus edges and corners) against the object's signed distance, so box-shaped links do not enter the
object between samples, and the object's collision points (`GraspObject.collision_points`, with its
sharp edges) against each link's convex hull, so that a thin plate, a rim or a corner does not
enter a phalanx between the hand's points either. The hull is what MuJoCo collides, and the second
test is what its initial penetration measures on such objects. Self-contact on
the gripper's self-collision pairs (`Gripper.pair_penetration_at`): no pair of links gets deeper
than Q* left it or than ``ClosingConfig.self_contact``, whichever is more.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Annotated, Any, ClassVar, NamedTuple, Union

import numpy as np
import torch
from jaxtyping import Float
from torch import Tensor

from ..errors import GoagError
from ..hand.gripper import Gripper
from ..registry import registrar
from .objects import GraspObject

__all__ = [
    "CLOSERS",
    "ClosedHand",
    "Closer",
    "ClosingConfig",
    "close_hand",
    "closed_hand",
    "link_distances",
    "register_closer",
]

_EXACT_WITHIN = 0.003
"""While closing, a cluster whose bounding sphere is within this of the object [m] is tested point
by point; one further out is bounded by its sphere, which costs a step at most twice its radius
of room. (Backing out tests only the clusters whose sphere reaches inside.)"""
_EXACT_PAIRS_WITHIN = 0.01
"""Link pairs whose bounding spheres are closer than this [m] are tested for self-collision point
by point; pairs further apart cannot touch within the tolerance."""
_OBJECT_TEST_WITHIN = 0.005
"""Only links whose collision points come within this of the object test the object's points
against their hull [m]. For the object to enter a link's hull its surface must cross the link's
surface, within about a point spacing (3 mm or less) of some collision point; a link further off
keeps the hand-side distance, which is then within that spacing of the two-way one."""
_WALL = 0.005
"""No closing step may carry a link more than this past its room [m], so that no link passes
through a wall or another link this thick between two tests."""
_MAX_STEP = 1.0 / 16
"""First step of a closing joint, as a fraction of its range."""
_MIN_STEP = 1.0 / 320
"""A joint whose step has halved below this fraction of its range stops: its link is within about
a step of touching."""


class ClosedHand(NamedTuple):
    q: Tensor
    """(B, D) joint values after closing."""
    max_penetration: Tensor
    """(B,) deepest penetration at ``q`` [m], both ways: a link's collision point into the
    object, or an object's collision point into a link's hull (`link_distances`)."""
    evaluations: Tensor
    """(B,) distance evaluations each grasp took (backing out and closing)."""


class Closer(ABC):
    """A closing stage: its settings (a frozen dataclass deriving from this class) and what they do,
    `close`. Registered by name in `CLOSERS` (`register_closer`), so that ``planner.closing:<name>``
    picks one with its default settings and ``--planner.closing.<field> <value>`` changes them."""

    name: ClassVar[str]
    """Its name in `CLOSERS`."""

    @abstractmethod
    def close(
        self,
        gripper: Gripper,
        obj: GraspObject,
        T_object_palm: Float[Tensor, "B 4 4"],
        q: Float[Tensor, "B D"],
        links: Tensor | None = None,
    ) -> ClosedHand:
        """The hand closed from the optimiser's ``q`` (B, D) onto the object at the palm poses
        ``T_object_palm`` (B, 4, 4), with its deepest penetration (`link_distances`). With
        ``links`` (B, L) bool, the links a grasp's type admits (`Taxonomy.admitted_links`), it
        closes as that type: only the joints that move one of them (`Taxonomy.closing_joints`),
        the other links kept off the object; None: every closing joint, every link."""


CLOSERS: dict[str, type[Closer]] = {}
"""Every closer, by name."""


def closer_choices() -> Any:
    """Every registered closer, and None, as one union whose members the settings reader (tyro)
    offers by name: ``planner.closing:advance``, ``planner.closing:none``. Built from `CLOSERS`
    when the command line is read, so that a closer registered later is offered too."""
    import tyro

    members = [Annotated[closer, tyro.conf.subcommand(name=name)] for name, closer in CLOSERS.items()]
    return Union[(*members, Annotated[None, tyro.conf.subcommand(name="none")])]  # noqa: UP007 - built at run time


register_closer = registrar(CLOSERS, "closer")
"""Register a closer under its ``name`` (a class decorator); a name taken already raises."""


@register_closer
@dataclass(frozen=True)
class ClosingConfig(Closer):
    """`close_hand`, the closer by conservative advancement (the module docstring), and its settings."""

    name: ClassVar[str] = "advance"

    touch: float = -0.001
    """A link touches the object when a collision point is closer than this to its surface [m];
    negative (the default): when it is this deep inside, so that a hand held at the planned joints
    presses on the object (measured in docs/results/closing.md)."""
    tolerance: float = 0.0005
    """A link whose room left is below this has arrived [m]: its closest point ends between
    ``touch`` and ``touch + tolerance`` (or as close to another link); a step that takes it past
    ``touch`` goes back."""
    max_steps: int = 40
    """Most conservative-advancement steps of the closing; a joint still short of contact after
    them stays where it got to, on the safe side."""
    release_steps: int = 16
    """Most steps to back links out of the object before closing (0: links inside stay where Q*
    left them)."""
    self_contact: float = 0.001
    """Self-penetration a pair of links may reach while closing before both stop [m]; a pair
    already deeper at Q* may not get deeper."""
    keep_off: float = 0.008
    """Closing as a grasp type, the links the type does not admit (a finger it leaves out, a
    fingertip grasp's proximal phalanges) back out and close to this far from the object [m],
    where a joint moves them, so that they neither touch nor block: more than the type-conformity
    test's touch (5 mm)."""

    def __post_init__(self) -> None:
        if not -0.005 <= self.touch <= 0.01:
            raise GoagError(f"ClosingConfig: touch must be in [-0.005, 0.01] m, got {self.touch}")
        if not 0.0 <= self.keep_off <= 0.05:
            raise GoagError(f"ClosingConfig: keep_off must be in [0, 0.05] m, got {self.keep_off}")
        if not self.self_contact >= 0:
            raise GoagError(f"ClosingConfig: self_contact must be >= 0 [m], got {self.self_contact}")
        if not 0 < self.tolerance <= 0.005:
            raise GoagError(f"ClosingConfig: tolerance must be in (0, 0.005] m, got {self.tolerance}")
        if self.max_steps < 1 or self.release_steps < 0:
            raise GoagError(
                f"ClosingConfig: max_steps must be >= 1 and release_steps >= 0, got "
                f"{self.max_steps}, {self.release_steps}"
            )

    def close(
        self,
        gripper: Gripper,
        obj: GraspObject,
        T_object_palm: Float[Tensor, "B 4 4"],
        q: Float[Tensor, "B D"],
        links: Tensor | None = None,
    ) -> ClosedHand:
        return close_hand(gripper, obj, T_object_palm, q, self, links)


class _Evaluator:
    """Per-link distances to the object and room to the other links, for a batch of grasps."""

    def __init__(self, gripper: Gripper, obj: GraspObject, T_object_palm: Tensor):
        self.gripper, self.obj = gripper, obj
        self.R, self.t = T_object_palm[:, :3, :3], T_object_palm[:, :3, 3]
        self.clusters = gripper.collision_clusters
        self.L = len(gripper.link_names)
        pairs = torch.tensor(gripper.collision_pairs, dtype=torch.long, device=T_object_palm.device)
        self.pairs = pairs.reshape(-1, 2)
        self.sphere_centre, self.sphere_radius, self.width = gripper.link_bounds
        self.object_points = torch.as_tensor(
            obj.collision_points, dtype=T_object_palm.dtype, device=T_object_palm.device
        )

    def link_distance(self, poses: Tensor, rows: Tensor, links: Tensor | None, exact_within: float) -> Tensor:
        """(b, L) lower bound on each link's closest signed distance to the object [m], exact where
        it is below ``exact_within``; ``poses`` (b, L, 4, 4) of grasps ``rows`` (b,); only links
        where ``links`` (b, L) is True are measured (the others are +inf). Both ways: the link's
        collision points in the object, and, for links within `_OBJECT_TEST_WITHIN`, the object's
        points in the link (`object_clearance`); a link further off keeps its hand-side distance."""
        hand = self.hand_clearance(poses, rows, links, exact_within)
        near = hand < _OBJECT_TEST_WITHIN
        if not near.any():
            return hand
        within = min(max(exact_within, 0.0), _OBJECT_TEST_WITHIN)
        return torch.minimum(hand, self.object_clearance(poses, rows, near, within))

    def object_clearance(self, poses: Tensor, rows: Tensor, links: Tensor, exact_within: float) -> Tensor:
        """(b, L) lower bound on how far the object's collision points (`GraspObject.collision_points`)
        are outside each link's convex hull (negative: inside, by that much), exact where below
        ``exact_within`` (≥ 0): links whose bounding sphere is further from every point are bounded
        by that distance, the others test the points within ``exact_within`` of their sphere
        (`Gripper.hull_clearance`); only links where ``links`` (b, L) is True (the others +inf)."""
        out = poses.new_full((len(rows), self.L), torch.inf)
        g, k = links.nonzero(as_tuple=True)
        if len(g) == 0:
            return out
        T = poses[g, k]
        centre = _apply(T, self.sphere_centre[k])
        centre = (self.R[rows[g]] @ centre[:, :, None]).squeeze(-1) + self.t[rows[g]]
        radius = self.sphere_radius[k]
        tree = self.obj.collision_tree
        at = centre.detach().cpu().double().numpy()
        nearest, _ = tree.query(at, k=1)
        bound = torch.as_tensor(nearest, dtype=poses.dtype, device=poses.device) - radius
        near = (bound < exact_within).nonzero().squeeze(1)
        if len(near):
            within = max(exact_within, 0.0)
            reach = (radius[near] + within).cpu().double().numpy()
            found = tree.query_ball_point(at[near.cpu().numpy()], reach, return_sorted=False)
            counts = torch.tensor([len(f) for f in found], dtype=torch.long, device=poses.device)
            index = torch.as_tensor(
                np.concatenate([np.asarray(f, dtype=np.int64) for f in found]), device=poses.device
            )
            owner = torch.repeat_interleave(torch.arange(len(near), device=poses.device), counts)
            # The object's points into the palm frame of their grasp: Rᵀ (x − t).
            grasp = rows[g[near]][owner]
            points = ((self.object_points[index] - self.t[grasp])[:, None] @ self.R[grasp]).squeeze(1)
            inner = self.gripper.hull_clearance(T[near], k[near], points, owner, within)
            bound = bound.clone()
            bound[near] = torch.minimum(inner, torch.full_like(inner, within))
        out[g, k] = bound
        return out

    def hand_clearance(
        self, poses: Tensor, rows: Tensor, links: Tensor | None, exact_within: float
    ) -> Tensor:
        """(b, L) lower bound on each link's collision points' signed distance to the object [m],
        exact where below ``exact_within`` (a cluster further off is bounded by its sphere)."""
        c = self.clusters
        b = len(rows)
        out = poses.new_full((b, self.L), torch.inf)
        wanted = torch.ones(b, len(c.link), dtype=torch.bool, device=poses.device)
        if links is not None:
            wanted = links[:, c.link]
        g, k = wanted.nonzero(as_tuple=True)
        if len(g) == 0:
            return out
        T = poses[g, c.link[k]]  # (n, 4, 4)
        centre = _apply(T, c.centre[k])
        centre = (self.R[rows[g]] @ centre[:, :, None]).squeeze(-1) + self.t[rows[g]]
        bound = self.obj.signed_distance(centre) - c.radius[k]
        near = (bound < exact_within).nonzero().squeeze(1)
        if len(near):
            Tn = T[near]
            points = c.points[k[near]] @ Tn[:, :3, :3].transpose(1, 2) + Tn[:, None, :3, 3]
            points = points @ self.R[rows[g[near]]].transpose(1, 2) + self.t[rows[g[near]], None]
            bound = bound.clone()
            bound[near] = self.obj.signed_distance(points).amin(dim=1)
        flat = out.reshape(-1)
        flat.scatter_reduce_(0, g * self.L + c.link[k], bound, "amin")
        return out

    def pair_depth(self, poses: Tensor, pairs_wanted: Tensor, margin: float) -> Tensor:
        """(b, P) self-collision depth [m] of the link pairs where ``pairs_wanted`` (b, P) is True:
        the bound ``−separation`` of their bounding spheres where they are more than ``margin``
        apart (the pair stays apart while its links approach each other by less than that), the
        exact `Gripper.pair_penetration_at` elsewhere, −inf for the pairs not wanted."""
        depth = poses.new_full(pairs_wanted.shape, -torch.inf)
        g, p = pairs_wanted.nonzero(as_tuple=True)
        if len(g) == 0:
            return depth
        la, lb = self.pairs[p, 0], self.pairs[p, 1]
        Ta, Tb = poses[g, la], poses[g, lb]
        ca, cb = _apply(Ta, self.sphere_centre[la]), _apply(Tb, self.sphere_centre[lb])
        separation = (ca - cb).norm(dim=1) - self.sphere_radius[la] - self.sphere_radius[lb]
        value = -separation
        close = (separation < margin).nonzero().squeeze(1)
        if len(close):
            value = value.clone()
            value[close] = self.gripper.pair_penetration_at(
                Ta[close], Tb[close], la[close], lb[close], coarse=True
            )
        depth[g, p] = value
        return depth


def _apply(T: Tensor, x: Tensor) -> Tensor:
    """Points x (n, 3) under rigid transforms T (n, 4, 4)."""
    return (T[:, :3, :3] @ x[:, :, None]).squeeze(-1) + T[:, :3, 3]


@torch.no_grad()
def link_distances(
    gripper: Gripper,
    obj: GraspObject,
    T_object_palm: Float[Tensor, "B 4 4"],
    q: Float[Tensor, "B D"],
) -> Tensor:
    """(B, L) signed distance [m] of each link to the object (> 0 apart, < 0 inside), as the
    closing measures it: the lower of its collision points' signed distance to the object and of
    the object's collision points' to the link's convex hull (`Gripper.hull_clearance`). Exact
    inside; outside, the second is a lower bound within a few millimetres of the object and is
    left out further off."""
    q = gripper.check_q(q)
    if T_object_palm.shape != (q.shape[0], 4, 4):
        raise GoagError(
            f"link_distances: T_object_palm must be ({q.shape[0]}, 4, 4), got {tuple(T_object_palm.shape)}"
        )
    every = torch.arange(q.shape[0], device=q.device)
    return _Evaluator(gripper, obj, T_object_palm).link_distance(
        gripper.link_poses(q), every, None, torch.inf
    )


@torch.no_grad()
def closed_hand(
    closer: Closer | None,
    gripper: Gripper,
    obj: GraspObject,
    T_object_palm: Float[Tensor, "B 4 4"],
    q: Float[Tensor, "B D"],
    links: Tensor | None = None,
) -> ClosedHand:
    """The hand after ``closer`` (`Closer.close`, as the grasp type admitting ``links`` (B, L) when
    given); None:
    the hand at ``q`` as it is, its deepest penetration measured (`link_distances`) and no
    evaluations."""
    if closer is not None:
        return closer.close(gripper, obj, T_object_palm, q, links)
    depth = link_distances(gripper, obj, T_object_palm, q)
    return ClosedHand(
        q, torch.relu(-depth).amax(dim=1), torch.zeros(len(q), dtype=torch.long, device=q.device)
    )


@torch.no_grad()
def close_hand(
    gripper: Gripper,
    obj: GraspObject,
    T_object_palm: Float[Tensor, "B 4 4"],
    q: Float[Tensor, "B D"],
    cfg: ClosingConfig = ClosingConfig(),
    links: Tensor | None = None,
) -> ClosedHand:
    """Every closing joint advanced from ``q`` (B, D) until a link it moves touches the object or
    another link (or the joint reaches its closing limit), after backing out the links that ``q``
    leaves inside the object. With ``links`` (B, L) bool, the links a grasp's type admits, only the
    joints that move one of them close, and the other links back out and close only to
    ``cfg.keep_off`` from the object."""
    q = gripper.check_q(q).clone()
    start = q.clone()
    B, D = q.shape
    if T_object_palm.shape != (B, 4, 4):
        raise GoagError(f"close_hand: T_object_palm must be ({B}, 4, 4), got {tuple(T_object_palm.shape)}")
    device = q.device
    sign = torch.tensor(
        [gripper.closing_directions[name] for name in gripper.joint_names], dtype=q.dtype, device=device
    )
    closing = sign != 0
    moves = gripper.joint_link_moves  # (D, L) bool
    moves_f = moves.float()
    span = gripper.upper - gripper.lower
    # Displacement bound per unit of the normalised step α (Δq_d = α_d · span_d): (D, L) [m].
    speed = span[:, None] * gripper.joint_reach * moves
    evaluator = _Evaluator(gripper, obj, T_object_palm)
    evaluations = torch.zeros(B, dtype=torch.long, device=device)
    every = torch.arange(B, device=device)

    def joints_of(links: Tensor) -> Tensor:
        """(b, L) links → (b, D) joints that move any of them."""
        return (links.float() @ moves_f.T) > 0

    # How deep each pair of links may get: what Q* left, or ``self_contact``. Neither backing out
    # nor closing takes a pair deeper.
    pairs = evaluator.pairs
    has_pairs = len(pairs) > 0
    if has_pairs:
        all_pairs = torch.ones(B, len(pairs), dtype=torch.bool, device=device)
        allowance = evaluator.pair_depth(gripper.link_poses(q), all_pairs, 0.0).clamp(min=cfg.self_contact)

    # Backing out: the joints that move a link inside the object (and are not fully open yet)
    # open by at least the least that could bring it out (its depth over the bound on its speed),
    # and by a step that doubles while it stays inside; going too far is harmless, as the closing
    # comes next. An opening that would push a finger into another is not taken, and that grasp
    # stops backing out.
    movable = (closing.float() @ moves_f) > 0  # (L,) links some closing joint moves
    # The clearance each link keeps from the object, backing out and closing: none, or
    # ``keep_off`` for a link the grasp type does not admit.
    L = len(movable)
    clear = torch.zeros(B, L, device=device)
    joints = None
    if links is not None:
        if links.shape != (B, L):
            raise GoagError(f"close_hand: links must be ({B}, {L}) bool, got {tuple(links.shape)}")
        links = links.to(device)
        joints = joints_of(links)  # as Taxonomy.closing_joints
        clear = torch.where(links | ~movable, 0.0, cfg.keep_off)
    within = float(clear.max()) if B else 0.0
    # Where each link stops closing: ``touch``, or its clearance; exact distances are read that far out.
    stop = torch.where(clear > 0, clear, cfg.touch)
    stop_within = _EXACT_WITHIN + within
    rows = every
    opening_step = torch.full((B, D), _MIN_STEP, device=device)
    for _ in range(cfg.release_steps):
        distance = evaluator.link_distance(
            gripper.link_poses(q[rows]), rows, movable.expand(len(rows), -1), within
        )
        evaluations[rows] += 1
        distance = distance - clear[rows]
        inside = (distance < 0.0) & movable
        shut = torch.where(sign > 0, q[rows] <= gripper.lower, q[rows] >= gripper.upper)
        opening = closing & joints_of(inside) & ~shut
        going = opening.any(dim=1)
        if not going.any():
            break
        rows, opening, inside, distance = rows[going], opening[going], inside[going], distance[going]
        pace = (opening.float() @ speed).clamp(min=1e-12)  # (b, L)
        need = torch.where(inside, -distance / pace, 0.0)
        alpha = torch.maximum((need[:, None, :] * moves).amax(dim=2), opening_step[rows])
        trial = gripper.clamp_q(q[rows] - opening * sign * alpha * span)
        if has_pairs:
            depth = evaluator.pair_depth(gripper.link_poses(trial), all_pairs[rows], 0.0)
            fine = ~(depth > allowance[rows]).any(dim=1)
            rows, opening, trial = rows[fine], opening[fine], trial[fine]
        q[rows] = trial
        opening_step[rows] = torch.where(opening, 2 * opening_step[rows], opening_step[rows])

    # Closing, by steps that are verified: each grasp's active joints try a step; a joint whose
    # links end deeper than ``touch`` (or too deep in another link) goes back and shortens its
    # step, the others go ahead. A step is never below what conservative advancement proves
    # safe, nor above what could carry a link through a wall of ``_WALL`` behind its room; a step
    # that moves two links relative to each other by enough to pass one through the other goes
    # back and halves.
    current = gripper.link_poses(q)  # (B, L, 4, 4) at q, kept up to date
    at_limit = torch.where(sign > 0, q >= gripper.upper, q <= gripper.lower)
    active = closing.expand(B, D) & ~at_limit
    if joints is not None:
        active &= joints
    step = torch.full((B, D), _MAX_STEP, device=device)
    moving = (active.float() @ moves_f) > 0
    room, object_room, pair_depth = _room(
        evaluator, current, every, moving, allowance if has_pairs else None, stop, stop_within
    )
    evaluations += 1
    arrived = moving & _arrived(room, object_room, cfg)
    active &= ~joints_of(arrived)
    rows = every
    for _ in range(cfg.max_steps):
        rows = rows[active[rows].any(dim=1)]
        if len(rows) == 0:
            break
        act = active[rows]
        moving = (act.float() @ moves_f) > 0
        pace = (act.float() @ speed).clamp(min=1e-12)
        free = room[rows].clamp(min=0.0)
        safe = torch.where(moves, (free / pace)[:, None, :], torch.inf).amin(dim=2)
        wall = (object_room[rows].clamp(min=0.0) + _WALL) / pace
        wall = torch.where(moves, wall[:, None, :], torch.inf).amin(dim=2)
        alpha = torch.minimum(torch.maximum(step[rows], safe), wall)
        alpha = torch.where(act, alpha, 0.0)
        trial = gripper.clamp_q(q[rows] + sign * alpha * span)
        poses = gripper.link_poses(trial)
        new_room, new_object_room, new_pair_depth = _room(
            evaluator, poses, rows, moving, allowance[rows] if has_pairs else None, stop[rows], stop_within
        )
        jumped = torch.zeros_like(act)
        if has_pairs:
            reach = (alpha * span) @ gripper.joint_reach  # (b, L) most each link can have moved
            jumps = _pair_jumps(evaluator, current[rows], poses, reach, pair_depth[rows], new_pair_depth)
            jumped = joints_of(jumps)
        evaluations[rows] += 1
        jumped &= act & (alpha > safe)
        blocked = jumped | (act & (alpha > safe) & joints_of(moving & (new_room < 0.0)))
        go = act & ~blocked
        # The next step from the secant of each link's room: where the room shrank, the fraction
        # of this step that brings it to a quarter of the tolerance, counted from where the joints are
        # (the trial for joints that went ahead, the start for those that went back).
        before = room[rows]
        shrink = before - new_room
        approaching = moving & (shrink > 1e-6)
        aim = 0.25 * cfg.tolerance
        rate = shrink.clamp(min=1e-6)
        ahead = torch.where(approaching, (new_room - aim).clamp(min=0.0) / rate, torch.inf)
        back = torch.where(approaching, (before - aim).clamp(min=0.0) / rate, torch.inf)
        ahead = torch.where(moves, ahead[:, None, :], torch.inf).amin(dim=2)
        back = torch.where(moves, back[:, None, :], torch.inf).amin(dim=2)
        step[rows] = torch.where(
            blocked,
            alpha * torch.where(jumped, 0.5, back.clamp(0.05, 0.9)),
            torch.clamp(alpha * ahead.clamp(max=2.0), max=_MAX_STEP),
        )
        # Links whose joints all went ahead take the room measured there; links a blocked joint
        # moves keep what they had (their other joints go ahead too, and the next step verifies).
        kept = (blocked.float() @ moves_f) > 0  # (b, L) links a blocked joint moves
        room[rows] = torch.where(kept, torch.minimum(before, new_room), new_room)
        object_room[rows] = torch.where(
            kept, torch.minimum(object_room[rows], new_object_room), new_object_room
        )
        if has_pairs:
            pair_kept = kept[:, pairs[:, 0]] | kept[:, pairs[:, 1]]
            pair_depth[rows] = torch.where(
                pair_kept, torch.maximum(pair_depth[rows], new_pair_depth), new_pair_depth
            )
        q[rows] = torch.where(go, trial, q[rows])
        mixed = blocked.any(dim=1)
        current[rows] = poses
        if mixed.any():
            current[rows[mixed]] = gripper.link_poses(q[rows[mixed]])
        reached = go & torch.where(sign > 0, trial >= gripper.upper, trial <= gripper.lower)
        arrived = moving & ~kept & _arrived(room[rows], object_room[rows], cfg)
        done = reached | joints_of(arrived) | (blocked & (step[rows] < _MIN_STEP))
        active[rows] = act & ~done

    if has_pairs:
        q = _keep_links_apart(gripper, start, q, sign, cfg)
    depth = evaluator.link_distance(gripper.link_poses(q), every, None, 0.0)
    return ClosedHand(q, torch.relu(-depth).amax(dim=1), evaluations)


_SETTLE_FRACTIONS = (0.75, 0.5, 0.25, 0.0)
"""Fractions of its closing motion a joint keeps, tried in turn, where the fine self-collision test
finds two links that closed into each other (`_keep_links_apart`)."""


def _keep_links_apart(
    gripper: Gripper, opened: Tensor, closed: Tensor, sign: Tensor, cfg: ClosingConfig
) -> Tensor:
    """Backing out and closing test self-contact on the coarse geometry, which can miss a
    millimetre or two between its test points; the fine `Gripper.pair_penetration` has the last
    word. A grasp where a pair of links ends deeper than at Q* (``opened``), and deeper than
    ``self_contact``, takes back part of the motion from Q* of the joints that move either link (the
    first of `_SETTLE_FRACTIONS` that keeps every pair within that, else half of every joint's,
    else Q* itself)."""
    pairs = gripper.collision_pairs
    index = torch.tensor(pairs, dtype=torch.long, device=closed.device).reshape(-1, 2)
    depth = gripper.pair_penetration(closed, pairs)
    rows = torch.nonzero((depth > cfg.self_contact).any(dim=1)).squeeze(1)
    if len(rows) == 0:
        return closed
    allowed = gripper.pair_penetration(opened[rows], pairs).clamp(min=cfg.self_contact)
    deep = depth[rows] > allowed
    keep = deep.any(dim=1)
    rows, allowed, deep = rows[keep], allowed[keep], deep[keep]
    if len(rows) == 0:
        return closed
    L = len(gripper.link_names)
    links = torch.zeros(len(rows), L, dtype=torch.bool, device=closed.device)
    b, k = deep.nonzero(as_tuple=True)
    links[b, index[k, 0]] = True
    links[b, index[k, 1]] = True
    joints = ((links.float() @ gripper.joint_link_moves.float().T) > 0) & (sign != 0)
    q = closed.clone()
    pending = torch.arange(len(rows), device=closed.device)
    every = torch.ones_like(joints)
    # Those joints first; where taking them back brings another pair too close, every joint.
    for moved, fraction in [(joints, f) for f in _SETTLE_FRACTIONS] + [(every, 0.5)]:
        r = rows[pending]
        trial = torch.where(moved[pending], opened[r] + fraction * (closed[r] - opened[r]), closed[r])
        fine = ~(gripper.pair_penetration(trial, pairs) > allowed[pending]).any(dim=1)
        q[r[fine]] = trial[fine]
        pending = pending[~fine]
        if len(pending) == 0:
            return q
    q[rows[pending]] = opened[rows[pending]]  # Q*, where every pair is within what it allows
    return q


def _arrived(room: Tensor, object_room: Tensor, cfg: ClosingConfig) -> Tensor:
    """(b, L) links that touch: within the tolerance of ``touch`` on the object, or with less than
    half the tolerance of self-penetration left to add to a pair (half of which is each link's
    room)."""
    return (object_room < cfg.tolerance) | (room < 0.25 * cfg.tolerance)


def _room(
    evaluator: _Evaluator,
    poses: Tensor,
    rows: Tensor,
    moving: Tensor,
    allowance: Tensor | None,
    stop: Tensor,
    exact_within: float,
) -> tuple[Tensor, Tensor, Tensor]:
    """(b, L) room each moving link has left [m]: the least of its closest distance to the object
    minus where it stops (``stop`` (b, L) [m]: ``touch``, or its clearance), exact below
    ``exact_within``, and half the self-penetration each of its pairs may still add; (b, L) the room to the object alone; and (b, P) the self-collision depth of each
    pair (`_Evaluator.pair_depth`; (b, 0) without pairs)."""
    object_room = evaluator.link_distance(poses, rows, moving, exact_within) - stop
    room = object_room.clone()
    pairs = evaluator.pairs
    depth = poses.new_zeros(len(rows), 0)
    if allowance is not None:
        wanted = moving[:, pairs[:, 0]] | moving[:, pairs[:, 1]]
        depth = evaluator.pair_depth(poses, wanted, _EXACT_PAIRS_WITHIN)
        half = (allowance - depth) / 2
        for column in (0, 1):
            room.scatter_reduce_(1, pairs[:, column].expand(len(rows), -1), half, "amin")
    return room, object_room, depth


def _pair_jumps(
    evaluator: _Evaluator,
    before: Tensor,
    after: Tensor,
    reach: Tensor,
    depth_before: Tensor,
    depth_after: Tensor,
) -> Tensor:
    """(b, L) links of pairs that may have passed through each other between link poses
    ``before`` and ``after`` (b, L, 4, 4), unseen by the tests at both ends: the pair moved
    relative to each other by more than the gaps at both ends (``−depth``, (b, P) each) and the
    width of the link passed through (`Gripper.link_bounds`). The relative move bounds every point
    of one link's bounding sphere in the other link's frame: the move of its centre plus its radius
    times the angle of the relative rotation. Only pairs whose links may have moved further than
    that together (``reach`` (b, L) [m], a bound on each link's move) are looked at."""
    pairs = evaluator.pairs
    width = evaluator.width
    gaps = (-depth_before).clamp(min=0.0) + (-depth_after).clamp(min=0.0)  # −inf depth: no pair
    could = reach[:, pairs[:, 0]] + reach[:, pairs[:, 1]] > gaps + torch.minimum(
        width[pairs[:, 0]], width[pairs[:, 1]]
    )
    g, p = could.nonzero(as_tuple=True)
    out = torch.zeros(reach.shape, dtype=torch.bool, device=reach.device)
    if len(g) == 0:
        return out
    la, lb = pairs[p, 0], pairs[p, 1]
    c, r = evaluator.sphere_centre, evaluator.sphere_radius

    def sphere_move(first: Tensor, second: Tensor) -> Tensor:
        """The most any point of ``second``'s sphere moves in ``first``'s frame."""
        moved = []
        for poses in (before, after):
            T1, T2 = poses[g, first], poses[g, second]
            centre = _apply(T2, c[second])
            local = (T1[:, :3, :3].transpose(1, 2) @ (centre - T1[:, :3, 3])[:, :, None]).squeeze(-1)
            moved.append((local, T1[:, :3, :3].transpose(1, 2) @ T2[:, :3, :3]))
        (x0, R0), (x1, R1) = moved
        trace = (R0.transpose(1, 2) @ R1).diagonal(dim1=1, dim2=2).sum(dim=1)
        return (x1 - x0).norm(dim=1) + r[second] * torch.arccos(((trace - 1) / 2).clamp(-1.0, 1.0))

    gap = gaps[g, p]
    jump = (sphere_move(la, lb) > gap + width[la]) | (sphere_move(lb, la) > gap + width[lb])
    jg, jp = g[jump], p[jump]
    out[jg, pairs[jp, 0]] = True
    out[jg, pairs[jp, 1]] = True
    return out
