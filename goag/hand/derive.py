"""What can be derived about a gripper from its kinematics and geometry, for configuring a new one.

These are authoring heuristics, functions of a loaded :class:`~goag.hand.gripper.Gripper`: each
guesses a value that ``gripper.toml`` then states (``goag gripper add`` writes them, ``goag gripper
check`` compares the config with them).

- :func:`guess_palm_normal`: the direction the palm faces, from how the fingertips close.
- :func:`derived_palm_center`: the point of the palm that sampled palm poses put on an object's
  hull, and :func:`palm_clearance`, how far the open hand reaches in front of a given one.
- :func:`derived_closing_directions`: which way each joint closes the hand (the default of
  ``Gripper.closing_directions`` for joints that ``[closing]`` does not list).

Frames: every point and direction is in the palm frame.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import numpy as np
import torch

from ..errors import GripperError
from .topology import distal_links, finger_chains, guess_thumb

if TYPE_CHECKING:
    from .gripper import Gripper

CLOSING_FRACTION = 0.6
"""Fraction of each joint's range the palm-normal guess closes the hand to."""

PALM_CLEARANCE_RADIUS = 0.04
"""Lateral radius around the palm axis [m] in which :func:`palm_clearance` and
:func:`derived_palm_center` look."""


# Palm normal ---------------------------------------------------------------------------------


class PalmGuess(NamedTuple):
    """A guessed palm direction and how it was measured."""

    normal: np.ndarray
    """(3,) the guess snapped to the nearest axis of the palm frame."""
    measured: np.ndarray
    """(3,) unit mean closing direction before snapping (zeros when nothing moved)."""
    fingers: list[str]
    """Finger chains (their first links) whose motion was averaged."""


def guess_palm_normal(gripper: Gripper, fraction: float = CLOSING_FRACTION) -> PalmGuess:
    """Guess the direction the palm faces from how the fingertips close.

    Every optimised joint goes from 0 (clipped to its limits) to ``lower + fraction·(upper −
    lower)`` (couplings follow). For each finger of :func:`goag.hand.topology.finger_chains`, the
    fingertip (the distal-link vertex farthest from the finger's base at the start) moves by d;
    the component of d along the finger (base → tip at the start) is removed, since curling also
    pulls the tip back along the finger. The mean of these over the fingers (the thumb left out
    when there are three or more, see :func:`goag.hand.topology.guess_thumb`) is the measured
    direction, snapped to the nearest ±x/±y/±z axis. This is how the fact sheets of the shipped
    hands define their palm normals; it assumes that the fingers curl towards the palm side, so
    check it (a parallel-jaw gripper, whose fingers close towards each other, gets no useful guess).
    The gripper's own ``palm_normal`` plays no part.
    """
    chains = finger_chains(gripper)
    if not chains:
        raise GripperError(
            f"{gripper.name}: cannot guess the palm normal: no finger chains below the palm link '{gripper.palm_link}'"
        )
    thumb = guess_thumb(gripper, chains) if len(chains) >= 3 else None
    used = [name for name in chains if name != thumb]
    q0 = gripper.clamp_q(torch.zeros_like(gripper.lower))
    q1 = gripper.lower + fraction * (gripper.upper - gripper.lower)
    with torch.no_grad():
        poses = gripper.link_poses(torch.stack([q0, q1])).cpu().numpy().astype(np.float64)
    moves = []
    for name in used:
        chain = chains[name]
        base = poses[0, gripper.link_index(chain[0]), :3, 3]
        best = None
        for link in distal_links(gripper, chain):
            i = gripper.link_index(link)
            verts = np.asarray(gripper.link_meshes[link].vertices, dtype=np.float64)
            start = verts @ poses[0, i, :3, :3].T + poses[0, i, :3, 3]
            k = int(np.argmax(np.linalg.norm(start - base, axis=1)))
            dist = float(np.linalg.norm(start[k] - base))
            if best is None or dist > best[0]:
                end = poses[1, i, :3, :3] @ verts[k] + poses[1, i, :3, 3]
                best = (dist, start[k], end)
        assert best is not None
        _, start, end = best
        along = start - base
        along = along / max(float(np.linalg.norm(along)), 1e-12)
        d = end - start
        moves.append(d - (d @ along) * along)
    mean = np.mean(moves, axis=0)
    norm = float(np.linalg.norm(mean))
    if norm < 1e-9:
        return PalmGuess(np.array([0.0, 0.0, 1.0]), np.zeros(3), used)
    measured = mean / norm
    axis = int(np.argmax(np.abs(measured)))
    snapped = np.zeros(3)
    snapped[axis] = 1.0 if measured[axis] > 0 else -1.0
    return PalmGuess(snapped, measured, used)


# Palm centre ---------------------------------------------------------------------------------


def palm_clearance(gripper: Gripper, radius: float = PALM_CLEARANCE_RADIUS) -> tuple[float, str]:
    """How far the hand reaches in front of its ``palm_center`` at the open pose [m], and the link.

    The palm link's surface counts wherever it is; the other links' only within ``radius`` of the
    palm axis (the line through ``palm_center`` along ``palm_normal``), since fingers far to the
    side meet a curved object later. Sampled palm poses put ``palm_center`` on the object's dilated
    hull, so a clearance of more than a millimetre or two starts grasps inside the object: move
    ``palm_center`` forward by it. A clearance below minus a millimetre leaves the palm off the
    object. Nothing counted: ``(0.0, "")``.

    The palm link counts in full because ``palm_center`` need not sit over the palm's foremost
    part: the Shadow's sits near its finger roots, far above the thenar pad that meets a flat face.
    """
    with torch.no_grad():
        points, _ = gripper.surface_at(gripper.open_q[None])
    n = gripper.palm_normal
    p = points[0].cpu().double().numpy() - np.asarray(gripper.config.palm_center)
    height = p @ n
    lateral = np.linalg.norm(p - height[:, None] * n, axis=1)
    on_palm = gripper.surface.link_index.cpu().numpy() == gripper.link_index(gripper.palm_link)
    height = np.where((lateral < radius) | on_palm, height, -np.inf)
    i = int(np.argmax(height))
    if not np.isfinite(height[i]):
        return 0.0, ""
    return float(height[i]), gripper.link_names[int(gripper.surface.link_index[i])]


def derived_palm_center(gripper: Gripper, radius: float = PALM_CLEARANCE_RADIUS) -> np.ndarray:
    """A ``palm_center`` (3,) [m] derived from the geometry, for a gripper without one: the
    centroid of the palm link's surface that faces ``palm_normal``, brought to that surface's
    front and then forward past whatever the open hand has within ``radius`` of the palm axis
    (knuckles, a thumb lying on the palm), so that sampled palm poses do not start grasps inside
    the object. The gripper's own ``palm_center`` plays no part."""
    n = gripper.palm_normal
    with torch.no_grad():
        points, normals = gripper.surface_at(gripper.open_q[None])
    points = points[0].cpu().double().numpy()
    normals = normals[0].cpu().double().numpy()
    on_palm = gripper.surface.link_index.cpu().numpy() == gripper.link_index(gripper.palm_link)
    palm = on_palm & (normals @ n > 0.7)
    if not palm.any():
        palm = on_palm
    face = points[palm]
    center = face.mean(axis=0)
    center += (float((face @ n).max()) - float(center @ n)) * n
    rel = points - center
    height = rel @ n
    lateral = np.linalg.norm(rel - height[:, None] * n, axis=1)
    reach = height[lateral < radius]
    if len(reach) and reach.max() > 0:
        center += float(reach.max()) * n
    return center


# Closing directions --------------------------------------------------------------------------


def derived_closing_directions(gripper: Gripper) -> dict[str, int]:
    """Which way each optimised joint closes the hand, from the kinematics alone (+1, −1, 0).

    Judged at the pose a quarter of the way through every joint's range from its lower limit
    (a partly closed hand: at the straight open pose a finger's flexion and abduction axes can
    coincide with symmetry lines). Joint ``j``'s velocity ``v`` at each handprint point ``p`` is
    split, about the palm axis (the line through ``palm_center`` along the palm normal ``n``),
    into an inward part ``w = v·n − v·r`` (towards the palm's front and towards the axis, ``r``
    the radial unit vector from the axis to ``p``) and a sideways part ``|v·(n × r)|`` (around
    the axis). Summed over the points, a joint that moves them more sideways than inwards is a
    spread joint, 0; any other closes in the sign of ``w``. Thumbs that oppose the fingers
    across the palm flex sideways by this measure: check the result (``goag gripper check``)
    and override it in ``gripper.toml``'s ``[closing]``.
    """
    q = (gripper.lower + 0.25 * (gripper.upper - gripper.lower))[None]
    step = 1e-3
    n = gripper.palm_normal
    center = np.asarray(gripper.config.palm_center, dtype=float)
    with torch.no_grad():
        base = gripper.handprint_at(q)[0][0].cpu().double().numpy()
        rel = base - center
        radial = rel - (rel @ n)[:, None] * n
        radial /= np.maximum(np.linalg.norm(radial, axis=1, keepdims=True), 1e-9)
        around = np.cross(n, radial)
        out: dict[str, int] = {}
        for d, name in enumerate(gripper.joint_names):
            dq = torch.zeros_like(q)
            dq[0, d] = step
            velocity = (gripper.handprint_at(q + dq)[0][0].cpu().double().numpy() - base) / step
            inward = float((velocity @ n - (velocity * radial).sum(1)).sum())
            sideways = float(np.abs((velocity * around).sum(1)).sum())
            out[name] = 0 if sideways >= abs(inward) else (1 if inward > 0 else -1)
    return out
