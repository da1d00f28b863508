"""Grippers from URDF: kinematics, link geometry and the handprint.

A gripper is a data entry, a folder ``grippers/<name>/`` holding ``gripper.toml`` (the config
below), a URDF (with its meshes) and ``taxonomy.json``. Core code never branches on a gripper's
name: everything specific to a hand lives in its config.

Frames: every pose and point returned here is in the **palm frame**, the frame of the config's
``palm_link``; ``T_palm_link`` is the pose of a link in it.
"""

from __future__ import annotations

import copy
import hashlib
import math
import re
import threading
import tomllib
import warnings
import xml.etree.ElementTree as ElementTree
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
import pytorch_kinematics as pk
import pytorch_kinematics.urdf_parser_py.xml_reflection as _xml_reflection
import pytorch_kinematics.urdf_parser_py.xml_reflection.core as _xml_core
import torch
import trimesh
import yourdfpy
from jaxtyping import Float
from scipy.spatial import QhullError
from torch import Tensor

from ..errors import GripperError
from ..paths import GRIPPERS_ROOT as GRIPPERS_ROOT
from .motion_bounds import ChainJoint, PointClusters, cluster_points, joint_reach

if TYPE_CHECKING:
    from .mujoco_hand import HandCollisions

CONFIG_FILE = "gripper.toml"


@dataclass(frozen=True)
class GripperConfig:
    """Everything specific to one gripper; read from ``grippers/<name>/gripper.toml``."""

    name: str
    """Registry name of the gripper (the folder name)."""
    urdf: str
    """URDF file, relative to the gripper folder."""
    palm_link: str
    """Link whose frame is the palm frame (the networks' canonical frame)."""
    palm_normal: tuple[float, float, float]
    """Unit direction the palm faces (towards the grasped object), in the palm frame."""
    palm_center: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Point of the palm surface, in the palm frame [m], that sampled palm poses put on the
    object's dilated hull (the palm frame's origin is often elsewhere, e.g. at the knuckles).
    Put it on the outermost palm-side surface at the open pose (knuckles included), or grasps
    start inside the object; ``goag gripper check`` reports how far in front of it the hand
    reaches (:func:`goag.hand.derive.palm_clearance`)."""
    handprint_threshold: float = 0.0
    """Keep handprint points whose normal has a dot product with ``palm_normal`` above this,
    measured at ``reference_pose`` (pads and the inner sides of the fingers)."""
    handprint_points: int = 2048
    """Number of handprint points N."""
    surface_points: int = 2048
    """Number of whole-surface points (used for penetration energies)."""
    geometry: str = "collision"
    """URDF geometry used for the gripper surface: ``collision`` or ``visual`` (the other is
    the fallback for links that lack it)."""
    ignored_links: tuple[str, ...] = ()
    """Links left out of the handprint, the surface and collisions (e.g. a forearm)."""
    locked_joints: Mapping[str, float] = field(default_factory=dict)
    """Movable joints held at a constant value and not optimised (e.g. a wrist) [rad or m]."""
    couplings: Mapping[str, tuple[str, float, float]] = field(default_factory=dict)
    """Extra couplings ``follower -> (leader, multiplier, offset)``, on top of URDF mimic tags."""
    open_pose: Mapping[str, float] = field(default_factory=dict)
    """Joint values of the straight/open hand the optimiser starts from (missing joints: 0
    clipped to the limits)."""
    reference_pose: Mapping[str, float] = field(default_factory=dict)
    """Joint values at which the handprint's facing test is made (default: ``open_pose``)."""
    closing: Mapping[str, int] = field(default_factory=dict)
    """Per optimised joint, the sign of the motion that closes it on an object: +1, −1, or 0 for
    a spread or wrist joint that the planner's closing stage (:mod:`goag.plan.closing`) holds
    still. Joints not listed take the direction derived from the kinematics
    (:func:`goag.hand.derive.derived_closing_directions`). The physics protocols derive their own
    signs per grasp (`goag.eval.sim.controller`)."""
    self_penetration_margin: float = 0.025
    """Safety distance ε between link bounding-box centres in the self-penetration energy [m]."""
    workspace_points: int = 8192
    """Number of workspace basis points M."""
    workspace_configs: int = 2000
    """Random configurations whose handprints are pooled to build the workspace."""
    seed: int = 0
    """Seed of every random sampling tied to the gripper (handprint, workspace)."""
    train_configs: int = 1500
    """Joint configurations in ``goag train``'s training data for this hand (its default; each gives
    grasp types × contact sets samples). A hand with many joints may need more hand shapes for its
    prior to transfer to objects (docs/results/prior_factors.md)."""

    @staticmethod
    def from_toml(path: Path) -> GripperConfig:
        """Read and validate a ``gripper.toml``; every problem is reported at once."""
        try:
            raw = tomllib.loads(path.read_text())
        except FileNotFoundError as exc:
            raise GripperError(f"{path}: no gripper config (expected a {CONFIG_FILE} file)") from exc
        except tomllib.TOMLDecodeError as exc:
            raise GripperError(f"{path}: not valid TOML: {exc}") from exc
        known = {f for f in GripperConfig.__dataclass_fields__}
        problems = [f"unknown key '{k}' (known: {', '.join(sorted(known))})" for k in raw if k not in known]
        for key in ("urdf", "palm_link", "palm_normal"):
            if key not in raw:
                problems.append(f"missing required key '{key}'")
        configs = raw.get("train_configs", 1)
        if isinstance(configs, bool) or not isinstance(configs, int) or configs < 1:
            problems.append(f"train_configs must be a whole number >= 1, got {configs!r}")
        raw.setdefault("name", path.parent.name)
        normal = raw.get("palm_normal")
        if normal is not None:
            if (
                not isinstance(normal, list)
                or len(normal) != 3
                or not all(isinstance(v, int | float) for v in normal)
            ):
                problems.append(f"palm_normal must be a list of 3 numbers, got {normal!r}")
            elif math.sqrt(sum(v * v for v in normal)) < 1e-9:
                problems.append("palm_normal must not be the zero vector")
        couplings = raw.get("couplings", {})
        for follower, spec in couplings.items():
            if isinstance(spec, dict):
                spec = [spec.get("leader"), spec.get("multiplier", 1.0), spec.get("offset", 0.0)]
            if not (isinstance(spec, list) and len(spec) == 3 and isinstance(spec[0], str)):
                problems.append(
                    f"couplings.{follower} must be {{leader = '<joint>', multiplier = 1.0, offset = 0.0}}"
                )
            else:
                couplings[follower] = (spec[0], float(spec[1]), float(spec[2]))
        if problems:
            raise GripperError(f"{path}: " + "; ".join(problems))
        n = np.asarray(raw["palm_normal"], dtype=float)
        raw["palm_normal"] = tuple(float(v) for v in n / np.linalg.norm(n))
        raw["ignored_links"] = tuple(raw.get("ignored_links", ()))
        center = raw.get("palm_center", (0.0, 0.0, 0.0))
        if not (isinstance(center, list | tuple) and len(center) == 3):
            raise GripperError(f"{path}: palm_center must be a list of 3 numbers [m], got {center!r}")
        raw["palm_center"] = tuple(float(v) for v in center)
        raw["couplings"] = couplings
        closing = raw.get("closing", {})
        if not isinstance(closing, dict) or any(
            isinstance(v, bool) or v not in (-1, 0, 1) for v in closing.values()
        ):
            raise GripperError(f"{path}: [closing] must map joint names to +1, -1 or 0, got {closing!r}")
        raw["closing"] = {str(k): int(v) for k, v in closing.items()}
        return GripperConfig(**raw)


class Handprint(NamedTuple):
    """Points with outward unit normals on the gripper surface, in their links' frames."""

    points: Tensor
    """(N, 3) positions in the frame of their link [m]."""
    normals: Tensor
    """(N, 3) outward unit normals in the frame of their link."""
    link_index: Tensor
    """(N,) long, index into ``Gripper.link_names``."""


class PosedPoints:
    """Points with normals on their links (a template, or an evenly spread subset of it), posed by
    the link poses of a batch of grasps: the one way the package poses hand points.

    The posing is one (B, 3, 4L) × (4L, n) product against a sparse-by-construction matrix holding
    each point's homogeneous coordinates in its link's four rows (normals: with a 0 for the
    translation): much faster on the CPU than gathering a pose per point.
    """

    def __init__(self, template: Handprint, num_links: int, samples: int | None = None):
        N = len(template.points)
        n = N if samples is None else min(samples, N)
        keep = torch.linspace(0, N - 1, n, device=template.points.device).round().long()
        self.points = template.points[keep]
        """(n, 3) the points in their links' frames [m]."""
        self.normals = template.normals[keep]
        """(n, 3) their unit normals, link frames."""
        self.links = template.link_index[keep]
        """(n,) their links (index into ``Gripper.link_names``)."""
        self.scale = N / n
        """N / n: a sum over the n points times this estimates the sum over all N."""
        self.num_links = num_links
        self.matrix = self._matrix(torch.cat([self.points, torch.ones_like(self.points[:, :1])], dim=1))
        self._normal_matrix: Tensor | None = None

    def _matrix(self, homogeneous: Tensor) -> Tensor:
        n = len(homogeneous)
        matrix = torch.zeros(self.num_links, 4, n, device=homogeneous.device, dtype=homogeneous.dtype)
        matrix[self.links, :, torch.arange(n, device=homogeneous.device)] = homogeneous
        return matrix.reshape(self.num_links * 4, n)

    def _product(self, poses: Tensor, matrix: Tensor) -> Tensor:
        B = poses.shape[0]
        rows = poses[:, :, :3, :].permute(0, 2, 1, 3).reshape(B, 3, self.num_links * 4)
        return (rows @ matrix).transpose(1, 2)

    def posed(self, poses: Tensor) -> Tensor:
        """(B, n, 3) the points under link poses (B, L, 4, 4) (in the poses' parent frame)."""
        return self._product(poses, self.matrix)

    def posed_normals(self, poses: Tensor) -> Tensor:
        """(B, n, 3) the normals under link poses (B, L, 4, 4) (rotated only)."""
        if self._normal_matrix is None:
            self._normal_matrix = self._matrix(
                torch.cat([self.normals, torch.zeros_like(self.normals[:, :1])], dim=1)
            )
        return self._product(poses, self._normal_matrix)


def available_grippers(root: Path = GRIPPERS_ROOT) -> list[str]:
    """Names of the grippers registered under ``root`` (folders with a ``gripper.toml``)."""
    if not root.is_dir():
        return []
    return sorted(p.parent.name for p in root.glob(f"*/{CONFIG_FILE}"))


def _origin_matrix(origin: np.ndarray | None) -> np.ndarray:
    return np.eye(4) if origin is None else np.asarray(origin, dtype=float)


class MeshResolver:
    """Finds mesh files named in a URDF: relative, absolute, ``file://`` and ``package://``."""

    def __init__(self, urdf_path: Path, search_roots: Sequence[Path] = ()):
        self.urdf_dir = urdf_path.parent
        self.roots = [self.urdf_dir, *search_roots]

    def candidates(self, filename: str) -> list[Path]:
        name = filename
        if name.startswith("file://"):
            name = name[len("file://") :]
        if name.startswith("package://"):
            rest = name[len("package://") :]
            package, _, inner = rest.partition("/")
            out: list[Path] = []
            # A package folder can be the URDF folder itself, any parent of it, or a sibling.
            for base in [self.urdf_dir, *self.urdf_dir.parents]:
                out.append(base / inner)
                out.append(base / package / inner)
                if base.name == package:
                    out.append(base / inner)
            for root in self.roots:
                out.append(root / inner)
                out.append(root / package / inner)
            return out
        path = Path(name)
        if path.is_absolute():
            return [path]
        return [root / path for root in self.roots]

    def resolve(self, filename: str) -> Path | None:
        for candidate in self.candidates(filename):
            if candidate.is_file():
                return candidate
        return None


def _load_mesh_file(path: Path) -> trimesh.Trimesh:
    loaded = trimesh.load(str(path), force="mesh", process=True)
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        raise GripperError(f"mesh file {path} holds no triangles")
    return loaded


def _geometry_mesh(
    geometry: yourdfpy.Geometry, resolver: MeshResolver, where: str
) -> tuple[trimesh.Trimesh, Path | None]:
    """The mesh of one URDF geometry element, and the mesh file it was read from (None for the
    primitive shapes, which the URDF itself describes)."""
    if geometry.box is not None:
        return trimesh.creation.box(extents=np.asarray(geometry.box.size, dtype=float)), None
    if geometry.cylinder is not None:
        cylinder = trimesh.creation.cylinder(
            radius=float(geometry.cylinder.radius), height=float(geometry.cylinder.length), sections=24
        )
        return cylinder, None
    if geometry.sphere is not None:
        return trimesh.creation.icosphere(subdivisions=2, radius=float(geometry.sphere.radius)), None
    if geometry.mesh is not None:
        path = resolver.resolve(geometry.mesh.filename)
        if path is None:
            tried = ", ".join(str(p) for p in resolver.candidates(geometry.mesh.filename)[:4])
            raise GripperError(
                f"{where}: mesh file '{geometry.mesh.filename}' not found (looked at {tried}, …)"
            )
        mesh = _load_mesh_file(path)
        if geometry.mesh.scale is not None:
            scale = np.broadcast_to(np.asarray(geometry.mesh.scale, dtype=float), (3,))
            mesh.apply_scale(scale)
        return mesh, path
    raise GripperError(f"{where}: geometry has no box, cylinder, sphere or mesh")


SELF_COLLISION_POINTS = 256
"""Most test points per link of the self-collision test (`Gripper.pair_penetration_at`)."""
SELF_COLLISION_EDGE_POINTS = 192
"""Of those, most points along the link's sharp edges and at its corners, where two crossing
boxes or hulls cut deepest into each other."""
SELF_COLLISION_PLANES = 128
"""Most planes per link hull in the self-collision test (`_outer_planes`)."""


COARSE_SELF_COLLISION = (64, 48, 32)
"""Points, of which edge points, and planes per link of the coarse self-collision test."""
SCREENING_PLANES = 16
"""Planes per link of `Gripper.hull_clearance`'s first pass (half as many for the coarse pair test's)."""
_SCREEN_SLACK = 1e-6
"""[m] by which a screened pair bound may fall below the pair's depth through rounding (the
screen multiplies in another order): pairs screened within it of touching are still searched."""


def _self_collision_points(
    mesh: trimesh.Trimesh,
    rng: np.random.Generator,
    num_points: int = SELF_COLLISION_POINTS,
    edge_points: int = SELF_COLLISION_EDGE_POINTS,
) -> np.ndarray:
    """Test points on one link: along its sharp edges and corners every 3 mm (or sparser, to
    stay within ``edge_points``), then area-uniform samples up to ``num_points``."""
    edge, _, _ = sample_sharp_edges([mesh], COLLISION_EDGE_SPACING, edge_points)
    if len(edge) > edge_points:
        edge = edge[rng.choice(len(edge), edge_points, replace=False)]
    area, _, _ = _sample_surface([mesh], num_points - len(edge), rng)
    return np.concatenate([edge, area])


def _outer_planes(hull: trimesh.Trimesh, limit: int = SELF_COLLISION_PLANES) -> np.ndarray:
    """(F, 4) planes ``n·x = d`` of a convex hull: its faces when there are at most ``limit``
    distinct ones; else support planes of the hull (an outer approximation that never misses a
    penetration) along the normals of its largest flat facets and along directions spread over
    the sphere, within about 2 % of the hull's radius of it."""
    n = np.asarray(hull.face_normals)
    planes = np.unique(np.round(np.c_[n, np.einsum("fi,fi->f", n, hull.triangles[:, 0])], 7), axis=0)
    if len(planes) <= limit:
        return planes
    facets = np.asarray(hull.facets_normal).reshape(-1, 3)[np.argsort(hull.facets_area)[::-1][: limit // 4]]
    k = limit - len(facets)
    i = np.arange(k) + 0.5
    z, phi = 1 - 2 * i / k, np.pi * (1 + 5**0.5) * i  # a Fibonacci sphere
    spread = np.c_[np.sqrt(1 - z**2) * np.cos(phi), np.sqrt(1 - z**2) * np.sin(phi), z]
    directions = np.concatenate([facets, spread])
    support = (np.asarray(hull.vertices) @ directions.T).max(axis=0)
    return np.c_[directions, support]


def _spread_planes(planes: Tensor, counts: Tensor, k: int) -> Tensor:
    """(L, k, 4): per link, ``k`` of its real planes, the first ``counts`` (L,) of ``planes``
    (L, F, 4): the first one and then each the farthest in normal from those taken; a link with
    fewer repeats its first."""
    picked = []
    for pl, count in zip(planes, counts.tolist(), strict=True):
        real = torch.arange(count)
        chosen = [int(real[0])]
        gap = (pl[real, :3] - pl[chosen[0], :3]).norm(dim=1)
        while len(chosen) < min(k, len(real)):
            chosen.append(int(real[gap.argmax()]))
            gap = torch.minimum(gap, (pl[real, :3] - pl[chosen[-1], :3]).norm(dim=1))
        chosen += chosen[:1] * (k - len(chosen))
        picked.append(pl[chosen])
    return torch.stack(picked)


def _plane_values(local: Tensor, link: Tensor, planes: Tensor, widths: Tensor) -> Tensor:
    """(m,) ``max_f (n_f·x − d_f)`` of points ``local`` (m, 3), each in the frame of its link
    ``link`` (m,), over that link's planes ``planes[link]`` (L, F, 4), the first ``widths[link]``
    of them ((L,), the rest padding): grouped by link, each group one product with its link's
    planes."""
    value = torch.empty(len(local), dtype=local.dtype, device=local.device)
    order = torch.argsort(link)
    counts = torch.bincount(link, minlength=len(planes)).tolist()
    chunk = max(1, (1 << 22) // planes.shape[1])
    start = 0
    for index, count in enumerate(counts):
        pl = planes[index, : int(widths[index])]
        for rows in torch.split(order[start : start + count], chunk):
            value[rows] = (local[rows] @ pl[:, :3].T - pl[:, 3]).amax(dim=1)
        start += count
    return value


def _convex_solid(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """The convex hull of a mesh element; the mesh itself when it is flat (qhull finds no hull,
    and the simulator then gives the element no collision geometry either)."""
    try:
        hull = mesh.convex_hull
    except (QhullError, ValueError, IndexError):
        return mesh
    return hull if len(hull.faces) >= 4 and hull.volume > 1e-12 else mesh


def _merge_parts(parts: Sequence[trimesh.Trimesh]) -> trimesh.Trimesh:
    """One mesh for the geometry elements of a link.

    Overlapping closed parts (a capsule written as a cylinder and two spheres, several boxes) are
    merged by a boolean union, so that no surface sample lies buried inside another part of the
    same link (such samples would face nowhere and sit inside the hand). Open meshes cannot be
    unioned and are concatenated as they are.
    """
    if len(parts) == 1:
        return parts[0]
    if all(part.is_volume for part in parts):
        try:
            union = trimesh.boolean.union(list(parts), engine="manifold")
            if isinstance(union, trimesh.Trimesh) and len(union.faces) > 0:
                return union
        except Exception:  # a missing or failing boolean engine: fall back to the plain concatenation
            pass
    return trimesh.util.concatenate(list(parts))


MOVABLE_JOINT_TYPES = ("revolute", "continuous", "prismatic")
"""URDF joint types that move; a gripper needs at least one."""


def _tree_problems(robot: yourdfpy.Robot) -> tuple[str | None, list[str]]:
    """The root link of the kinematic tree, and every problem that stops the links from forming
    one tree (unknown links, two parents, several roots, loops); no root when there are problems."""
    links = {link.name for link in robot.links}
    problems = []
    parent_of: dict[str, str] = {}
    for joint in robot.joints:
        for role, link in (("parent", joint.parent), ("child", joint.child)):
            if link not in links:
                problems.append(f"joint '{joint.name}' names unknown {role} link '{link}'")
        if joint.child in parent_of:
            problems.append(
                f"link '{joint.child}' has two parents ('{parent_of[joint.child]}' and '{joint.parent}'): "
                "a kinematic loop, which URDF cannot express"
            )
        parent_of[joint.child] = joint.parent
    roots = sorted(links - set(parent_of))
    if not roots:
        problems.append("every link has a parent: the joints form a loop")
    elif len(roots) > 1:
        problems.append(f"several root links ({', '.join(roots)}): the links are not one tree")
    for start in parent_of:
        seen = {start}
        link = start
        while link in parent_of:
            link = parent_of[link]
            if link in seen:
                problems.append(f"joints form a loop through link '{link}'")
                break
            seen.add(link)
    if problems:
        return None, sorted(set(problems))
    return roots[0], []


def _kinematic_problems(robot: yourdfpy.Robot, palm_link: str | None = None) -> tuple[str | None, list[str]]:
    """The root link and every problem of a parsed URDF's kinematics that stops it from loading as
    a gripper: the tree (:func:`_tree_problems`), a ``palm_link`` that is not a link, no movable
    joint, floating or planar joints. The one check of both the loader and :func:`urdf_problems`."""
    root, problems = _tree_problems(robot)
    links = sorted(link.name for link in robot.links)
    if palm_link is not None and palm_link not in links:
        problems.append(f"palm_link '{palm_link}' is not a link (links: {', '.join(links)})")
    if not any(j.type in MOVABLE_JOINT_TYPES for j in robot.joints):
        problems.append("no movable joints (revolute, continuous or prismatic); a gripper needs one")
    for joint in robot.joints:
        if joint.type in ("floating", "planar"):
            problems.append(f"joint '{joint.name}': {joint.type} joints are not supported")
    return root, problems


def urdf_problems(urdf: Path | str, palm_link: str | None = None) -> list[str]:
    """Every problem found in a URDF file that would stop it from loading as a gripper, without
    loading it: XML syntax, the kinematics the loader checks (:func:`_kinematic_problems`, with
    ``palm_link`` when given), and what the loader would stop at one at a time or take on trust:
    joint limits (a revolute or prismatic joint needs both; lower <= upper), every mesh file that
    cannot be found and a URDF without any geometry. Empty when none is found."""
    path = Path(urdf)
    if not path.is_file():
        return [f"URDF file {path} not found"]
    try:
        root = ElementTree.parse(path).getroot()
    except ElementTree.ParseError as exc:
        line, column = exc.position
        return [f"{path.name}: malformed XML at line {line}, column {column}: {exc}"]
    if root.tag != "robot":
        return [f"{path.name}: the root element is <{root.tag}>, a URDF needs <robot>"]
    try:
        robot = _parse_urdf(path).robot
    except GripperError as exc:
        return [str(exc)]
    _, problems = _kinematic_problems(robot, palm_link)
    for joint in robot.joints:
        if joint.type in ("revolute", "prismatic"):
            lim = joint.limit
            if lim is None or lim.lower is None or lim.upper is None:
                problems.append(f"joint '{joint.name}': a {joint.type} joint needs <limit lower=… upper=…>")
            elif lim.lower > lim.upper:
                problems.append(
                    f"joint '{joint.name}': lower limit {lim.lower} is above the upper limit {lim.upper}"
                )
    resolver = MeshResolver(path)
    any_geometry = False
    for link in robot.links:
        for kind, elements in (("visual", link.visuals), ("collision", link.collisions)):
            for k, element in enumerate(elements):
                geometry = element.geometry
                if geometry is None:
                    continue
                any_geometry = True
                if geometry.mesh is not None and resolver.resolve(geometry.mesh.filename) is None:
                    tried = ", ".join(str(p) for p in resolver.candidates(geometry.mesh.filename)[:3])
                    problems.append(
                        f"link '{link.name}' {kind} {k}: mesh file '{geometry.mesh.filename}' not found "
                        f"(looked at {tried}, …)"
                    )
    if not any_geometry:
        problems.append(f"{path.name}: no link carries geometry (visual or collision)")
    return problems


def default_palm_link(urdf: Path | str) -> str:
    """The palm link of a URDF given without one: its root link when that carries geometry; below
    an empty root frame (a vendor's ``base`` or ``world``), the first link with geometry on the way
    down the branch that holds the most links with geometry, which is the link the fingers attach
    to."""
    path = Path(urdf)
    robot = _parse_urdf(path).robot
    root, problems = _tree_problems(robot)
    if root is None:
        raise GripperError(f"{path}: " + "; ".join(problems))
    has_geometry = {link.name: bool(link.visuals or link.collisions) for link in robot.links}
    children: dict[str, list[str]] = {}
    for joint in robot.joints:
        children.setdefault(joint.parent, []).append(joint.child)

    def weight(link: str) -> int:
        return int(has_geometry[link]) + sum(weight(child) for child in children.get(link, []))

    link = root
    while not has_geometry[link] and children.get(link):
        link = max(children[link], key=weight)
    return link if has_geometry[link] else root


_PARSER_MESSAGES = threading.Lock()
"""Held while pytorch_kinematics' URDF parser reports to :func:`_build_chain` instead of stderr."""

_UNKNOWN = re.compile(r'^Unknown (tag|attribute) "([^"]+)"')


def _build_chain(path: Path) -> tuple[pk.Chain, dict[str, int]]:
    """The kinematic chain of a URDF and how often each tag it does not know occurs.

    pytorch_kinematics' parser writes one stderr line per unknown element (vendor extensions such
    as ``<joint_properties>``, once per joint) and per unknown attribute; they are counted here
    instead, by tag (an attribute as ``@name``), for a one-line summary. Its other messages still
    go to stderr."""
    counts: dict[str, int] = {}

    def count(message: str) -> None:
        match = _UNKNOWN.match(message)
        if match is None:
            saved[1](message)
            return
        key = ("@" if match[1] == "attribute" else "") + match[2]
        counts[key] = counts.get(key, 0) + 1

    with _PARSER_MESSAGES:
        saved = (_xml_reflection.on_error, _xml_core.on_error)
        _xml_reflection.on_error = _xml_core.on_error = count
        try:
            chain = pk.build_chain_from_urdf(path.read_bytes())
        finally:
            _xml_reflection.on_error, _xml_core.on_error = saved
    return chain, counts


def _sample_surface(
    meshes: Sequence[trimesh.Trimesh], count: int, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Area-uniform samples over several meshes: points, face normals, mesh index."""
    triangles = [m.triangles for m in meshes]
    normals = [m.face_normals for m in meshes]
    owner = np.concatenate([np.full(len(t), i) for i, t in enumerate(triangles)])
    tri = np.concatenate(triangles)
    nrm = np.concatenate(normals)
    area = np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1) / 2
    face = rng.choice(len(tri), size=count, p=area / area.sum())
    u, v = rng.random(count), rng.random(count)
    flip = u + v > 1
    u[flip], v[flip] = 1 - u[flip], 1 - v[flip]
    t = tri[face]
    points = t[:, 0] + u[:, None] * (t[:, 1] - t[:, 0]) + v[:, None] * (t[:, 2] - t[:, 0])
    return points, nrm[face], owner[face]


COLLISION_AREA_POINTS = 2048
"""Area-uniform samples of the collision surface (`Gripper.collision_surface`)."""
COLLISION_EDGE_SPACING = 0.003
"""Spacing of the collision surface's points along sharp edges [m]."""
SHARP_EDGE_ANGLE = np.radians(30.0)
"""Angle between the normals of two faces above which their shared edge is sharp [rad]."""
COLLISION_EDGE_POINTS = 8192
"""Most edge points of the collision surface (the spacing grows beyond it)."""


def sample_sharp_edges(
    meshes: Sequence[trimesh.Trimesh], spacing: float, limit: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Points every ``spacing`` along the sharp edges (and at their ends: the corners) of several
    meshes: points, normals (mean of the two faces'), mesh index. At most about ``limit`` points."""
    edges, normals, owners = [], [], []
    for i, mesh in enumerate(meshes):
        if len(mesh.faces) == 0:
            continue
        sharp = mesh.face_adjacency_angles > SHARP_EDGE_ANGLE
        pairs = mesh.face_adjacency[sharp]
        ends = mesh.vertices[mesh.face_adjacency_edges[sharp]]
        n = mesh.face_normals[pairs[:, 0]] + mesh.face_normals[pairs[:, 1]]
        edges.append(ends)
        normals.append(n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12))
        owners.append(np.full(len(ends), i))
    if not edges or sum(len(e) for e in edges) == 0:
        return np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0, dtype=np.int64)
    ends, nrm, owner = np.concatenate(edges), np.concatenate(normals), np.concatenate(owners)
    length = np.linalg.norm(ends[:, 1] - ends[:, 0], axis=1)
    spacing = max(spacing, float(length.sum()) / limit)
    steps = np.maximum(1, np.ceil(length / spacing).astype(int))
    edge = np.repeat(np.arange(len(ends)), steps + 1)
    t = np.concatenate([np.linspace(0.0, 1.0, k + 1) for k in steps])
    points = ends[edge, 0] + t[:, None] * (ends[edge, 1] - ends[edge, 0])
    return points, nrm[edge], owner[edge]


class PairWitness(NamedTuple):
    """Depth of n link pairs in each other (`Gripper.pair_penetration_witness`) and where it is
    measured. For pairs tested point by point, the depth is ``d − n·x`` with x the source link's
    test ``point`` posed into the other link's frame and (n, d) = ``plane``, a plane of that link's
    hull; ``a_in_b`` says whether the source is link a."""

    depth: Tensor
    """(n,) [m]; for pairs whose bounding spheres are apart, minus their gap (no witness)."""
    a_in_b: Tensor
    """(n,) bool: the witness point is link a's (inside b), else link b's (inside a)."""
    point: Tensor
    """(n, 3) the witness point, in its own link's frame [m]."""
    plane: Tensor
    """(n, 4) the binding plane (normal, offset), in the other link's frame."""


class Gripper:
    """A gripper loaded from URDF with batched, differentiable forward kinematics.

    Joint values ``q`` (B, D) always list the optimised joints in ``joint_names`` order; mimic,
    coupled and locked joints are filled in by :meth:`full_joint_values`.
    """

    def __init__(self, config: GripperConfig, folder: Path, device: torch.device | str = "cpu"):
        self.config = config
        self.name = config.name
        self.folder = folder
        self.device = torch.device(device)
        self.urdf_path = (folder / config.urdf).resolve()
        if not self.urdf_path.is_file():
            raise GripperError(f"{folder}: URDF '{config.urdf}' not found")
        self._load_urdf()
        self._build_geometry()

    # Construction ---------------------------------------------------------------------------

    @classmethod
    def from_name(cls, name: str, root: Path = GRIPPERS_ROOT, device: torch.device | str = "cpu") -> Gripper:
        """Load a registered gripper by name (``grippers/<name>/``) or from a folder path."""
        folder = Path(name)
        if not (folder / CONFIG_FILE).is_file():
            folder = root / name
        if not (folder / CONFIG_FILE).is_file():
            known = ", ".join(available_grippers(root)) or "none"
            raise GripperError(f"unknown gripper '{name}' (available: {known})")
        return cls.load(folder, device=device)

    @classmethod
    def load(cls, folder: Path | str, device: torch.device | str = "cpu") -> Gripper:
        """Load the gripper described by ``folder/gripper.toml``."""
        folder = Path(folder).resolve()
        return cls(GripperConfig.from_toml(folder / CONFIG_FILE), folder, device=device)

    @classmethod
    def from_urdf(
        cls,
        urdf: Path | str,
        palm_link: str | None = None,
        palm_normal: Sequence[float] = (0.0, 0.0, 1.0),
        **config: object,
    ) -> Gripper:
        """Load a bare URDF without a gripper folder (palm link: :func:`default_palm_link`)."""
        urdf = Path(urdf).resolve()
        if not urdf.is_file():
            raise GripperError(f"URDF file {urdf} not found")
        if palm_link is None:
            palm_link = default_palm_link(urdf)
        cfg = GripperConfig(
            name=str(config.pop("name", urdf.stem)),
            urdf=urdf.name,
            palm_link=palm_link,
            palm_normal=tuple(float(v) for v in palm_normal),  # type: ignore[arg-type]
            **config,  # type: ignore[arg-type]
        )
        return cls(cfg, urdf.parent)

    def with_config(self, config: GripperConfig) -> Gripper:
        """This gripper with ``config`` in place of its config, built from the parsed URDF, the
        kinematic chain and the link meshes it holds: no file is read again. ``config`` may differ
        only in fields that leave the kinematics and the link geometry as they are
        (:data:`RECONFIGURABLE_FIELDS`: the name, the palm direction and point, the handprint and
        surface sampling, ``closing``, and the workspace and training sizes); the surface and the
        handprint are sampled again when a field of theirs changes, as a fresh load samples them.
        Used where a gripper is configured from what is measured on it (``goag gripper add``)."""
        changed = {
            f.name for f in fields(GripperConfig) if getattr(config, f.name) != getattr(self.config, f.name)
        }
        fixed = sorted(changed - RECONFIGURABLE_FIELDS)
        if fixed:
            raise GripperError(
                f"{self.name}: a new config cannot change {', '.join(fixed)} of a loaded gripper; load it again"
            )
        problems = _closing_problems(config.closing, self.movable_joint_names)
        if problems:
            raise GripperError(f"{self.folder / CONFIG_FILE}: " + "; ".join(problems))
        out = copy.copy(self)
        for name in _CACHED_PROPERTIES:  # every cached value may depend on the config
            out.__dict__.pop(name, None)
        out.config = config
        out.name = config.name
        if changed & _SAMPLING_FIELDS:
            out._sample_points()
        return out

    def _load_urdf(self) -> None:
        cfg = self.config
        urdf = _parse_urdf(self.urdf_path)
        self.urdf = urdf
        robot = urdf.robot
        root, problems = _kinematic_problems(robot, cfg.palm_link)
        if root is None or problems:
            raise GripperError(f"{self.urdf_path}: " + "; ".join(problems))
        self.root_link = root
        link_names = {link.name for link in robot.links}
        movable = [j for j in robot.joints if j.type in MOVABLE_JOINT_TYPES]

        chain, unknown = _build_chain(self.urdf_path)
        self.unknown_urdf_tags: dict[str, int] = unknown
        """How often each URDF tag the parser does not know occurs (ignored, e.g. a vendor's
        ``joint_properties``); ``@name`` for an unknown attribute."""
        self._chain = chain.to(dtype=torch.float32, device=self.device)
        self.movable_joint_names: list[str] = list(chain.get_joint_parameter_names())
        joints = {j.name: j for j in robot.joints}

        couplings: dict[str, tuple[str, float, float]] = {}
        for j in movable:
            if j.mimic is not None:
                couplings[j.name] = (
                    j.mimic.joint,
                    float(j.mimic.multiplier or 1.0),
                    float(j.mimic.offset or 0.0),
                )
        couplings.update(cfg.couplings)
        problems = []
        for follower, (leader, _, _) in couplings.items():
            for role, name in (("coupled joint", follower), ("leader", leader)):
                if name not in self.movable_joint_names:
                    problems.append(f"{role} '{name}' is not a movable joint")
            if leader in couplings:
                problems.append(
                    f"leader '{leader}' of '{follower}' is itself coupled (chains are not supported)"
                )
        for name in cfg.locked_joints:
            if name not in self.movable_joint_names:
                problems.append(f"locked joint '{name}' is not a movable joint")
        for key, pose in (("open_pose", cfg.open_pose), ("reference_pose", cfg.reference_pose)):
            for name in pose:
                if name not in self.movable_joint_names:
                    problems.append(f"{key} names '{name}', which is not a movable joint")
        problems += _closing_problems(cfg.closing, self.movable_joint_names)
        for name in cfg.ignored_links:
            if name not in link_names:
                problems.append(f"ignored link '{name}' is not a link")
        if problems:
            raise GripperError(f"{self.folder / CONFIG_FILE}: " + "; ".join(problems))
        self.couplings = couplings
        self.locked_joints = dict(cfg.locked_joints)
        self.joint_names = [
            n for n in self.movable_joint_names if n not in couplings and n not in self.locked_joints
        ]
        if not self.joint_names:
            raise GripperError(
                f"{self.urdf_path}: every movable joint is coupled or locked; nothing to optimise"
            )

        def limits(name: str) -> tuple[float, float]:
            lim = joints[name].limit
            if joints[name].type == "continuous" or lim is None or lim.lower is None or lim.upper is None:
                return (-math.pi, math.pi)
            return (float(lim.lower), float(lim.upper))

        full_limits = np.array([limits(n) for n in self.movable_joint_names])
        self.full_lower = torch.tensor(full_limits[:, 0], dtype=torch.float32, device=self.device)
        self.full_upper = torch.tensor(full_limits[:, 1], dtype=torch.float32, device=self.device)
        index = {n: i for i, n in enumerate(self.movable_joint_names)}
        dof = [index[n] for n in self.joint_names]
        self.lower = self.full_lower[dof].clone()
        self.upper = self.full_upper[dof].clone()

        # q_full = q @ expand + offset: one linear map covers free, coupled and locked joints.
        expand = torch.zeros(len(self.joint_names), len(self.movable_joint_names))
        offset = torch.zeros(len(self.movable_joint_names))
        free = {n: i for i, n in enumerate(self.joint_names)}
        for name, col in index.items():
            if name in free:
                expand[free[name], col] = 1.0
            elif name in couplings:
                leader, mult, off = couplings[name]
                if leader in free:
                    expand[free[leader], col] = mult
                    offset[col] = off
                else:
                    offset[col] = mult * self.locked_joints[leader] + off
            else:
                offset[col] = self.locked_joints[name]
        self._expand = expand.to(self.device)
        self._offset = offset.to(self.device)
        self.open_q = self._pose_vector(cfg.open_pose)
        self.reference_q = self._pose_vector(cfg.reference_pose or cfg.open_pose)

    def _pose_vector(self, pose: Mapping[str, float]) -> Tensor:
        q = torch.zeros(len(self.joint_names), device=self.device)
        for i, name in enumerate(self.joint_names):
            q[i] = float(pose.get(name, 0.0))
        return torch.minimum(torch.maximum(q, self.lower), self.upper)

    def _build_geometry(self) -> None:
        cfg = self.config
        if cfg.geometry not in ("collision", "visual"):
            raise GripperError(f"geometry must be 'collision' or 'visual', got '{cfg.geometry}'")
        resolver = MeshResolver(self.urdf_path)
        meshes: dict[str, trimesh.Trimesh] = {}
        self._mesh_files: dict[str, list[Path]] = {}
        for link in self.urdf.robot.links:
            if link.name in cfg.ignored_links:
                continue
            primary, fallback = (
                (link.collisions, link.visuals)
                if cfg.geometry == "collision"
                else (link.visuals, link.collisions)
            )
            elements = primary or fallback
            parts = []
            for k, element in enumerate(elements):
                where = f"{self.urdf_path.name}: link '{link.name}' geometry {k}"
                mesh, source = _geometry_mesh(element.geometry, resolver, where)
                if source is not None:
                    self._mesh_files.setdefault(link.name, []).append(source)
                    # The simulators collide a mesh element as its convex hull (MuJoCo always;
                    # Isaac Gym, where the anchors' numbers come from, by default), so the planner
                    # measures penetration and contact against that same solid.
                    mesh = _convex_solid(mesh)
                mesh.apply_transform(_origin_matrix(element.origin))
                parts.append(mesh)
            if parts:
                merged = _merge_parts(parts)
                if merged.area > 1e-10:
                    meshes[link.name] = merged
        if not meshes:
            raise GripperError(f"{self.urdf_path}: no link carries geometry (collision or visual)")
        # Links in kinematic tree order, which is the label order of every model.
        order = [n for n in self._tree_order() if n in meshes]
        self.link_names: list[str] = order
        self.link_meshes: dict[str, trimesh.Trimesh] = {n: meshes[n] for n in order}
        self._link_col = {n: i for i, n in enumerate(order)}
        self._link_frames = self._chain.get_frame_indices(*order).to(self.device)
        self._palm_frame = int(self._chain.frame_to_idx[cfg.palm_link])
        self._sample_points()

    def _sample_points(self) -> None:
        """Sample ``surface`` and ``handprint`` from the link meshes, seeded by the config."""
        cfg = self.config
        rng = np.random.default_rng(cfg.seed)
        mesh_list = [self.link_meshes[n] for n in self.link_names]
        self.surface = self._template(*_sample_surface(mesh_list, cfg.surface_points, rng))
        pool = max(cfg.handprint_points * 8, 20000)
        pts, nrm, owner = _sample_surface(mesh_list, pool, rng)
        # Facing test at the reference pose: rotate link normals into the palm frame.
        poses = self.link_poses(self.reference_q[None])[0].detach().cpu().numpy()
        normal_palm = np.einsum("nij,nj->ni", poses[owner, :3, :3], nrm)
        keep = normal_palm @ np.asarray(cfg.palm_normal) > cfg.handprint_threshold
        if keep.sum() < cfg.handprint_points // 4:
            raise GripperError(
                f"{self.name}: only {int(keep.sum())} of {pool} surface samples face the palm direction "
                f"{cfg.palm_normal} with threshold {cfg.handprint_threshold}; check palm_normal and "
                "handprint_threshold in gripper.toml"
            )
        chosen = rng.choice(
            np.flatnonzero(keep), size=cfg.handprint_points, replace=keep.sum() < cfg.handprint_points
        )
        chosen.sort()
        self.handprint = self._template(pts[chosen], nrm[chosen], owner[chosen])

    @cached_property
    def visual_meshes(self) -> dict[str, trimesh.Trimesh]:
        """Per link of ``link_names``, its URDF visual geometry as it is drawn (the collision
        geometry where a link has no visual or its mesh files cannot be read), in the link frame.
        Only for display: the planner and the simulators use ``link_meshes``."""
        resolver = MeshResolver(self.urdf_path)
        links = {link.name: link for link in self.urdf.robot.links}
        out: dict[str, trimesh.Trimesh] = {}
        for name in self.link_names:
            parts = []
            for k, element in enumerate(links[name].visuals):
                try:
                    mesh, _ = _geometry_mesh(element.geometry, resolver, f"link '{name}' visual {k}")
                except GripperError:
                    parts = []
                    break
                mesh.apply_transform(_origin_matrix(element.origin))
                parts.append(mesh)
            out[name] = trimesh.util.concatenate(parts) if parts else self.link_meshes[name]
        return out

    @cached_property
    def collision_surface(self) -> Handprint:
        """Penetration test points: area samples plus points along the links' sharp edges and
        corners, where a box or a mesh hull cuts deepest into an object and area samples are
        sparsest; `goag.plan.closing` tests touch on them. Built on first use, from its own
        generator, so the surface and handprint samples stay those the workspace and the trained
        models were built on; not part of the geometry hash."""
        meshes = [self.link_meshes[n] for n in self.link_names]
        area = _sample_surface(meshes, COLLISION_AREA_POINTS, np.random.default_rng(self.config.seed + 1))
        edge = sample_sharp_edges(meshes, COLLISION_EDGE_SPACING, COLLISION_EDGE_POINTS)
        return self._template(*(np.concatenate(x) for x in zip(area, edge, strict=True)))

    @cached_property
    def collision_clusters(self) -> PointClusters:
        """`collision_surface` in clusters of at most 32 points with bounding spheres
        (`goag.hand.motion_bounds`), so that a distance test can settle a far cluster at once."""
        return cluster_points(self.collision_surface.points, self.collision_surface.link_index)

    @cached_property
    def link_bounds(self) -> tuple[Tensor, Tensor, Tensor]:
        """Per link, in its own frame: the centre (L, 3) [m] and radius (L,) [m] of a sphere
        around its geometry, and the least width of its convex hull (L,) [m], over the hull's
        face normals: what one link must travel to pass through another."""
        centres, radii, widths = [], [], []
        for name in self.link_names:
            mesh = self.link_meshes[name]
            vertices = np.asarray(mesh.vertices)
            centre = 0.5 * (vertices.max(axis=0) + vertices.min(axis=0))
            centres.append(centre)
            radii.append(float(np.linalg.norm(vertices - centre, axis=1).max()) * (1 + 1e-5) + 1e-7)
            try:
                hull = mesh.convex_hull
                extent = np.asarray(hull.vertices) @ np.asarray(hull.face_normals).T
                widths.append(float((extent.max(axis=0) - extent.min(axis=0)).min()))
            except (ValueError, IndexError, QhullError):  # a flat link: no hull, no width
                widths.append(0.0)
        as_tensor = lambda a: torch.tensor(np.asarray(a), dtype=torch.float32, device=self.device)  # noqa: E731
        return as_tensor(centres), as_tensor(radii), as_tensor(widths)

    @cached_property
    def joint_reach(self) -> Tensor:
        """(D, L) most a point of each link (its geometry and collision points) moves per unit of
        each optimised joint [m/rad or m/m], over every configuration (`goag.hand.motion_bounds`)."""
        points = self.collision_surface.points.cpu().double().numpy()
        owner = self.collision_surface.link_index.cpu().numpy()
        radius = []
        for i, name in enumerate(self.link_names):
            vertices = np.asarray(self.link_meshes[name].vertices)
            radius.append(float(np.linalg.norm(np.concatenate([vertices, points[owner == i]]), axis=1).max()))
        joints = []
        for j in self.urdf.robot.joints:
            travel = 0.0
            if j.type == "prismatic" and j.limit is not None:
                travel = max(abs(float(j.limit.lower or 0.0)), abs(float(j.limit.upper or 0.0)))
            offset = 0.0 if j.origin is None else float(np.linalg.norm(np.asarray(j.origin)[:3, 3]))
            joints.append(ChainJoint(j.name, j.parent, j.child, j.type, offset, travel))
        return joint_reach(joints, self.link_names, radius, self.movable_joint_names, self._expand)

    def _template(self, points: np.ndarray, normals: np.ndarray, owner: np.ndarray) -> Handprint:
        order = np.argsort(owner, kind="stable")
        return Handprint(
            torch.tensor(points[order], dtype=torch.float32, device=self.device),
            torch.tensor(normals[order], dtype=torch.float32, device=self.device),
            torch.tensor(owner[order], dtype=torch.long, device=self.device),
        )

    def _tree_order(self, root: str | None = None) -> list[str]:
        """The links of the subtree below ``root`` (the whole tree by default), breadth first."""
        children: dict[str, list[str]] = {}
        for joint in self.urdf.robot.joints:
            children.setdefault(joint.parent, []).append(joint.child)
        order, frontier = [], [self.root_link if root is None else root]
        while frontier:
            order.extend(frontier)
            frontier = [c for link in frontier for c in children.get(link, [])]
        return order

    # Kinematics -----------------------------------------------------------------------------

    @property
    def palm_link(self) -> str:
        """The link whose frame is the palm frame."""
        return self.config.palm_link

    @property
    def palm_normal(self) -> np.ndarray:
        """(3,) unit direction the palm faces, in the palm frame."""
        return np.asarray(self.config.palm_normal, dtype=float)

    @property
    def num_joints(self) -> int:
        """D, the number of optimised joints."""
        return len(self.joint_names)

    def link_index(self, name: str) -> int:
        """Label of a link (its index in ``link_names``)."""
        if name not in self._link_col:
            raise GripperError(
                f"'{name}' is not a link with geometry of {self.name} (links: {self.link_names})"
            )
        return self._link_col[name]

    def check_q(self, q: Tensor | np.ndarray) -> Tensor:
        """Validate joint values: (D,) or (B, D) numbers → (B, D) float tensor on the device."""
        q = torch.as_tensor(q, dtype=torch.float32, device=self.device)
        if q.ndim == 1:
            q = q[None]
        if q.ndim != 2 or q.shape[1] != self.num_joints:
            raise GripperError(
                f"joint values must have shape (B, {self.num_joints}) for {self.name} "
                f"(joints {self.joint_names}), got {tuple(q.shape)}"
            )
        if not torch.isfinite(q).all():
            raise GripperError("joint values contain NaN or inf")
        return q

    def full_joint_values(self, q: Tensor) -> Tensor:
        """(B, D) optimised joints → (B, F) every movable joint in ``movable_joint_names`` order."""
        return q @ self._expand + self._offset

    def link_poses(self, q: Tensor) -> Tensor:
        """T_palm_link of every link in ``link_names``: (B, D) → (B, L, 4, 4), differentiable.

        The backward pass is pytorch-kinematics' analytical one (the joints' geometric Jacobian,
        `forward_kinematics_tensor`), then autograd through the palm frame's inverse, so joints
        that move the palm link are covered too. It replaced a written-out copy of the same Jacobian
        that gave the same gradient at about the same speed (docs/results/one_implementation.md)."""
        q = self.check_q(q) if not isinstance(q, Tensor) or q.ndim != 2 else q
        # Every frame at once, (frames, B, 4, 4), without a Transform3d per frame.
        every = self._chain.forward_kinematics_tensor(self.full_joint_values(q))
        stacked = every.index_select(0, self._link_frames).transpose(0, 1)
        if self.config.palm_link == self.root_link:
            return stacked
        return torch.linalg.inv(every[self._palm_frame])[:, None] @ stacked

    def posed_points(self, template: Handprint) -> PosedPoints:
        """The `PosedPoints` of one of this gripper's templates (``handprint``, ``surface``,
        ``collision_surface``), built once per template."""
        cache = self.__dict__.setdefault("_posed_points", {})
        found = cache.get(id(template))
        if found is None or found[0] is not template:
            found = cache[id(template)] = (template, PosedPoints(template, len(self.link_names)))
        return found[1]

    def _posed(self, template: Handprint, q: Tensor) -> tuple[Tensor, Tensor]:
        posed = self.posed_points(template)
        poses = self.link_poses(q)
        return posed.posed(poses), posed.posed_normals(poses)

    def handprint_at(self, q: Tensor) -> tuple[Tensor, Tensor]:
        """Handprint H(Q) in the palm frame: (B, D) → points (B, N, 3) [m], normals (B, N, 3)."""
        return self._posed(self.handprint, q)

    def surface_at(self, q: Tensor) -> tuple[Tensor, Tensor]:
        """Whole-surface samples in the palm frame: (B, D) → points (B, N, 3), normals (B, N, 3)."""
        return self._posed(self.surface, q)

    def collision_surface_at(self, q: Tensor) -> tuple[Tensor, Tensor]:
        """Penetration test points (`collision_surface`) in the palm frame: (B, D) → (B, N, 3) twice."""
        return self._posed(self.collision_surface, q)

    @cached_property
    def closing_directions(self) -> dict[str, int]:
        """Optimised joint → +1 / −1 / 0: how a closing controller moves it (see
        ``GripperConfig.closing``); ``gripper.toml``'s ``[closing]`` overrides the ones derived from
        the kinematics (:func:`goag.hand.derive.derived_closing_directions`)."""
        from .derive import derived_closing_directions  # derive builds on this module

        out = derived_closing_directions(self)
        out.update({k: v for k, v in self.config.closing.items() if k in out})
        return out

    @cached_property
    def joint_link_moves(self) -> Tensor:
        """(D, L) bool: whether optimised joint d moves link l (directly or through a coupling)."""
        joints = {j.name: j for j in self.urdf.robot.joints}
        moved = [set(self._tree_order(joints[name].child)) for name in self.movable_joint_names]
        table = torch.tensor(
            [[link in links for link in self.link_names] for links in moved], dtype=torch.float32
        ).to(self.device)
        return ((self._expand != 0).float() @ table) > 0

    def sample_q(self, n: int, generator: torch.Generator | None = None) -> Tensor:
        """(n, D) joint values uniform within the limits."""
        u = torch.rand(n, self.num_joints, generator=generator).to(self.device)
        return self.lower + u * (self.upper - self.lower)

    def clamp_q(self, q: Tensor) -> Tensor:
        """Joint values clipped to the limits."""
        return torch.minimum(torch.maximum(q, self.lower), self.upper)

    # Self-collision ---------------------------------------------------------------------------

    @cached_property
    def _collision_geometry(self) -> tuple[Tensor, Tensor]:
        """The self-collision test's geometry: `_pair_geometry` at `SELF_COLLISION_POINTS`,
        `SELF_COLLISION_EDGE_POINTS` and `SELF_COLLISION_PLANES`."""
        return self._pair_geometry(SELF_COLLISION_POINTS, SELF_COLLISION_EDGE_POINTS, SELF_COLLISION_PLANES)

    @cached_property
    def _coarse_collision_geometry(self) -> tuple[Tensor, Tensor]:
        """The same, coarser (`COARSE_SELF_COLLISION`): for the optimiser and the closing, which test
        every step, where the fine test costs seconds per hundred grasps."""
        return self._pair_geometry(*COARSE_SELF_COLLISION)

    def _pair_geometry(self, num_points: int, edge_points: int, num_planes: int) -> tuple[Tensor, Tensor]:
        """Per link, test points on its surface (L, S, 3) and planes of its convex hull (L, F, 4)
        in the link frame, ``n·x − d ≤ 0`` inside (`_self_collision_points`, `_outer_planes`);
        short lists are padded with a repeated point and with planes that never bind."""
        rng = np.random.default_rng(self.config.seed + 1)
        samples = [
            _self_collision_points(self.link_meshes[n], rng, num_points, edge_points) for n in self.link_names
        ]
        planes = [_outer_planes(self.link_meshes[n].convex_hull, num_planes) for n in self.link_names]
        S, F = max(len(p) for p in samples), max(len(p) for p in planes)
        points = np.stack([np.concatenate([p, np.repeat(p[:1], S - len(p), axis=0)]) for p in samples])
        padded = np.zeros((len(planes), F, 4))
        padded[:, :, 3] = 1e3
        for i, p in enumerate(planes):
            padded[i, : len(p)] = p
        as_tensor = lambda a: torch.tensor(np.asarray(a), dtype=torch.float32, device=self.device)  # noqa: E731
        return as_tensor(points), as_tensor(padded)

    @cached_property
    def _plane_counts(self) -> tuple[Tensor, Tensor]:
        """(L,) number of real (not padding) planes of each link's hull, in the fine and the coarse
        geometry; `_pair_geometry` puts them first."""

        def count(planes: Tensor) -> Tensor:
            return (planes[:, :, :3].norm(dim=2) > 0).sum(dim=1).clamp(min=1)

        return count(self._collision_geometry[1]), count(self._coarse_collision_geometry[1])

    @cached_property
    def simulated_collisions(self) -> HandCollisions | None:
        """The links as MuJoCo collides them (`goag.hand.mujoco_hand`: each geometry element's
        convex hull), compiled on first use: how deep a planned hand's links cut into each other on
        the geometry the simulators use. None, with a warning that says why, for a hand the
        simulator cannot build (a movable joint between the palm and the URDF root, geometry
        MuJoCo refuses)."""
        from .mujoco_hand import HandCollisions, hand_spec

        try:
            return HandCollisions(hand_spec(self))
        except ValueError as exc:  # GripperError, or MuJoCo's compiler
            warnings.warn(
                f"{self.name}: no MuJoCo model of this hand ({exc}); crossed fingers are read with the "
                "surface-sample test (pair_penetration), which misses shallow crossings of rounded links",
                stacklevel=2,
            )
            return None

    def crossing_depth(self, q: Tensor) -> Tensor:
        """(B,) the deepest penetration [m] between two links of the hand at ``q`` (B, D), 0 where
        none touch: on the simulator's hulls (`simulated_collisions`), whose depth the samples of
        `pair_penetration` under-read on rounded links, or with those samples for a hand without a
        MuJoCo model."""
        collisions = self.simulated_collisions
        if collisions is not None:
            depth = collisions.deepest(q.detach().cpu().numpy())
            return torch.as_tensor(depth, dtype=q.dtype, device=q.device)
        pairs = self.collision_pairs
        if not pairs:
            return q.new_zeros(len(q))
        return self.pair_penetration(q, pairs).amax(dim=1).clamp(min=0.0)

    @cached_property
    def collision_pairs(self) -> list[tuple[int, int]]:
        """Link pairs checked for self-collision: all pairs, minus those joined by one joint
        (fixed joints merge links into one body) and pairs that already overlap at the open pose
        (structural overlaps of the model)."""
        fixed = {j.child: j.parent for j in self.urdf.robot.joints if j.type == "fixed"}
        parent = {j.child: j.parent for j in self.urdf.robot.joints}

        def body(link: str) -> str:
            while link in fixed:
                link = fixed[link]
            return link

        def adjacent(a: str, b: str) -> bool:
            ba, bb = body(a), body(b)
            return (
                ba == bb
                or (ba in parent and body(parent[ba]) == bb)
                or (bb in parent and body(parent[bb]) == ba)
            )

        L = len(self.link_names)
        candidates = [
            (i, j)
            for i in range(L)
            for j in range(i + 1, L)
            if not adjacent(self.link_names[i], self.link_names[j])
        ]
        if not candidates:
            return []
        at_open = self.pair_penetration(self.open_q[None], candidates)[0]
        return [pair for pair, depth in zip(candidates, at_open.tolist(), strict=True) if depth <= 0]

    def pair_penetration(self, q: Tensor, pairs: Sequence[tuple[int, int]]) -> Tensor:
        """Deepest penetration [m] of one link's surface samples into the other's convex hull,
        both ways, for each link pair: (B, D) → (B, len(pairs)); ≤ 0 means apart."""
        poses = self.link_poses(q)
        pair = torch.tensor(pairs, dtype=torch.long, device=self.device).reshape(-1, 2)
        B, P = poses.shape[0], len(pair)
        a, b = pair[:, 0].repeat(B), pair[:, 1].repeat(B)
        rows = torch.arange(B, device=self.device).repeat_interleave(P)
        return self.pair_penetration_at(poses[rows, a], poses[rows, b], a, b).reshape(B, P)

    def pair_penetration_at(
        self,
        pose_a: Float[Tensor, "n 4 4"],
        pose_b: Float[Tensor, "n 4 4"],
        link_a: Tensor,
        link_b: Tensor,
        coarse: bool = False,
    ) -> Tensor:
        """`pair_penetration` of n link pairs given their poses: links ``link_a`` (n,) and
        ``link_b`` (n,) at ``pose_a`` and ``pose_b`` (n, 4, 4), in any common frame → (n,) [m];
        ``coarse`` tests fewer points against fewer planes (`COARSE_SELF_COLLISION`).

        The depth of a point in a hull is ``−max_f (n_f·x − d_f)``: exact inside, and below the
        point's distance outside; it changes by at most the relative displacement of the pair.
        """
        return self.pair_penetration_witness(pose_a, pose_b, link_a, link_b, coarse).depth

    def pair_penetration_witness(
        self,
        pose_a: Float[Tensor, "n 4 4"],
        pose_b: Float[Tensor, "n 4 4"],
        link_a: Tensor,
        link_b: Tensor,
        coarse: bool = False,
        positive_only: bool = False,
    ) -> PairWitness:
        """`pair_penetration_at`, with the test point and the hull plane that give each pair's
        depth (`PairWitness`), from which its gradient is written out.

        With ``positive_only`` only depths above 0 are exact: a pair that a few of the planes
        (`_screening_planes`) already show apart, every test point of each link outside one of
        them on the other, gets that bound (≤ 0, above its depth) and no witness, which spares
        most pairs of a hand whose bounding spheres overlap without the links touching."""
        samples, planes = self._coarse_collision_geometry if coarse else self._collision_geometry
        S, F = samples.shape[1], planes.shape[1]
        n = len(link_a)
        # Pairs whose bounding spheres are apart get minus the gap between the spheres, a value
        # below their depth as defined here: only pairs that may touch are tested point by point.
        centre, radius, _ = self.link_bounds
        world_a = (pose_a[:, :3, :3] @ centre[link_a][..., None]).squeeze(-1) + pose_a[:, :3, 3]
        world_b = (pose_b[:, :3, :3] @ centre[link_b][..., None]).squeeze(-1) + pose_b[:, :3, 3]
        gap = (world_a - world_b).norm(dim=-1) - radius[link_a] - radius[link_b]
        depth = -gap
        a_in_b = torch.zeros(n, dtype=torch.bool, device=self.device)
        point = pose_a.new_zeros(n, 3)
        plane = pose_a.new_zeros(n, 4)
        near = torch.nonzero(gap <= 0).squeeze(1)
        if positive_only and len(near):
            bound = self._screened_depth(pose_a[near], pose_b[near], link_a[near], link_b[near], coarse)
            depth[near] = bound
            near = near[bound > -_SCREEN_SLACK]
        chunk = max(1, (1 << 22) // (S * F))  # bounded memory: ~4 M plane tests per chunk
        for rows in torch.split(near, chunk):
            found = []
            for src, dst, T_src, T_dst in (
                (link_a[rows], link_b[rows], pose_a[rows], pose_b[rows]),
                (link_b[rows], link_a[rows], pose_b[rows], pose_a[rows]),
            ):
                # Source samples into the destination link's frame: R_dstᵀ (R_src s + t_src − t_dst).
                R = T_dst[:, :3, :3].transpose(1, 2) @ T_src[:, :3, :3]
                t = ((T_src[:, :3, 3] - T_dst[:, :3, 3])[:, None] @ T_dst[:, :3, :3]).squeeze(1)
                local = samples[src] @ R.transpose(1, 2) + t[:, None]  # (n, S, 3)
                value = local.new_empty(len(rows))
                deepest_point = torch.empty(len(rows), dtype=torch.long, device=self.device)
                binding_plane = local.new_empty(len(rows), 4)
                # Grouped by how many planes the destination hull has (a box has 6 of the F), so
                # that no group tests the padding planes, which never bind.
                width = self._plane_counts[1 if coarse else 0][dst]
                for w in torch.unique(width).tolist():
                    group = torch.nonzero(width == w).squeeze(1)
                    pl = planes[dst[group], :w]  # (g, w, 4)
                    signed = local[group] @ pl[..., :3].transpose(1, 2) - pl[:, None, :, 3]  # (g, S, w)
                    # Per point, the plane it is least inside; per pair, its deepest point. Only
                    # the deepest point's plane is wanted, so the (g, S) search takes values alone
                    # (a max with indices over every point costs about twice as much).
                    deepest = (-signed.amax(dim=2)).max(dim=1)
                    index = torch.arange(len(group), device=self.device)
                    value[group] = deepest.values
                    deepest_point[group] = deepest.indices
                    binding_plane[group] = pl[index, signed[index, deepest.indices].argmax(dim=1)]
                found.append((value, samples[src, deepest_point], binding_plane))
            (d_ab, p_ab, f_ab), (d_ba, p_ba, f_ba) = found
            first = d_ab >= d_ba
            depth[rows] = torch.where(first, d_ab, d_ba)
            a_in_b[rows] = first
            point[rows] = torch.where(first[:, None], p_ab, p_ba)
            plane[rows] = torch.where(first[:, None], f_ab, f_ba)
        return PairWitness(depth, a_in_b, point, plane)

    def _screened_depth(
        self, pose_a: Tensor, pose_b: Tensor, link_a: Tensor, link_b: Tensor, coarse: bool
    ) -> Tensor:
        """(n,) a bound above `pair_penetration_at` of n link pairs, give or take rounding: its
        test on the screening planes alone (`_screening_planes`), a superset of each hull's plane
        polytope. The planes go into the frame of the link whose points they test, so that the
        pairs of one source link make one product with its points: n·(R s + t) − d =
        (Rᵀn)·s − (d − n·t)."""
        samples = (self._coarse_collision_geometry if coarse else self._collision_geometry)[0]
        planes = self._screening_planes[1 if coarse else 0]
        K = planes.shape[1]
        out = pose_a.new_full((len(link_a),), -torch.inf)
        for src, dst, T_src, T_dst in ((link_a, link_b, pose_a, pose_b), (link_b, link_a, pose_b, pose_a)):
            R = T_dst[:, :3, :3].transpose(1, 2) @ T_src[:, :3, :3]  # source frame into destination's
            t = ((T_src[:, :3, 3] - T_dst[:, :3, 3])[:, None] @ T_dst[:, :3, :3]).squeeze(1)
            pl = planes[dst]  # (n, K, 4), destination frame
            normal = pl[..., :3] @ R  # (n, K, 3): Rᵀ n, as rows
            offset = pl[..., 3] - (pl[..., :3] @ t[:, :, None]).squeeze(-1)  # (n, K)
            order = torch.argsort(src)
            counts = torch.bincount(src, minlength=len(samples)).tolist()
            start = 0
            chunk = max(1, (1 << 22) // (samples.shape[1] * K))
            for link, count in enumerate(counts):
                for rows in torch.split(order[start : start + count], chunk) if count else ():
                    signed = samples[link] @ normal[rows].reshape(-1, 3).T - offset[rows].reshape(-1)
                    deepest = (-signed.reshape(len(samples[link]), len(rows), K).amax(dim=2)).amax(dim=0)
                    out[rows] = torch.maximum(out[rows], deepest)
                start += count
        return out

    @cached_property
    def _screening_planes(self) -> tuple[Tensor, Tensor]:
        """(L, K, 4) each: `SCREENING_PLANES` of each link's hull planes in the fine and the coarse
        geometry (`_collision_geometry`, `_coarse_collision_geometry`), spread over their normals,
        for the first passes of `hull_clearance` and `pair_penetration_witness`. A subset of a
        link's planes can only read a point as nearer its hull (or deeper in it) than all of them."""
        fine, coarse = self._plane_counts
        return (
            _spread_planes(self._collision_geometry[1], fine, SCREENING_PLANES),
            _spread_planes(self._coarse_collision_geometry[1], coarse, SCREENING_PLANES // 2),
        )

    def hull_clearance(
        self, poses: Tensor, links: Tensor, points: Tensor, owner: Tensor, exact_within: float = torch.inf
    ) -> Tensor:
        """How far outside its link's convex hull the nearest of a set of points lies, per link.

        For n links ``links`` (n,) at ``poses`` (n, 4, 4) and m points (m, 3) in the same frame,
        point i belonging to link ``owner[i]`` (in [0, n)): (n,) min over a link's points of
        ``max_f (n_f·x − d_f)`` on the hull's planes (`_outer_planes`) [m]; +inf for a link with no
        point. Negative: a point is inside, by that much (exact); positive: a lower bound on the
        nearest point's distance. The planner measures its own points inside the object; this is
        the other way round, the object's points inside the hand, where a thin plate or a corner
        enters a phalanx between the hand's test points (and what MuJoCo measures on the hulls).

        The value is as stated where it is at most ``exact_within`` [m]; above, it is only known
        to be above: points that a few of the planes (`_screening_planes`) already put further
        out than that are not tested on the rest, which spares most of the work when the points
        come from a ball around a link's bounding sphere.
        """
        _, planes = self._collision_geometry
        out = poses.new_full((len(links),), torch.inf)
        if len(owner) == 0:
            return out
        T = poses[owner]
        local = ((points - T[:, :3, 3])[:, None] @ T[:, :3, :3]).squeeze(1)  # Rᵀ (x − t), link frame
        point_link = links[owner]
        value = torch.empty(len(owner), dtype=poses.dtype, device=poses.device)
        todo = torch.arange(len(owner), device=poses.device)
        if exact_within < torch.inf:
            screen = self._screening_planes[0]
            value = _plane_values(local, point_link, screen, torch.full((len(screen),), screen.shape[1]))
            todo = torch.nonzero(value <= exact_within).squeeze(1)
        value[todo] = _plane_values(local[todo], point_link[todo], planes, self._plane_counts[0])
        return out.scatter_reduce_(0, owner, value, "amin")

    def self_collision(self, q: Tensor, tolerance: float = 1e-3) -> Tensor:
        """(B, D) → (B,) bool: some pair of non-adjacent links interpenetrates by more than
        ``tolerance`` [m]."""
        q = self.check_q(q)
        if not self.collision_pairs:
            return torch.zeros(q.shape[0], dtype=torch.bool, device=self.device)
        with torch.no_grad():
            depth = self.pair_penetration(q, self.collision_pairs)
        return (depth > tolerance).any(dim=1)

    # Misc -----------------------------------------------------------------------------------

    @cached_property
    def geometry_hash(self) -> str:
        """Hash of everything the workspace and the learned models depend on: the URDF (with its
        primitive shapes), the mesh files it uses and the config fields that shape the handprint
        and the workspace.

        It hashes these inputs rather than the meshes built from them: the triangles that trimesh
        and the boolean engine make of the same shapes change between their versions (manifold3d 4
        triangulates the Shadow hand's capsules differently from 3.2, with the same area and
        volume), and that must not make a shipped workspace and its checkpoints stale.
        """
        h = hashlib.sha256(_GEOMETRY_HASH_VERSION)
        h.update(self.urdf_path.read_bytes())
        h.update(repr(sorted((k, v) for k, v in vars(self.config).items() if k in _GEOMETRY_FIELDS)).encode())
        for name in self.link_names:
            h.update(name.encode())
            for path in self._mesh_files.get(name, []):
                h.update(path.read_bytes())
        return h.hexdigest()[:16]

    def to(self, device: torch.device | str) -> Gripper:
        """A copy of this gripper with its tensors on ``device``."""
        return Gripper(self.config, self.folder, device=device)

    def __repr__(self) -> str:
        return (
            f"Gripper('{self.name}', {self.num_joints} optimised joints of {len(self.movable_joint_names)}, "
            f"{len(self.link_names)} links, handprint N={len(self.handprint.points)})"
        )


_GEOMETRY_HASH_VERSION = b"goag-geometry-3"
"""Bumped when the way geometry is built from the URDF changes (primitive tessellation, merging,
mesh elements as their convex hulls)."""

_GEOMETRY_FIELDS = frozenset(
    {
        "urdf",
        "palm_link",
        "palm_normal",
        "handprint_threshold",
        "handprint_points",
        "surface_points",
        "geometry",
        "ignored_links",
        "locked_joints",
        "couplings",
        "open_pose",
        "reference_pose",
        "workspace_points",
        "workspace_configs",
        "seed",
    }
)
"""Config fields that change the handprint, the workspace or the meaning of joint values."""

_SAMPLING_FIELDS = frozenset(
    {"palm_normal", "handprint_threshold", "handprint_points", "surface_points", "seed"}
)
"""Config fields that the surface and handprint samples depend on."""

RECONFIGURABLE_FIELDS = _SAMPLING_FIELDS | {
    "name",
    "palm_center",
    "closing",
    "self_penetration_margin",
    "workspace_points",
    "workspace_configs",
    "train_configs",
}
"""Config fields that :meth:`Gripper.with_config` may change: none of them changes the URDF, the
kinematics or the link geometry."""

_CACHED_PROPERTIES = tuple(
    name for name, value in vars(Gripper).items() if isinstance(value, cached_property)
)
"""The cached properties of :class:`Gripper`, dropped from a copy with another config."""


def _closing_problems(closing: Mapping[str, int], movable_joint_names: Sequence[str]) -> list[str]:
    """The joints of a ``[closing]`` table that are not movable joints."""
    return [
        f"closing names '{name}', which is not a movable joint"
        for name in closing
        if name not in movable_joint_names
    ]


def _parse_urdf(path: Path) -> yourdfpy.URDF:
    # yourdfpy recovers from broken XML (lxml's recover mode) and silently drops what follows the
    # error, so check the syntax strictly first.
    try:
        ElementTree.parse(path)
    except ElementTree.ParseError as exc:
        line, column = exc.position
        raise GripperError(
            f"{path}: cannot parse the URDF: malformed XML at line {line}, column {column}: {exc}"
        ) from exc
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return yourdfpy.URDF.load(str(path), load_meshes=False, build_scene_graph=False)
    except Exception as exc:  # yourdfpy raises bare exceptions from lxml and its validators
        raise GripperError(f"{path}: cannot parse the URDF: {exc}") from exc
