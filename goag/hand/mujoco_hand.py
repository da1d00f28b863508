"""The hand as MuJoCo sees it: the gripper's kinematic tree re-rooted at the palm, its collision
geometry as the simulators take it, and how deep its links cut into each other there.

:class:`HandSpec` (:func:`hand_spec`) is a picklable description (names, numbers and numpy arrays
only), so that worker processes can rebuild the hand without the gripper object (torch,
pytorch-kinematics): joint origins, axes and limits from the URDF, mimic/coupled joints with their
leader, locked joints baked into constant transforms, collision geometry (URDF primitives as
MuJoCo primitives, meshes as their convex hulls) and the link pairs whose contacts are excluded.
The physics test builds its scenes on it (`goag.eval.sim.mjcf`); the planner asks
:class:`HandCollisions` whether a planned hand's fingers cross, on that same geometry.
"""

from __future__ import annotations

import dataclasses
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import mujoco
import numpy as np
import trimesh

from ..errors import GripperError

PALM_PREFIX = "hand/"
"""Prefix of every hand body, joint and geom name (URDF names may clash with ours)."""
COMPILER_XML = '<compiler angle="radian" boundmass="1e-5" boundinertia="1e-10" inertiafromgeom="auto"/>'
"""The compiler settings of every MJCF the project writes (the hand alone, and the scenes)."""


class GripperLike(Protocol):
    """What the MJCF builder reads from a gripper (``goag.Gripper`` offers all of it).

    Optional extras, read when present: ``name``, ``palm_link`` (else ``config.palm_link``),
    ``link_meshes`` (geometry per link in the link frame: links missing there get no collision
    geometry, and a link whose URDF mesh file cannot be read falls back to the convex hull of
    its entry), ``urdf_path`` (to resolve mesh files), ``config.geometry`` ("collision" or
    "visual"), ``open_q`` (D,) (a reference pose for the contact exclusions).
    """

    @property
    def urdf(self) -> Any:
        """Parsed ``yourdfpy.URDF``."""
        ...

    @property
    def joint_names(self) -> Sequence[str]:
        """The D optimised joints, in planner order."""
        ...

    @property
    def movable_joint_names(self) -> Sequence[str]:
        """Every movable URDF joint (F ≥ D)."""
        ...

    @property
    def couplings(self) -> Mapping[str, tuple[str, float, float]]:
        """Follower joint → (leader, multiplier, offset), URDF mimic tags included."""
        ...

    @property
    def locked_joints(self) -> Mapping[str, float]:
        """Movable joints held at a constant [rad or m]."""
        ...


@dataclass(frozen=True, eq=False)
class GeomSpec:
    """One collision primitive of a link.

    ``kind`` is box, cylinder, sphere or mesh; ``size`` is MuJoCo's (box half-extents,
    cylinder (radius, half-length), sphere (radius,)); ``T_body_geom`` (4, 4) places it in the
    link frame; ``vertices`` (V, 3) are the convex hull's vertices in the geom frame (mesh only).
    """

    kind: str
    size: tuple[float, ...]
    T_body_geom: np.ndarray
    vertices: np.ndarray | None = None


@dataclass(frozen=True, eq=False)
class JointSpec:
    """A movable, unlocked joint at its body's origin.

    ``kind``: hinge or slide; ``axis`` (3,) in the body frame; ``limits`` (lower, upper) [rad or
    m] or None (continuous); ``leader``/``multiplier``/``offset``: the coupling of a follower
    (``leader`` None for an independent joint, which gets a servo).
    """

    name: str
    kind: str
    axis: np.ndarray
    limits: tuple[float, float] | None
    leader: str | None = None
    multiplier: float = 1.0
    offset: float = 0.0


@dataclass(frozen=True, eq=False)
class BodySpec:
    """One link as a MuJoCo body: pose ``T_parent_body`` (4, 4) at zero joint value (locked
    joints included), its joint (None: welded to the parent) and its geoms."""

    name: str
    parent: str | None
    T_parent_body: np.ndarray
    joint: JointSpec | None
    geoms: tuple[GeomSpec, ...]


@dataclass(frozen=True, eq=False)
class HandSpec:
    """A gripper as MuJoCo needs it; picklable (names, numbers and numpy arrays only).

    ``bodies`` list parents before children, the palm first (its ``T_parent_body`` is the
    identity: the palm frame is the mocap frame). ``joint_names`` are the D optimised joints,
    ``movable_joint_names`` the F movable ones; ``locked_joints`` maps a locked joint to its
    value; ``excluded_pairs`` are link pairs that never collide (parent/child, and pairs already
    touching at the reference pose).
    """

    name: str
    palm_link: str
    bodies: tuple[BodySpec, ...]
    joint_names: tuple[str, ...]
    movable_joint_names: tuple[str, ...]
    locked_joints: Mapping[str, float]
    excluded_pairs: tuple[tuple[str, str], ...] = ()
    notes: tuple[str, ...] = field(default=())

    @property
    def joints(self) -> dict[str, JointSpec]:
        """Every simulated (movable, unlocked) joint by name."""
        return {b.joint.name: b.joint for b in self.bodies if b.joint is not None}

    def full_values(self, q: np.ndarray | Sequence[float] | Mapping[str, float]) -> dict[str, float]:
        """Value of every movable joint [rad or m] from a grasp's joint values.

        ``q`` is (D,) in ``joint_names`` order, (F,) in ``movable_joint_names`` order (D takes
        precedence when D == F), or a mapping name → value holding at least the D joints.
        Followers of a (D,) input get ``offset + multiplier · leader``; locked joints their value.
        """
        if isinstance(q, Mapping):
            values = {str(k): float(v) for k, v in q.items()}
        else:
            arr = _as_numpy(q).reshape(-1)
            if len(arr) == len(self.joint_names):
                values = dict(zip(self.joint_names, arr.tolist(), strict=True))
            elif len(arr) == len(self.movable_joint_names):
                values = dict(zip(self.movable_joint_names, arr.tolist(), strict=True))
            else:
                raise GripperError(
                    f"{self.name}: joint values must have {len(self.joint_names)} entries (joint_names) or "
                    f"{len(self.movable_joint_names)} (movable_joint_names), got {len(arr)}"
                )
        missing = [n for n in self.joint_names if n not in values]
        if missing:
            raise GripperError(f"{self.name}: joint values miss {missing}")
        out = dict(values)
        for j in self.joints.values():
            if j.leader is not None and j.name not in values:
                out[j.name] = j.offset + j.multiplier * out[j.leader]
        out.update({k: float(v) for k, v in self.locked_joints.items()})
        return out


def _as_numpy(x: Any) -> np.ndarray:
    if hasattr(x, "detach"):
        x = x.detach().cpu().numpy()
    return np.asarray(x, dtype=np.float64)


def _fmt(values: Any) -> str:
    return " ".join(f"{float(v):.10g}" for v in np.asarray(values, dtype=np.float64).reshape(-1))


def _quat_wxyz(R: np.ndarray) -> np.ndarray:
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R, dtype=np.float64).reshape(-1))
    return q


def _axis_motion(kind: str, axis: np.ndarray, value: float) -> np.ndarray:
    """Transform of a joint's child frame at ``value`` (rotation about / translation along axis)."""
    T = np.eye(4)
    if kind == "prismatic":
        T[:3, 3] = axis * value
    else:
        T[:3, :3] = trimesh.transformations.rotation_matrix(value, axis)[:3, :3]
    return T


def _resolve_mesh_file(filename: str, urdf: Any, urdf_dir: Path | None) -> Path | None:
    name = filename[len("file://") :] if filename.startswith("file://") else filename
    candidates: list[Path] = []
    if name.startswith("package://"):
        inner = name[len("package://") :].partition("/")[2]
        for base in [urdf_dir, *(urdf_dir.parents if urdf_dir else [])]:
            if base is not None:
                candidates += [base / inner, base / name[len("package://") :]]
    else:
        path = Path(name)
        candidates.append(path if path.is_absolute() or urdf_dir is None else urdf_dir / path)
    handler = getattr(urdf, "_filename_handler", None)
    if handler is not None:
        try:
            candidates.append(Path(handler(filename)))
        except Exception:  # yourdfpy's handlers raise on names they cannot map
            pass
    return next((c for c in candidates if c.is_file()), None)


def _hull_vertices(mesh: trimesh.Trimesh) -> np.ndarray | None:
    try:
        hull = mesh.convex_hull
    except Exception:  # qhull fails on flat or degenerate meshes
        return None
    if len(hull.vertices) < 4 or hull.volume <= 1e-12:
        return None
    return np.asarray(hull.vertices, dtype=np.float64)


def _element_geom(element: Any, urdf: Any, urdf_dir: Path | None) -> GeomSpec | None:
    """A URDF collision/visual element as a GeomSpec; None when its mesh file cannot be read."""
    T = np.eye(4) if element.origin is None else np.asarray(element.origin, dtype=np.float64)
    g = element.geometry
    if g.box is not None:
        return GeomSpec("box", tuple(float(s) / 2 for s in g.box.size), T)
    if g.cylinder is not None:
        return GeomSpec("cylinder", (float(g.cylinder.radius), float(g.cylinder.length) / 2), T)
    if g.sphere is not None:
        return GeomSpec("sphere", (float(g.sphere.radius),), T)
    if g.mesh is not None:
        path = _resolve_mesh_file(g.mesh.filename, urdf, urdf_dir)
        if path is None:
            return None
        mesh = trimesh.load(str(path), force="mesh")
        if not isinstance(mesh, trimesh.Trimesh):
            return None
        if g.mesh.scale is not None:
            mesh.apply_scale(np.broadcast_to(np.asarray(g.mesh.scale, dtype=np.float64), (3,)))
        vertices = _hull_vertices(mesh)
        return None if vertices is None else GeomSpec("mesh", (), T, vertices)
    return None


def _merge_capsules(geoms: list[GeomSpec]) -> tuple[GeomSpec, ...]:
    """Drop degenerate and duplicate primitives; a cylinder capped by two spheres of its radius
    (how URDF writes a capsule) becomes one MuJoCo capsule: the same shape, cheaper contacts."""
    kept = [g for g in geoms if g.kind == "mesh" or min(g.size) > 1e-9]
    unique: list[GeomSpec] = []
    for g in kept:
        same = any(
            u.kind == g.kind == "sphere"
            and np.allclose(u.size, g.size)
            and np.allclose(u.T_body_geom, g.T_body_geom)
            for u in unique
        )
        if not same:
            unique.append(g)
    used: set[int] = set()
    out: list[GeomSpec] = []
    for i, g in enumerate(unique):
        if g.kind != "cylinder":
            continue
        radius, half = g.size
        caps = []
        for sign in (1.0, -1.0):
            end = (g.T_body_geom @ np.array([0.0, 0.0, sign * half, 1.0]))[:3]
            for k, s in enumerate(unique):
                if (
                    k not in used
                    and s.kind == "sphere"
                    and abs(s.size[0] - radius) <= 1e-6 * max(radius, 1e-3)
                ):
                    if np.linalg.norm(s.T_body_geom[:3, 3] - end) <= 1e-6:
                        caps.append(k)
                        break
        if len(caps) == 2 and caps[0] != caps[1]:
            used.update([i, *caps])
            out.append(GeomSpec("capsule", (radius, half), g.T_body_geom))
    out += [g for i, g in enumerate(unique) if i not in used]
    return tuple(out)


def _link_geoms(
    link: Any, urdf: Any, urdf_dir: Path | None, link_mesh: trimesh.Trimesh | None, geometry: str
) -> tuple[tuple[GeomSpec, ...], str | None]:
    """Geoms of one link, and a note when the link fell back to the hull of ``link_mesh``."""
    primary, fallback = (
        (link.collisions, link.visuals) if geometry == "collision" else (link.visuals, link.collisions)
    )
    elements = primary or fallback
    geoms = [_element_geom(e, urdf, urdf_dir) for e in elements]
    if all(g is not None for g in geoms) and geoms:
        return _merge_capsules([g for g in geoms if g is not None]), None
    if link_mesh is not None:
        vertices = _hull_vertices(link_mesh)
        if vertices is not None:
            return (
                GeomSpec("mesh", (), np.eye(4), vertices),
            ), f"link '{link.name}': convex hull of link_meshes"
    return (), (f"link '{link.name}': geometry unreadable, no collision geometry" if elements else None)


def self_penetration(
    spec: HandSpec, configurations: Sequence[Mapping[str, float]]
) -> list[dict[tuple[str, str], float]]:
    """Per configuration (joint name → value, missing joints at 0), the link pairs of the hand
    alone that interpenetrate, with MuJoCo's depth [m] (> 0) on the collision geometry the
    simulator uses; pairs the model excludes from colliding are left out, pair names sorted."""
    return HandCollisions(spec).pair_depths(configurations)


class HandCollisions:
    """The hand alone as MuJoCo collides it (`hand_spec`'s geoms, its excluded pairs), compiled
    once, for asking how deep its links cut into each other at given joint values.

    MuJoCo's depth between two convex geoms is their penetration depth (the least translation that
    separates them). The planner's own pair test (`goag.hand.gripper.Gripper.pair_penetration`)
    reads the deepest of a few hundred surface samples instead, which misses shallow crossings of
    rounded links such as two fingertips; this is the measure a planned grasp's crossing is judged by.
    """

    def __init__(self, spec: HandSpec):
        self.spec = spec
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            self.model = mujoco.MjModel.from_xml_string(hand_only_xml(spec))
        self.data = mujoco.MjData(self.model)
        m = self.model
        self._qpos = {
            name: int(m.jnt_qposadr[jid])
            for name in spec.movable_joint_names
            if (jid := mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, PALM_PREFIX + name)) >= 0
        }
        self._body = [
            mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, int(m.geom_bodyid[g]))[len(PALM_PREFIX) :]
            for g in range(m.ngeom)
        ]

    def _contacts(self, values: Mapping[str, float]) -> list[tuple[int, int, float]]:
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        for name, value in values.items():
            address = self._qpos.get(name)
            if address is not None:
                d.qpos[address] = value
        mujoco.mj_forward(m, d)
        return [(int(c.geom[0]), int(c.geom[1]), -float(c.dist)) for c in d.contact[: d.ncon] if c.dist < 0]

    def pair_depths(
        self, configurations: Sequence[Mapping[str, float]]
    ) -> list[dict[tuple[str, str], float]]:
        """`self_penetration` of each configuration."""
        out: list[dict[tuple[str, str], float]] = []
        for values in configurations:
            depth: dict[tuple[str, str], float] = {}
            for g1, g2, d in self._contacts(values):
                a, b = self._body[g1], self._body[g2]
                key = (min(a, b), max(a, b))
                depth[key] = max(depth.get(key, 0.0), d)
            out.append(depth)
        return out

    def deepest(self, q: np.ndarray) -> np.ndarray:
        """(B,) the deepest penetration [m] between two links of the hand (0 when none touch) at
        joint values q (B, D) in ``spec.joint_names`` order (followers and locked joints follow)."""
        rows = np.asarray(q, dtype=np.float64).reshape(len(q), -1)
        return np.array(
            [max((d for _, _, d in self._contacts(self.spec.full_values(row))), default=0.0) for row in rows]
        )


def hand_spec(gripper: GripperLike, palm_link: str | None = None) -> HandSpec:
    """Extract the :class:`HandSpec` of a gripper (``goag.Gripper`` or any :class:`GripperLike`).

    The tree is re-rooted at ``palm_link`` (default ``gripper.palm_link`` or
    ``gripper.config.palm_link``): links between the palm and the URDF root hang below the palm
    through inverted constant transforms, which needs every joint on that path fixed or locked.
    """
    urdf = gripper.urdf
    robot = urdf.robot
    config = getattr(gripper, "config", None)
    if palm_link is None:
        palm_link = getattr(gripper, "palm_link", None) or getattr(config, "palm_link", None)
    links = {link.name: link for link in robot.links}
    if palm_link is None or palm_link not in links:
        raise GripperError(f"palm link '{palm_link}' is not a link of the URDF (links: {sorted(links)})")
    name = str(getattr(gripper, "name", robot.name))
    joint_names = tuple(gripper.joint_names)
    movable = tuple(gripper.movable_joint_names)
    couplings = {str(k): (str(v[0]), float(v[1]), float(v[2])) for k, v in gripper.couplings.items()}
    locked = {str(k): float(v) for k, v in gripper.locked_joints.items()}
    for follower, (leader, mult, off) in list(couplings.items()):
        if leader in locked:
            locked[follower] = off + mult * locked[leader]
            del couplings[follower]
    unclaimed = [n for n in movable if n not in joint_names and n not in couplings and n not in locked]
    if unclaimed:
        raise GripperError(f"{name}: movable joints {unclaimed} are neither optimised, coupled nor locked")

    urdf_path = getattr(gripper, "urdf_path", None)
    urdf_dir = Path(urdf_path).parent if urdf_path is not None else None
    link_meshes = getattr(gripper, "link_meshes", None)
    geometry = str(getattr(config, "geometry", "collision"))
    notes: list[str] = []

    adjacency: dict[str, list[tuple[Any, bool]]] = {n: [] for n in links}
    for j in robot.joints:
        if j.type in ("floating", "planar"):
            raise GripperError(
                f"{name}: joint '{j.name}' is {j.type}; only fixed/revolute/continuous/prismatic"
            )
        adjacency[j.parent].append((j, True))
        adjacency[j.child].append((j, False))

    def constant(j: Any) -> bool:
        return j.type == "fixed" or j.name in locked

    def origin(j: Any) -> np.ndarray:
        T = np.eye(4) if j.origin is None else np.asarray(j.origin, dtype=np.float64)
        if j.name in locked:
            axis = np.asarray(j.axis if j.axis is not None else (1.0, 0.0, 0.0), dtype=np.float64)
            T = T @ _axis_motion(j.type, axis, locked[j.name])
        return T

    bodies: list[BodySpec] = []
    seen = {palm_link}
    queue: list[tuple[str, str | None, np.ndarray, JointSpec | None]] = [(palm_link, None, np.eye(4), None)]
    while queue:
        link_name, parent, T, joint = queue.pop(0)
        mesh = None if link_meshes is None else link_meshes.get(link_name)
        if link_meshes is not None and mesh is None:
            geoms: tuple[GeomSpec, ...] = ()
        else:
            geoms, note = _link_geoms(links[link_name], urdf, urdf_dir, mesh, geometry)
            if note:
                notes.append(note)
        bodies.append(BodySpec(link_name, parent, T, joint, geoms))
        for j, forward in adjacency[link_name]:
            other = j.child if forward else j.parent
            if other in seen:
                continue
            seen.add(other)
            if forward:
                joint_spec = None
                if not constant(j):
                    lim = j.limit
                    limits = None
                    if (
                        j.type != "continuous"
                        and lim is not None
                        and lim.lower is not None
                        and lim.upper is not None
                    ):
                        limits = (float(lim.lower), float(lim.upper))
                    leader, mult, off = couplings.get(j.name, (None, 1.0, 0.0))
                    axis = np.asarray(j.axis if j.axis is not None else (1.0, 0.0, 0.0), dtype=np.float64)
                    joint_spec = JointSpec(
                        j.name,
                        "slide" if j.type == "prismatic" else "hinge",
                        axis / np.linalg.norm(axis),
                        limits,
                        leader,
                        mult,
                        off,
                    )
                queue.append((other, link_name, origin(j), joint_spec))
            else:
                if not constant(j):
                    raise GripperError(
                        f"{name}: joint '{j.name}' lies between the palm '{palm_link}' and the URDF root and is "
                        "movable; lock it (locked_joints) or choose a palm link above it"
                    )
                queue.append((other, link_name, np.linalg.inv(origin(j)), None))

    parent_pairs = {(min(b.name, b.parent), max(b.name, b.parent)) for b in bodies if b.parent is not None}
    spec = HandSpec(
        name,
        palm_link,
        tuple(bodies),
        joint_names,
        movable,
        locked,
        tuple(sorted(parent_pairs)),
        tuple(notes),
    )

    references: list[Mapping[str, float]] = []
    zero = []
    for j in spec.joints.values():
        lo, hi = j.limits if j.limits is not None else (0.0, 0.0)
        zero.append(min(max(0.0, lo), hi))
    zero_values = dict(zip(spec.joints, zero, strict=True))
    references.append(spec.full_values({n: zero_values.get(n, 0.0) for n in joint_names}))
    open_q = getattr(gripper, "open_q", None)
    if open_q is not None:
        references.append(spec.full_values(_as_numpy(open_q).reshape(-1)))
    touching = {pair for depths in self_penetration(spec, references) for pair in depths}
    return dataclasses.replace(spec, excluded_pairs=tuple(sorted(parent_pairs | touching)))


def _geom_xml(geom: GeomSpec, name: str, mesh_name: str | None, extra: str) -> str:
    pos, quat = geom.T_body_geom[:3, 3], _quat_wxyz(geom.T_body_geom[:3, :3])
    shape = (
        f'type="mesh" mesh="{mesh_name}"'
        if geom.kind == "mesh"
        else f'type="{geom.kind}" size="{_fmt(geom.size)}"'
    )
    return f'<geom name="{name}" {shape} pos="{_fmt(pos)}" quat="{_fmt(quat)}" {extra}/>'


def hand_body_xml(
    spec: HandSpec, joint_attributes: Callable[[JointSpec], str] = lambda joint: "", geom_attributes: str = ""
) -> tuple[list[str], str]:
    """The mesh assets and the palm's body tree (the palm a mocap body) of the hand's MJCF;
    ``joint_attributes`` adds to each joint's tag (damping, armature), ``geom_attributes`` to
    each geom's."""
    assets: list[str] = []
    children: dict[str | None, list[BodySpec]] = {}
    for b in spec.bodies:
        children.setdefault(b.parent, []).append(b)

    def body_xml(b: BodySpec, depth: int) -> str:
        pad = "  " * depth
        lines = []
        if b.parent is None:
            lines.append(f'{pad}<body name="{PALM_PREFIX}{b.name}" mocap="true">')
        else:
            T = b.T_parent_body
            lines.append(
                f'{pad}<body name="{PALM_PREFIX}{b.name}" pos="{_fmt(T[:3, 3])}" quat="{_fmt(_quat_wxyz(T[:3, :3]))}">'
            )
        j = b.joint
        if j is not None:
            limit = f'limited="true" range="{_fmt(j.limits)}"' if j.limits is not None else 'limited="false"'
            lines.append(
                f'{pad}  <joint name="{PALM_PREFIX}{j.name}" type="{j.kind}" axis="{_fmt(j.axis)}" {limit} '
                f"{joint_attributes(j)}/>"
            )
        for k, g in enumerate(b.geoms):
            mesh_name = None
            if g.kind == "mesh":
                mesh_name = f"{PALM_PREFIX}{b.name}/mesh{k}"
                assets.append(f'<mesh name="{mesh_name}" vertex="{_fmt(g.vertices)}"/>')
            lines.append(pad + "  " + _geom_xml(g, f"{PALM_PREFIX}{b.name}/{k}", mesh_name, geom_attributes))
        for c in children.get(b.name, []):
            lines.append(body_xml(c, depth + 1))
        lines.append(f"{pad}</body>")
        return "\n".join(lines)

    return assets, body_xml(children[None][0], 2)


def excluded_pairs_xml(spec: HandSpec) -> list[str]:
    """The ``<exclude>`` tags of the link pairs that never collide."""
    return [
        f'<exclude body1="{PALM_PREFIX}{a}" body2="{PALM_PREFIX}{b}"/>'
        for a, b in spec.excluded_pairs
        if a != b
    ]


def hand_only_xml(spec: HandSpec) -> str:
    """MJCF of the hand alone, for collision queries (`HandCollisions`): no actuators, no physics."""
    assets, palm = hand_body_xml(spec)
    excludes = excluded_pairs_xml(spec)
    contact = ["  <contact>", *excludes, "  </contact>"] if excludes else []
    return "\n".join(
        [
            f'<mujoco model="{spec.name}-hand">',
            f"  {COMPILER_XML}",
            "  <asset>",
            *assets,
            "  </asset>",
            "  <worldbody>",
            palm,
            "  </worldbody>",
            *contact,
            "</mujoco>",
        ]
    )
