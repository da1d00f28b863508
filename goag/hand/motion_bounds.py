"""Bounds on the hand's collision points: bounding spheres of point clusters, and how far a joint
can move a link's points.

The closing stage (`goag.plan.closing`) advances joints by conservative advancement: a link whose
points are all at least ``c`` from the object can move by ``c`` without entering it, and a joint
that turns by ``Δθ`` moves a point by at most ``Δθ`` times the point's distance from the joint axis.
These bounds make both sides of that rule cheap:

- **Clusters.** Each link's collision points are split into clusters of a few tens of points
  (the leaves of a median-split k-d tree in the link frame), each with a bounding sphere. A signed
  distance ``φ`` is 1-Lipschitz, so ``φ(centre) − radius`` bounds every point of a cluster from
  below: clusters far from the object are settled by one lookup, and only the near ones are tested
  point by point.
- **Reach.** ``reach[d, l]`` bounds the displacement [m] of any point of link ``l`` per unit
  (radian, or metre for a prismatic joint) of optimised joint ``d``, over every configuration:
  the distance from a revolute joint's axis to a point below it is at most the joint's origin's
  distance to it, which is at most the sum of the joint offsets along the chain plus the point's
  distance from its own link's origin (the triangle inequality along the chain).

Everything is in link frames and metres. Joints above the palm link (a wrist) are taken as held
still: in the palm frame they would move every other branch, which these bounds do not cover.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
import torch
from jaxtyping import Float
from torch import Tensor

__all__ = ["ChainJoint", "PointClusters", "cluster_points", "joint_reach"]


class PointClusters(NamedTuple):
    """Clusters of points fixed to links, each padded to ``K`` points (the first point repeated)."""

    points: Tensor
    """(C, K, 3) positions in the frame of the cluster's link [m]."""
    link: Tensor
    """(C,) long, the link index of each cluster."""
    centre: Tensor
    """(C, 3) centre of each cluster's bounding sphere, link frame [m]."""
    radius: Tensor
    """(C,) radius of each cluster's bounding sphere [m]."""


def cluster_points(points: Float[Tensor, "N 3"], link_index: Tensor, size: int = 32) -> PointClusters:
    """Split the points of each link into clusters of at most ``size`` points: recursively at the
    median along the longest side of the cluster's bounding box."""
    if size < 1:
        raise ValueError(f"cluster size must be >= 1, got {size}")
    xyz = points.detach().cpu().double().numpy()
    owner = link_index.detach().cpu().numpy()
    leaves: list[np.ndarray] = []
    for link in np.unique(owner):
        stack = [np.flatnonzero(owner == link)]
        while stack:
            members = stack.pop()
            if len(members) <= size:
                leaves.append(members)
                continue
            extent = xyz[members].max(axis=0) - xyz[members].min(axis=0)
            order = members[np.argsort(xyz[members, int(np.argmax(extent))], kind="stable")]
            half = len(order) // 2
            stack += [order[:half], order[half:]]
    padded = np.stack([np.resize(m, size) for m in leaves])  # np.resize repeats the members
    cluster_xyz = xyz[padded]
    centre = 0.5 * (cluster_xyz.max(axis=1) + cluster_xyz.min(axis=1))
    radius = np.linalg.norm(cluster_xyz - centre[:, None], axis=2).max(axis=1)
    as_float = lambda a: torch.tensor(a, dtype=points.dtype, device=points.device)  # noqa: E731
    return PointClusters(
        as_float(cluster_xyz),
        torch.tensor(owner[padded[:, 0]], dtype=torch.long, device=points.device),
        as_float(centre),
        # A hair of slack so that float32 round-off never makes the bound cut into a cluster.
        as_float(radius * (1 + 1e-5) + 1e-7),
    )


class ChainJoint(NamedTuple):
    """What `joint_reach` needs of one URDF joint."""

    name: str
    parent: str
    """Parent link."""
    child: str
    """Child link."""
    kind: str
    offset: float
    """Length of the joint origin's translation in the parent link frame [m]."""
    travel: float
    """For a prismatic joint, the largest |value| within its limits [m]; else 0."""


def joint_reach(
    joints: Sequence[ChainJoint],
    link_names: Sequence[str],
    link_radius: Sequence[float],
    movable_joint_names: Sequence[str],
    expand: Tensor,
) -> Tensor:
    """(D, L) bound on the displacement [m] of any point of each link per unit of each optimised
    joint (``expand`` (D, F) maps optimised joints to the F movable ones); 0 where the joint does
    not move the link. ``joints`` are all the URDF's joints, ``link_radius`` each link's largest
    point distance from its own origin [m]."""
    by_child = {j.child: j for j in joints}
    column = {name: i for i, name in enumerate(movable_joint_names)}
    reach = np.zeros((len(movable_joint_names), len(link_names)))
    for i, (link, radius) in enumerate(zip(link_names, link_radius, strict=True)):
        distance, current = float(radius), link
        while current in by_child:
            joint = by_child[current]
            if joint.name in column:
                reach[column[joint.name], i] = 1.0 if joint.kind == "prismatic" else distance
            distance += joint.offset + joint.travel
            current = joint.parent
    table = torch.tensor(reach, dtype=expand.dtype, device=expand.device)
    return expand.abs() @ table
