"""The closing controller of the closing protocols (``goag-mj-close``, ``goag-mj-real``): which way
each joint closes on the object, per grasp, from the gripper's kinematics alone.

DRO-Grasp's evaluation (its ``utils/controller.py``) picks the sign per grasp: for a joint with
world axis ``a`` at ``o`` and a unit "link direction" ``d`` (a per-hand constant there, the way its
link points), the joint closes upwards iff ``(a × d) · (c − o) ≥ 0``, ``c`` the object's origin, i.e.
the way that moves the link towards the object. It holds a few joints listed per hand (the Allegro
spreads and ``joint_13.0``, the Barrett spreads, the Shadow wrist). Here the same rule takes
everything from the gripper, with no per-hand table (:func:`closing_signs`):

- **Link direction**: from the joint to where its link leads, the origin of the next body down the
  chain (the next joint or a fixed tip frame) at the grasp's joint values, skipping bodies that sit
  on the joint (a knuckle of zero length, as the Shadow's); a last link with no body after it points
  to its geometry's centroid.
- **Held joints** (servoed at Q*), derived rather than listed:

  - a *twist*: the link lies within :data:`TWIST_ANGLE` of the joint's axis, so turning the joint
    spins the link in place and moves it towards nothing (the Allegro's first finger joints and
    ``joint_13.0``: in DRO-Grasp's frames their ``a × d`` is zero);
  - a revolute joint that, through its coupled followers, turns several fingers (the Barrett's
    spread, whose follower swings the second finger in mirror; a wrist): it swings them about one
    axis rather than closing each, and DRO-Grasp holds such joints (the Barrett's, the Robotiq
    3-finger's). A prismatic joint that slides several jaws closes when they all go towards the
    object (a parallel gripper whose second jaw mimics the first), and is held otherwise. A
    revolute one-motor gripper whose fingers are coupled by mimic joints is held too: it closes only
    under its own joints.

  Joints above the palm link are never simulated. Everything else closes, spreads of a single
  finger included: the Shadow's J4 and LFJ5, as in DRO-Grasp.
- **Object point** ``c``: the object's centre of mass. DRO-Grasp's objects are centred on their
  origin; a user's mesh frame can be anywhere (a scanned YCB mesh has its origin at its base).

The gripper's ``[closing]`` table (``Gripper.closing_directions``) is what the planner's closing
stage uses; the protocols do not read it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from ...hand.mujoco_hand import BodySpec, HandSpec, JointSpec, _axis_motion

TWIST_ANGLE = math.radians(10.0)
"""A link within this angle of its joint's axis only spins about it: the joint is held."""

ON_JOINT = 2e-3
"""Bodies whose origin is within this of a joint's origin sit on it (a knuckle of zero length) [m]."""


def _palm_poses(hand: HandSpec, values: Mapping[str, float]) -> dict[str, np.ndarray]:
    """Every body's pose in the palm frame (4, 4) at joint values ``values``."""
    poses: dict[str, np.ndarray] = {}
    for b in hand.bodies:  # parents before children
        T = np.eye(4) if b.parent is None else poses[b.parent] @ b.T_parent_body
        if b.joint is not None:
            kind = "prismatic" if b.joint.kind == "slide" else "revolute"
            T = T @ _axis_motion(kind, b.joint.axis, values[b.joint.name])
        poses[b.name] = T
    return poses


def _geometry_centroid(body: BodySpec, T: np.ndarray) -> np.ndarray | None:
    """Mean of the body's geom centres (mesh geoms: their vertices' mean) in the palm frame."""
    centres = []
    for g in body.geoms:
        local = np.zeros(3) if g.vertices is None else np.asarray(g.vertices).mean(axis=0)
        centres.append((T @ g.T_body_geom @ np.append(local, 1.0))[:3])
    return np.mean(centres, axis=0) if centres else None


def _link_point(
    body: BodySpec,
    children: Mapping[str, list[BodySpec]],
    poses: Mapping[str, np.ndarray],
) -> np.ndarray | None:
    """Where the link moved by ``body``'s joint leads, in the palm frame (see the module)."""
    origin = poses[body.name][:3, 3]
    frontier, visited = [body], [body]
    while frontier:
        nxt = [c for b in frontier for c in children.get(b.name, [])]
        far = [poses[c.name][:3, 3] for c in nxt if np.linalg.norm(poses[c.name][:3, 3] - origin) > ON_JOINT]
        if far:
            return np.mean(far, axis=0)
        visited += nxt
        frontier = nxt
    centres = [c for b in visited if (c := _geometry_centroid(b, poses[b.name])) is not None]
    if centres:
        centre = np.mean(centres, axis=0)
        if np.linalg.norm(centre - origin) > ON_JOINT:
            return centre
    return None


def _vote(
    joint: JointSpec,
    body: BodySpec,
    children: Mapping[str, list[BodySpec]],
    poses: Mapping[str, np.ndarray],
    centre: np.ndarray,
) -> int:
    """+1 / −1: the sign of the joint's motion that moves its link towards ``centre``; 0 for a
    twist or a link with no direction."""
    T = poses[body.name]
    origin, axis = T[:3, 3], T[:3, :3] @ joint.axis
    if joint.kind == "slide":
        motion = axis
    else:
        point = _link_point(body, children, poses)
        if point is None:
            return 0
        d = (point - origin) / np.linalg.norm(point - origin)
        motion = np.cross(axis, d)
        if np.linalg.norm(motion) < math.sin(TWIST_ANGLE):
            return 0
    return 1 if float(motion @ (centre - origin)) >= 0 else -1


def closing_signs(hand: HandSpec, values: Mapping[str, float], centre: np.ndarray) -> dict[str, int]:
    """Per independent, limited joint: +1 (closes towards its upper limit), −1 (lower) or 0 (held).

    Args:
        hand: the gripper.
        values: every movable joint's value at the planned grasp (:meth:`HandSpec.full_values`).
        centre: the object's centre of mass in the palm frame (3,) [m].

    For joint ``j`` at ``o`` with unit axis ``a`` (palm frame, at ``values``) and link direction
    ``d̂`` (the module's rule), the link moves along ``n = a × d̂`` (a slide: ``n = a``) and the vote
    is ``sign(n · (c − o))`` (+1 on a tie, as DRO-Grasp's ``≥ 0``), 0 when ``‖a × d̂‖ < sin``
    :data:`TWIST_ANGLE`. A joint with a follower outside its own subtree (another finger) is held if
    either is revolute; for slides each follower votes the same way on its own link, times the sign
    of its coupling multiplier, and ``j`` closes in the sign of the non-zero votes when they agree,
    held (0) otherwise.
    """
    centre = np.asarray(centre, dtype=np.float64).reshape(3)
    poses = _palm_poses(hand, values)
    children: dict[str, list[BodySpec]] = {}
    for b in hand.bodies:
        if b.parent is not None:
            children.setdefault(b.parent, []).append(b)
    by_joint = {b.joint.name: b for b in hand.bodies if b.joint is not None}

    def subtree(name: str) -> set[str]:
        out, stack = set(), [name]
        while stack:
            n = stack.pop()
            out.add(n)
            stack += [c.name for c in children.get(n, [])]
        return out

    out: dict[str, int] = {}
    for name, body in by_joint.items():
        joint = body.joint
        assert joint is not None
        if joint.leader is not None or joint.limits is None:
            continue
        own = subtree(body.name)
        others = [
            (fb, fb.joint)
            for fb in by_joint.values()
            if fb.joint is not None and fb.joint.leader == name and fb.name not in own and fb.joint.multiplier
        ]
        if others and any(f.kind != "slide" for _, f in [(body, joint), *others]):
            out[name] = 0
            continue
        votes = [_vote(joint, body, children, poses, centre)]
        votes += [int(np.sign(f.multiplier)) * _vote(f, fb, children, poses, centre) for fb, f in others]
        cast = {v for v in votes if v != 0}
        out[name] = cast.pop() if len(cast) == 1 else 0
    return out
