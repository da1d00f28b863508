"""Hand topology read from the URDF: finger chains below the palm, their distal links, which
finger is the thumb, the order of the fingers across the hand and the upper half of the palm; and
from them :func:`default_taxonomy`, the six default grasp types of the design for any hand.

These are heuristics over the joint tree and the open pose; the file format they produce lives in
:mod:`goag.hand.taxonomy`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import torch

from ..errors import TaxonomyError
from .gripper import Gripper
from .taxonomy import GraspType, Part, Region, Taxonomy, check_name, format_problems, link_problem

__all__ = [
    "DEFAULT_TYPES",
    "FINGER_ROLES",
    "default_taxonomy",
    "distal_links",
    "finger_chains",
    "guess_thumb",
]

FINGER_ROLES = ("index", "middle", "ring", "little")
"""Roles of the non-thumb fingers, in the order :func:`default_taxonomy` assigns them."""


@dataclass(frozen=True)
class _Tree:
    """The URDF's joint tree: parent joint type and children of every link."""

    parent: dict[str, str] = field(default_factory=dict)
    joint_type: dict[str, str] = field(default_factory=dict)
    origin: dict[str, np.ndarray] = field(default_factory=dict)
    children: dict[str, list[str]] = field(default_factory=dict)

    @staticmethod
    def of(gripper: Gripper) -> _Tree:
        tree = _Tree()
        for joint in gripper.urdf.robot.joints:
            tree.parent[joint.child] = joint.parent
            tree.joint_type[joint.child] = joint.type
            tree.origin[joint.child] = (
                np.eye(4) if joint.origin is None else np.asarray(joint.origin, dtype=float)
            )
            tree.children.setdefault(joint.parent, []).append(joint.child)
        return tree

    def movable(self, link: str) -> bool:
        return self.joint_type.get(link, "fixed") != "fixed"

    def subtree(self, link: str) -> list[str]:
        out, frontier = [], [link]
        while frontier:
            out.extend(frontier)
            frontier = [c for lk in frontier for c in self.children.get(lk, [])]
        return out


def _palm_body(gripper: Gripper, tree: _Tree) -> list[str]:
    """The palm link and the links rigidly attached to it that belong to the palm: geometry-less
    frames, and, when the palm link itself carries no geometry, its first rigid child that does."""
    has_geometry = set(gripper.link_names)
    body, frontier = [gripper.palm_link], [gripper.palm_link]
    while frontier:
        nxt = []
        for link in frontier:
            for child in tree.children.get(link, []):
                if tree.movable(child):
                    continue
                palm_has_geometry = any(b in has_geometry for b in body)
                if child not in has_geometry or not palm_has_geometry:
                    body.append(child)
                    nxt.append(child)
        frontier = nxt
    return body


def finger_chains(gripper: Gripper) -> dict[str, list[str]]:
    """Fingers as link chains, keyed by the palm child each starts at.

    A chain is every link below one child of the palm (followed through movable and fixed
    joints), keeping only links with geometry, in ``gripper.link_names`` order. Children that
    carry no geometry below them are dropped; children with no movable joint below them (rigid
    parts of the palm) are not fingers and are left to the palm region.
    """
    tree = _Tree.of(gripper)
    body = _palm_body(gripper, tree)
    geometry = set(gripper.link_names)
    chains: dict[str, list[str]] = {}
    for link in body:
        for child in tree.children.get(link, []):
            if child in body:
                continue
            below = tree.subtree(child)
            if not any(tree.movable(lk) for lk in below):
                continue
            members = set(below) & geometry
            chain = [lk for lk in gripper.link_names if lk in members]
            if chain:
                chains[child] = chain
    return chains


def distal_links(gripper: Gripper, chain: Sequence[str]) -> list[str]:
    """The last links of a finger chain that carry geometry: the links with no movable joint
    below them, rigidly attached to the child of a movable joint (a distal phalanx with its
    fixed tip links). A chain without movable joints is all distal."""
    tree = _Tree.of(gripper)
    members = set(chain)
    out = []
    for link in chain:
        if any(tree.movable(lk) for lk in tree.subtree(link)[1:]):
            continue
        root = link
        while not tree.movable(root) and tree.parent.get(root) in members:
            root = tree.parent[root]
        if tree.movable(root):
            out.append(link)
    return out or list(chain)


def _link_origins(gripper: Gripper, links: Sequence[str]) -> np.ndarray:
    """Origins (len, 3) of links with geometry in the palm frame at the open pose [m]."""
    with torch.no_grad():
        poses = gripper.link_poses(gripper.open_q[None])[0].cpu().numpy()
    return np.array([poses[gripper.link_index(lk), :3, 3] for lk in links]).reshape(-1, 3)


def _tip_points(gripper: Gripper, fingers: Mapping[str, Sequence[str]]) -> dict[str, np.ndarray]:
    """Centroid of each finger's distal surface samples at the open pose, palm frame [m]."""
    with torch.no_grad():
        points, _ = gripper.surface_at(gripper.open_q[None])
    points = points[0].cpu().numpy()
    owner = gripper.surface.link_index.cpu().numpy()
    out = {}
    for name, chain in fingers.items():
        labels = [gripper.link_index(lk) for lk in distal_links(gripper, chain)]
        sel = np.isin(owner, labels)
        out[name] = points[sel].mean(axis=0) if sel.any() else _link_origins(gripper, chain[-1:])[0]
    return out


def guess_thumb(gripper: Gripper, fingers: Mapping[str, Sequence[str]]) -> str | None:
    """The finger that opposes the others: with three or more fingers, the one whose fingertip
    (at the open pose) is farthest from the mean of the other fingertips; with two, the second;
    with one, none."""
    names = list(fingers)
    if len(names) < 2:
        return None
    if len(names) == 2:
        return names[1]
    tips = _tip_points(gripper, fingers)
    far = {
        n: float(np.linalg.norm(tips[n] - np.mean([tips[m] for m in names if m != n], axis=0))) for n in names
    }
    return max(names, key=lambda n: (far[n], -names.index(n)))


def _order_fingers(gripper: Gripper, fingers: Mapping[str, Sequence[str]], thumb: str | None) -> list[str]:
    """Non-thumb fingers ordered across the hand from the thumb side (index first): by their
    fingertips at the open pose along the line the fingertips spread on, starting from the end
    nearer the thumb's tip; URDF order where the side cannot be told (a thumb in the middle)."""
    names = [n for n in fingers if n != thumb]
    if len(names) < 2 or thumb is None:
        return names
    tips = _tip_points(gripper, fingers)
    points = np.array([tips[n] for n in names])
    centre = points.mean(axis=0)
    _, s, vt = np.linalg.svd(points - centre)
    if s[0] < 1e-6:
        return names
    proj = (points - centre) @ vt[0]
    side = float((tips[thumb] - centre) @ vt[0])
    if abs(side) < 0.25 * float(proj.max() - proj.min()):
        return names
    key = -proj if side > 0 else proj
    return [names[i] for i in np.argsort(key, kind="stable")]


def _upper_palm(
    gripper: Gripper, palm_links: Sequence[str], fingers: Mapping[str, Sequence[str]], thumb: str | None
) -> Part | None:
    """The half of the palm's handprint points nearer the finger bases, as a box in the frame of
    the palm link that carries most handprint points (the direction from the palm points to the
    finger bases, across the palm normal, snapped to an axis; the fingertips at the open pose if
    the bases sit right in front of the palm, as on the Barrett hand)."""
    hp = gripper.handprint
    counts = {lk: int((hp.link_index == gripper.link_index(lk)).sum()) for lk in palm_links}
    link = max(palm_links, key=lambda lk: counts[lk]) if palm_links else None
    if link is None or counts[link] < 2:
        return None
    sel = hp.link_index == gripper.link_index(link)
    pts = hp.points[sel].cpu().numpy().astype(np.float64)
    with torch.no_grad():
        T = (
            gripper.link_poses(gripper.open_q[None])[0, gripper.link_index(link)]
            .cpu()
            .numpy()
            .astype(np.float64)
        )
    to_link = np.linalg.inv(T)
    normal = to_link[:3, :3] @ np.asarray(gripper.palm_normal, dtype=float)
    others = [n for n in fingers if n != thumb] or list(fingers)
    centroid = pts.mean(axis=0)
    extent = float(np.linalg.norm(pts.max(axis=0) - pts.min(axis=0)))
    direction = None
    tips = _tip_points(gripper, {n: fingers[n] for n in others})
    for targets in (_link_origins(gripper, [fingers[n][0] for n in others]), np.array(list(tips.values()))):
        local = (to_link[:3, :3] @ targets.T).T + to_link[:3, 3]
        d = local.mean(axis=0) - centroid
        d -= (d @ normal) * normal
        if np.linalg.norm(d) > 0.1 * extent:
            direction = d
            break
    if direction is None:
        return None
    axis = int(np.argmax(np.abs(direction)))
    lo = np.floor((pts.min(axis=0) - 1e-3) * 1e4) / 1e4
    hi = np.ceil((pts.max(axis=0) + 1e-3) * 1e4) / 1e4
    cut = round(float(np.median(pts[:, axis])), 4)
    if direction[axis] > 0:
        lo[axis] = cut
    else:
        hi[axis] = cut
    as3 = lambda a: (float(a[0]), float(a[1]), float(a[2]))  # noqa: E731
    return Part(link, as3(np.round(lo, 4)), as3(np.round(hi, 4)))


DEFAULT_TYPES: dict[str, str] = {
    "c1": "Power wrap (c1): the palm and every phalanx of every finger and the thumb.",
    "c6": "Fingertip grasp (c6): the distal phalanges (pads) of every finger and the thumb.",
    "f27": "Quadpod-like (f27): the upper palm with the thumb, index, middle and ring fingers.",
    "f23": "Fingers only (f23): every phalanx of every finger and the thumb, no palm.",
    "f34": "Two-digit pinch (f34): the thumb and the index finger.",
    "f29": "Tripod-like with the palm (f29): the upper palm with the thumb, index and middle fingers.",
}
"""The six default grasp types (labels as used by the paper's authors) and their descriptions."""


def default_taxonomy(
    gripper: Gripper, fingers: Mapping[str, Sequence[str]] | None = None, thumb: str | None = None
) -> Taxonomy:
    """The six default grasp types (:data:`DEFAULT_TYPES`) built from the gripper's fingers.

    Args:
        gripper: the gripper.
        fingers: finger name → its links (e.g. a chain of :func:`finger_chains`); region names
            are the finger names. Default: the detected chains, named by role.
        thumb: which finger is the thumb (default: the finger called ``thumb``; with detected
            chains, :func:`guess_thumb`).

    Roles: a finger named ``index``/``middle``/``ring``/``little`` has that role; the other
    non-thumb fingers take the free roles in order (detected chains are ordered across the hand
    from the thumb side). A hand that lacks a finger just lacks its regions, e.g. a Barrett hand
    with fingers ``index``, ``middle`` and ``thumb`` gets f27 = f29 = upper palm + those three.
    Regions: per finger the whole finger, or its :func:`distal_links` in c6; ``palm`` (the palm
    link and the parts rigidly attached to it) in c1; ``upper_palm`` (see :func:`_upper_palm`)
    in f27 and f29.
    """
    if fingers is None:
        chains = finger_chains(gripper)
        if not chains:
            raise TaxonomyError(f"{gripper.name}: no finger chains below the palm link '{gripper.palm_link}'")
        thumb_key = guess_thumb(gripper, chains) if thumb is None else thumb
        if thumb_key is not None and thumb_key not in chains:
            raise TaxonomyError(f"thumb '{thumb_key}' is not a finger chain (chains: {', '.join(chains)})")
        ordered = _order_fingers(gripper, chains, thumb_key)
        extra = [f"finger{i + 1}" for i in range(len(FINGER_ROLES), len(ordered))]
        names = dict(zip(ordered, [*FINGER_ROLES, *extra], strict=False))
        if thumb_key is not None:
            names[thumb_key] = "thumb"
        fingers = {names[k]: chains[k] for k in chains}
        thumb = "thumb" if thumb_key is not None else None
    else:
        fingers = {k: list(v) for k, v in fingers.items()}
        if thumb is None and "thumb" in fingers:
            thumb = "thumb"
    problems = []
    if not fingers:
        problems.append("fingers: no fingers given")
    if thumb is not None and thumb not in fingers:
        problems.append(f"thumb: '{thumb}' is not one of the fingers ({', '.join(fingers)})")
    seen: dict[str, str] = {}
    for name, chain in fingers.items():
        try:
            check_name(name, "finger")
        except TaxonomyError as exc:
            problems.append(str(exc))
        if not chain:
            problems.append(f"fingers.{name}: no links")
        for i, link in enumerate(chain):
            problem = link_problem(gripper, link)
            if problem:
                problems.append(f"fingers.{name}[{i}]: {problem}")
            elif link in seen:
                problems.append(f"fingers.{name}[{i}]: link '{link}' is also in finger '{seen[link]}'")
            seen.setdefault(link, name)
    if problems:
        raise TaxonomyError(format_problems(f"default taxonomy of {gripper.name}", problems))

    roles: dict[str, str] = {}
    free = [r for r in FINGER_ROLES if r not in fingers]
    for name in fingers:
        if name == thumb:
            continue
        if name in FINGER_ROLES:
            roles[name] = name
        elif free:
            roles[name] = free.pop(0)
    by_role = {role: name for name, role in roles.items()}
    if thumb is not None:
        by_role["thumb"] = thumb

    tree = _Tree.of(gripper)
    in_fingers = {lk for chain in fingers.values() for lk in chain}
    body = set(_palm_body(gripper, tree))
    # Rigid, finger-less parts of the palm (geometry below the palm without movable joints).
    rigid = set()
    for link in body:
        for child in tree.children.get(link, []):
            below = tree.subtree(child)
            if child not in body and not any(tree.movable(lk) for lk in below):
                rigid |= set(below)
    palm_links = [lk for lk in gripper.link_names if (lk in body or lk in rigid) and lk not in in_fingers]
    upper = _upper_palm(gripper, palm_links, fingers, thumb)

    whole = {name: Region(links=tuple(chain)) for name, chain in fingers.items()}
    distal = {name: Region(links=tuple(distal_links(gripper, chain))) for name, chain in fingers.items()}
    digits = [thumb] if thumb is not None else []
    digits += [by_role[r] for r in FINGER_ROLES if r in by_role]
    digits += [n for n in fingers if n not in digits]

    def pick(roles_wanted: Sequence[str]) -> dict[str, Region]:
        names = [by_role[r] for r in roles_wanted if r in by_role]
        return {n: whole[n] for n in digits if n in names}

    palm = {"palm": Region(links=tuple(palm_links))} if palm_links else {}
    upper_palm = {"upper_palm": Region(parts=(upper,))} if upper is not None else {}
    types = {
        "c1": {**palm, **{n: whole[n] for n in digits}},
        "c6": {n: distal[n] for n in digits},
        "f27": {**upper_palm, **pick(["thumb", "index", "middle", "ring"])},
        "f23": {n: whole[n] for n in digits},
        "f34": pick(["thumb", "index"]),
        "f29": {**upper_palm, **pick(["thumb", "index", "middle"])},
    }
    grasp_types = {
        name: GraspType(regions=regions, description=DEFAULT_TYPES[name]) for name, regions in types.items()
    }
    finger_text = "; ".join(f"{n} = {', '.join(fingers[n])}" for n in digits)
    description = (
        f"Default taxonomy of {gripper.name} (goag.hand.topology.default_taxonomy). Fingers: {finger_text}. "
        "Edit the regions here or in the workbench."
    )
    return Taxonomy(gripper, grasp_types, description, _where=f"default taxonomy of {gripper.name}")
