"""Objects to grasp: loading, outward normals and a differentiable signed distance.

An object is loaded once into a `GraspObject`: surface samples with outward unit normals (what the
planner encodes on the basis points) and a signed distance function (what the penetration energy
queries). Meshes and point clouds are both accepted.

Frames and units. Coordinates are in the **object frame**: the file's own frame, in metres, after the
optional uniform `scale`. `GraspObject.transformed(T_new_old)` re-expresses the object in another frame
(e.g. the palm frame, with `T_palm_object`). The signed distance is positive outside, negative
inside, in metres.

Signed distance.
- Meshes: a grid of signed distances queried by trilinear interpolation (`goag.plan.sdf`).
- Point clouds: the distance to the nearest oriented surfel (a disc of radius `surfel_radius` centred
  on the nearest sample, facing its normal), signed by the side of that disc:
  ``d = sign(h) * sqrt(h^2 + max(0, |t| - r)^2)`` with ``h = <x - p, n>`` and ``t`` the tangential part
  of ``x - p``. Inside the disc's footprint this is the point-to-plane distance ``h``, smooth across the
  surface. The nearest sample comes from a k-d tree (CPU) or chunked `torch.cdist` (other devices);
  the gradient flows through ``x - p``.
"""

from __future__ import annotations

import dataclasses
import difflib
import re
import warnings
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np
import torch
import trimesh
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import breadth_first_order, connected_components, minimum_spanning_tree
from scipy.spatial import KDTree

from ..errors import GoagError
from ..hand.gripper import sample_sharp_edges
from ..paths import OBJECTS_ROOT
from .sdf import DEFAULT_SDF_CACHE_DIR, SdfGrid, SdfGridConfig, empty_grid, mesh_sdf_grid, sample_surface

MESH_EXTENSIONS: tuple[str, ...] = (".obj", ".stl", ".ply", ".off", ".glb")
"""File extensions read as triangle meshes (a PLY without faces is read as a point cloud)."""
POINT_CLOUD_EXTENSIONS: tuple[str, ...] = (".ply", ".npy", ".npz", ".xyz")
"""File extensions read as point clouds."""
SUPPORTED_EXTENSIONS: tuple[str, ...] = tuple(sorted(set(MESH_EXTENSIONS) | set(POINT_CLOUD_EXTENSIONS)))
MIN_CLOUD_POINTS = 32
"""Fewest points a point cloud may have (normals need a neighbourhood)."""
MILLIMETRE_SUSPECT_EXTENT_M = 1.0
"""A largest extent above this [m] is taken as a sign that the file is in millimetres."""
SURFEL_RADIUS_FACTOR = 2.0
"""Surfel radius of the point-cloud SDF, in median nearest-neighbour spacings (fewer gaps than 1.0)."""
DEMO_OBJECTS: Path = OBJECTS_ROOT / "demo.txt"
"""The shipped demo object set (an object-set file, see `load_object_set`); each is named by its stem."""


class ObjectLoadError(GoagError):
    """An object file or array could not be turned into a `GraspObject`; the message says why."""


COLLISION_POINT_SPACING = 0.002
"""Spacing of `GraspObject.collision_points` [m], as long as they number at most
`MAX_COLLISION_POINTS` (a larger object gets sparser ones)."""
MAX_COLLISION_POINTS = 32768


class NonWatertightMeshWarning(UserWarning):
    """A mesh is not closed: the inside/outside sign of its SDF is a best effort."""


class ObjectUnitsWarning(UserWarning):
    """An object is suspiciously large for a graspable object (probably millimetres)."""


@dataclass(frozen=True, eq=False)
class GraspObject:
    """An object to grasp, in its own frame (see the module docstring for frames and units).

    Build one with `load_object`, `GraspObject.from_mesh` or `GraspObject.from_point_cloud`.
    """

    name: str
    """Short name (the file stem by default)."""
    points: np.ndarray = field(repr=False)
    """(P, 3) float32 surface samples [m]; area-uniform on meshes, deterministic for a seed."""
    normals: np.ndarray = field(repr=False)
    """(P, 3) float32 outward unit normals at `points`."""
    mesh: trimesh.Trimesh | None = field(default=None, repr=False)
    """The processed mesh (outward winding), or None for a point cloud."""
    source: Path | None = None
    """The file it was loaded from, if any."""
    sdf_grid: SdfGrid | None = field(default=None, repr=False)
    """Precomputed SDF grid: always for meshes; for point clouds only after `with_sdf_grid`."""
    surfel_radius: float = 0.0
    """Radius of the surfel discs of the point-cloud SDF [m] (`SURFEL_RADIUS_FACTOR` x the median
    nearest-neighbour spacing); unused when `sdf_grid` is set."""
    _tensors: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.points.shape != self.normals.shape or self.points.ndim != 2 or self.points.shape[1] != 3:
            raise ValueError(
                f"points and normals must both be (P, 3); got {self.points.shape} and {self.normals.shape}"
            )

    @classmethod
    def from_mesh(
        cls,
        mesh: trimesh.Trimesh,
        *,
        name: str = "object",
        num_points: int = 4096,
        seed: int = 0,
        scale: float | None = None,
        sdf: SdfGridConfig = SdfGridConfig(),
        cache_dir: Path | None = DEFAULT_SDF_CACHE_DIR,
        source: Path | None = None,
    ) -> GraspObject:
        """An object from a triangle mesh (not modified; a processed copy is kept).

        The copy has duplicate vertices merged and zero-area and duplicate faces removed; its winding
        is made consistent and outward (by the sign of the volume when closed, by the area-weighted
        direction of the normals relative to the centroid otherwise). ``num_points`` surface samples
        are drawn area-uniformly with ``seed``; their normals are the face normals.
        """
        label = str(source) if source is not None else name
        vertices = np.array(mesh.vertices, dtype=np.float64)
        faces = np.array(mesh.faces, dtype=np.int64).reshape(-1, 3)
        if len(vertices) == 0 or len(faces) == 0:
            raise ObjectLoadError(
                f"{label}: the mesh is empty ({len(vertices)} vertices, {len(faces)} faces); "
                "expected a triangle mesh with at least one face"
            )
        _check_finite(vertices, label, "vertices")
        if faces.min() < 0 or faces.max() >= len(vertices):
            raise ObjectLoadError(f"{label}: face indices out of range for {len(vertices)} vertices")
        if scale is not None:
            vertices = vertices * _check_scale(scale)
        processed = _clean_mesh(vertices, faces, label)
        _warn_if_millimetres(processed.extents, label)
        if num_points < 1:
            raise ValueError(f"num_points must be >= 1, got {num_points}")
        points, face_index = sample_surface(processed, num_points, seed)
        normals = processed.face_normals[face_index]
        grid = mesh_sdf_grid(processed, sdf, cache_dir=cache_dir)
        return cls(
            name=name,
            points=np.ascontiguousarray(points, dtype=np.float32),
            normals=np.ascontiguousarray(normals, dtype=np.float32),
            mesh=processed,
            source=source,
            sdf_grid=grid,
        )

    @classmethod
    def from_point_cloud(
        cls,
        points: np.ndarray,
        normals: np.ndarray | None = None,
        *,
        name: str = "object",
        num_points: int = 4096,
        seed: int = 0,
        scale: float | None = None,
        source: Path | None = None,
    ) -> GraspObject:
        """An object from surface points (P, 3) [m] and optional normals (P, 3).

        A cloud with more than ``num_points`` points is subsampled uniformly at random (``seed``);
        a smaller one is kept whole. Given normals are normalised and trusted; missing ones are
        estimated with `estimate_normals`.
        """
        label = str(source) if source is not None else name
        points = np.asarray(points, dtype=np.float64)
        if points.ndim != 2 or points.shape[1] != 3:
            raise ObjectLoadError(f"{label}: points must have shape (P, 3), got {points.shape}")
        if len(points) == 0:
            raise ObjectLoadError(
                f"{label}: the point cloud is empty; expected at least {MIN_CLOUD_POINTS} points"
            )
        _check_finite(points, label, "points")
        if normals is not None:
            normals = np.asarray(normals, dtype=np.float64)
            if normals.shape != points.shape:
                raise ObjectLoadError(
                    f"{label}: normals must have the shape of the points {points.shape}, got {normals.shape}"
                )
            _check_finite(normals, label, "normals")
        if len(points) < MIN_CLOUD_POINTS:
            raise ObjectLoadError(
                f"{label}: too few points ({len(points)}); a point cloud needs at least {MIN_CLOUD_POINTS}"
            )
        _check_not_degenerate(points, label)
        if scale is not None:
            points = points * _check_scale(scale)
        _warn_if_millimetres(np.ptp(points, axis=0), label)
        if num_points < 1:
            raise ValueError(f"num_points must be >= 1, got {num_points}")
        if len(points) > num_points:
            keep = np.sort(np.random.default_rng(seed).choice(len(points), num_points, replace=False))
            points = points[keep]
            normals = None if normals is None else normals[keep]
        if normals is None:
            normals = estimate_normals(points)
        else:
            length = np.linalg.norm(normals, axis=1)
            if np.any(length < 1e-12):
                raise ObjectLoadError(
                    f"{label}: {int(np.sum(length < 1e-12))} normals have zero length; "
                    "give unit normals or none (they are then estimated)"
                )
            normals = normals / length[:, None]
        spacing, _ = KDTree(points).query(points, k=2)
        return cls(
            name=name,
            points=np.ascontiguousarray(points, dtype=np.float32),
            normals=np.ascontiguousarray(normals, dtype=np.float32),
            mesh=None,
            source=source,
            sdf_grid=None,
            surfel_radius=SURFEL_RADIUS_FACTOR * float(np.median(spacing[:, 1])),
        )

    @property
    def extent(self) -> np.ndarray:
        """(3,) size of the axis-aligned bounding box [m] (of the mesh, else of the points)."""
        if self.mesh is not None:
            return np.asarray(self.mesh.extents, dtype=np.float64)
        return np.ptp(self.points.astype(np.float64), axis=0)

    @cached_property
    def convex_hull(self) -> trimesh.Trimesh:
        """Convex hull of the mesh vertices (or of the points), outward faces, in the object frame."""
        vertices = self.mesh.vertices if self.mesh is not None else self.points.astype(np.float64)
        with np.errstate(divide="ignore", invalid="ignore"):  # trimesh divides by a flat hull's zero volume
            return trimesh.convex.convex_hull(np.asarray(vertices), qhull_options="QbB Pp QJ")

    def signed_distance(self, x: torch.Tensor) -> torch.Tensor:
        """Signed distance at ``x`` (..., 3) in the object frame -> (...) [m]: > 0 outside, < 0 inside.

        Differentiable in ``x``; computed on ``x``'s device and dtype. See the module docstring for
        the mesh (grid) and point-cloud (surfel) methods.
        """
        if x.shape[-1] != 3:
            raise ValueError(f"signed_distance expects points (..., 3), got {tuple(x.shape)}")
        if self.sdf_grid is not None:
            return self.sdf_grid(x)
        return self._surfel_signed_distance(x)

    def signed_distance_and_gradient(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """`signed_distance` at ``x`` (..., 3) and its gradient (..., 3) with respect to ``x``; on a
        grid both are computed directly, for surfels through autograd."""
        if x.shape[-1] != 3:
            raise ValueError(f"signed_distance expects points (..., 3), got {tuple(x.shape)}")
        if self.sdf_grid is not None:
            return self.sdf_grid.value_and_gradient(x)
        with torch.enable_grad():
            leaf = x.detach().requires_grad_(True)
            value = self._surfel_signed_distance(leaf)
            (gradient,) = torch.autograd.grad(value.sum(), leaf)
        return value.detach(), gradient

    def transformed(self, T_new_old: np.ndarray | torch.Tensor) -> GraspObject:
        """The same object expressed in a new frame; ``T_new_old`` (4, 4) is rigid (old -> new)."""
        T = _check_rigid(T_new_old)
        rot, trans = T[:3, :3], T[:3, 3]
        mesh = None
        if self.mesh is not None:
            mesh = self.mesh.copy()
            mesh.apply_transform(T)
        return GraspObject(
            name=self.name,
            points=(self.points.astype(np.float64) @ rot.T + trans).astype(np.float32),
            normals=(self.normals.astype(np.float64) @ rot.T).astype(np.float32),
            mesh=mesh,
            source=self.source,
            sdf_grid=None if self.sdf_grid is None else self.sdf_grid.transformed(T),
            surfel_radius=self.surfel_radius,
        )

    def with_sdf_grid(self, config: SdfGridConfig = SdfGridConfig()) -> GraspObject:
        """This object with its current SDF sampled on a grid (trilinear queries from then on).

        Meant for point clouds queried many times on the CPU (e.g. in the optimiser), where a grid
        lookup is much cheaper than a nearest-neighbour search; a mesh object is returned unchanged.
        The grid spans the padded bounding box of the points, as for meshes; it is not cached on disk.
        """
        if self.sdf_grid is not None:
            return self
        low, high = self.points.min(axis=0).astype(np.float64), self.points.max(axis=0).astype(np.float64)
        grid = empty_grid(low, high, config)
        with torch.no_grad():
            values = self._surfel_signed_distance(torch.as_tensor(grid.node_positions()))
        return dataclasses.replace(
            self,
            sdf_grid=SdfGrid(
                values=values.numpy().reshape(grid.values.shape).astype(np.float32),
                origin=grid.origin,
                spacing=grid.spacing,
            ),
        )

    @cached_property
    def _cloud_tree(self) -> KDTree:
        return KDTree(self.points.astype(np.float64))

    @cached_property
    def collision_points(self) -> np.ndarray:
        """(C, 3) float64 points of the surface for the test of the object entering the hand
        (`goag.plan.closing`): area samples every `COLLISION_POINT_SPACING` or so and points along
        the sharp edges and corners, where a box or a thin part cuts into a phalanx first; a point
        cloud's own points. Deterministic; built on first use."""
        if self.mesh is None:
            return self.points.astype(np.float64)
        count = int(np.clip(self.mesh.area / COLLISION_POINT_SPACING**2, 4096, MAX_COLLISION_POINTS))
        area, _ = sample_surface(self.mesh, count, 1)
        edges, _, _ = sample_sharp_edges([self.mesh], COLLISION_POINT_SPACING, MAX_COLLISION_POINTS // 4)
        return np.concatenate([area, edges])

    @cached_property
    def collision_tree(self) -> KDTree:
        """KD-tree of `collision_points`."""
        return KDTree(self.collision_points)

    @property
    def surface_tree(self) -> KDTree:
        """KD-tree of the surface samples ``points`` (built on first use, then cached)."""
        return self._cloud_tree

    def _surfel_signed_distance(self, x: torch.Tensor) -> torch.Tensor:
        flat = x.reshape(-1, 3)
        all_points, all_normals = self._samples_as_tensors(x.device, x.dtype)
        index = self._nearest_sample(flat)
        points, normals = all_points[index], all_normals[index]
        offset = flat - points
        height = (offset * normals).sum(-1)
        tangential = offset - height[:, None] * normals
        eps = torch.finfo(x.dtype).tiny ** 0.5
        beyond_rim = torch.relu(
            torch.sqrt((tangential * tangential).sum(-1) + eps * eps) - self.surfel_radius
        )
        rim_distance = torch.sign(height) * torch.sqrt(height * height + beyond_rim * beyond_rim + eps * eps)
        distance = torch.where(beyond_rim > 0, rim_distance, height)
        return distance.reshape(x.shape[:-1])

    def _nearest_sample(self, flat: torch.Tensor) -> torch.Tensor:
        """Index (Q,) of the sample nearest each query point (Q, 3): k-d tree on CPU, cdist elsewhere."""
        if flat.device.type == "cpu":
            _, index = self._cloud_tree.query(flat.detach().to(torch.float64).numpy())
            return torch.as_tensor(index, dtype=torch.long)
        return _nearest_by_cdist(self._samples_as_tensors(flat.device, flat.dtype)[0], flat)

    def _samples_as_tensors(
        self, device: torch.device, dtype: torch.dtype
    ) -> tuple[torch.Tensor, torch.Tensor]:
        key = (str(device), dtype)
        if key not in self._tensors:
            self._tensors[key] = (
                torch.as_tensor(self.points, dtype=dtype).to(device),
                torch.as_tensor(self.normals, dtype=dtype).to(device),
            )
        return self._tensors[key]


def _nearest_by_cdist(points: torch.Tensor, queries: torch.Tensor) -> torch.Tensor:
    """Index (Q,) of the nearest of points (P, 3) to each query (Q, 3), in chunks of about 16 M pairs."""
    chunk = max(1, 2**24 // max(1, len(points)))
    parts = [torch.cdist(part.detach(), points).argmin(dim=-1) for part in queries.split(chunk)]
    return torch.cat(parts) if parts else torch.zeros(0, dtype=torch.long, device=queries.device)


def load_object(
    path: str | Path,
    *,
    num_points: int = 4096,
    seed: int = 0,
    scale: float | None = None,
    name: str | None = None,
    sdf: SdfGridConfig = SdfGridConfig(),
    cache_dir: Path | None = DEFAULT_SDF_CACHE_DIR,
) -> GraspObject:
    """Load a mesh or a point cloud file into a `GraspObject`.

    Meshes: OBJ, STL, PLY (with faces), OFF, GLB (scenes are flattened into one mesh).
    Point clouds: PLY without faces (normals from ``nx ny nz`` if present), NPY (P, 3) or (P, 6) with
    normals, NPZ with key ``points`` (P, 3) and optional ``normals`` (P, 3), XYZ text with 3 or 6 columns.
    ``scale`` multiplies every coordinate (``0.001`` for files in millimetres). ``cache_dir=None``
    disables the on-disk SDF cache. Raises `ObjectLoadError` for anything unusable; warns
    (`NonWatertightMeshWarning`, `ObjectUnitsWarning`) where it goes on with a fallback.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in SUPPORTED_EXTENSIONS:
        raise ObjectLoadError(
            f"{path}: unsupported file extension {path.suffix!r}; supported are meshes "
            f"{' '.join(MESH_EXTENSIONS)} and point clouds {' '.join(POINT_CLOUD_EXTENSIONS)}"
        )
    if not path.is_file():
        raise ObjectLoadError(f"{path}: no such file (it does not exist); expected an existing object file")
    name = name if name is not None else path.stem
    if suffix in (".npy", ".npz", ".xyz"):
        points, normals = _read_point_array(path)
        return GraspObject.from_point_cloud(
            points, normals, name=name, num_points=num_points, seed=seed, scale=scale, source=path
        )
    if suffix == ".obj":
        check_obj_file(path)
    try:
        geometry = trimesh.load(path, force=None if suffix == ".ply" else "mesh", process=False)
    except Exception as error:
        if suffix == ".obj":
            _diagnose_obj(path, path.read_bytes())  # names the line, if it finds it
        raise ObjectLoadError(f"{path}: could not be read as {suffix[1:].upper()}: {error}") from error
    if isinstance(geometry, trimesh.Scene):
        geometry = geometry.to_geometry()
    if isinstance(geometry, trimesh.PointCloud) or (
        isinstance(geometry, trimesh.Trimesh) and len(geometry.faces) == 0 and len(geometry.vertices) > 0
    ):
        return GraspObject.from_point_cloud(
            np.asarray(geometry.vertices),
            _ply_vertex_normals(geometry),
            name=name,
            num_points=num_points,
            seed=seed,
            scale=scale,
            source=path,
        )
    if not isinstance(geometry, trimesh.Trimesh):
        raise ObjectLoadError(f"{path}: expected a triangle mesh, got {type(geometry).__name__}")
    return GraspObject.from_mesh(
        geometry,
        name=name,
        num_points=num_points,
        seed=seed,
        scale=scale,
        sdf=sdf,
        cache_dir=cache_dir,
        source=path,
    )


def load_object_set(path: str | Path) -> list[Path]:
    """Paths listed in an object-set file.

    Format: UTF-8 text, one object path per line, relative to the list file's folder (absolute paths
    are kept); ``#`` starts a comment; blank lines are ignored. Raises `ObjectLoadError` naming the
    line of an entry that does not exist or has an unsupported extension, or if the list is empty.
    """
    path = Path(path)
    if not path.is_file():
        raise ObjectLoadError(f"{path}: no such object-set file")
    entries: list[Path] = []
    for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
        entry = line.split("#", 1)[0].strip()
        if not entry:
            continue
        resolved = Path(entry) if Path(entry).is_absolute() else path.parent / entry
        if resolved.suffix.lower() not in SUPPORTED_EXTENSIONS:
            raise ObjectLoadError(
                f"{path}:{number}: {entry!r} has an unsupported extension; supported: {' '.join(SUPPORTED_EXTENSIONS)}"
            )
        if not resolved.is_file():
            raise ObjectLoadError(f"{path}:{number}: {entry!r} not found (looked for {resolved})")
        entries.append(resolved)
    if not entries:
        raise ObjectLoadError(f"{path}: the object set lists no objects")
    return entries


def demo_objects(objects_list: str | Path = DEMO_OBJECTS) -> dict[str, Path]:
    """The demo objects of an object-set file: name (the file stem) → path, in list order."""
    return {path.stem: path for path in load_object_set(objects_list)}


def resolve_object(name: str | Path, objects_list: str | Path = DEMO_OBJECTS) -> Path:
    """The object file ``name`` stands for: an existing file as given, else the demo object of that
    name in ``objects_list``.

    Raises `ObjectLoadError`: for a path (with a folder or a file extension) that is not a file,
    that it does not exist; for a bare name, that no demo object or file of that name exists, with
    the demo names (and the closest one).
    """
    path = Path(name)
    if path.is_file():
        return path
    demos = demo_objects(objects_list)
    if str(name) in demos:
        return demos[str(name)]
    formats = f"mesh ({' '.join(MESH_EXTENSIONS)}) or point-cloud ({' '.join(POINT_CLOUD_EXTENSIONS)}) file"
    if path.is_dir():
        raise ObjectLoadError(f"{path}: is a folder; expected a {formats} or a demo object name")
    if path.suffix or len(path.parts) > 1:
        raise ObjectLoadError(
            f"{path}: no such file (it does not exist); expected an existing {formats} or a demo object name"
        )
    close = difflib.get_close_matches(str(name), list(demos), n=1)
    hint = f" (did you mean '{close[0]}'?)" if close else ""
    raise ObjectLoadError(
        f"unknown object '{name}': no demo object or file of that name{hint}; "
        f"demo objects: {', '.join(demos) or 'none'}; or give the path of a {formats}"
    )


_OBJ_STATEMENTS = frozenset(
    "v vt vn vp f l p o g s mg usemtl mtllib cstype deg bmat step curv curv2 surf parm trim hole scrv sp "
    "end con bevel c_interp d_interp lod maplib usemap shadow_obj trace_obj ctech stech".split()
)
"""The statements of a Wavefront OBJ file."""
_OBJ_ELEMENTS = {
    "v": ("vertex", "vertices", 3, "'v x y z' with three numbers"),
    "vt": ("texture coordinate", "texture coordinates", 1, "'vt u [v [w]]' with numbers"),
    "vn": ("normal", "normals", 3, "'vn x y z' with three numbers"),
}
"""What a face corner ``v/vt/vn`` refers to: singular, plural, the numbers a line needs, its form."""
_OBJ_CORNER = "('i', 'i/t', 'i//n' or 'i/t/n' with vertex numbers from 1)"


def check_obj_file(path: str | Path) -> None:
    """Check the vertex and face lines of a Wavefront OBJ file before it is parsed.

    Raises `ObjectLoadError` naming the first wrong line and what was expected there: a vertex line
    without its three numbers, a face with fewer than three corners, or a corner that is not the
    number of a defined vertex; or a file that is not text or has no vertices. Other statements are
    not checked. A file that passes a fast test of this is not read line by line; one that does
    not is, and then its texture-coordinate and normal lines and numbers are checked too.
    """
    path = Path(path)
    data = path.read_bytes()
    if b"\0" in data[:65536]:
        raise ObjectLoadError(
            f"{path}: not a text file; expected a Wavefront OBJ ('v x y z' and 'f i j k' lines)"
        )
    if not _obj_looks_valid(data):
        _diagnose_obj(path, data)


_OBJ_TOO_MANY_SLASHES = re.compile(rb"/[0-9]*/[0-9]*/")
_OBJ_AFTER_VERTEX_NUMBER = re.compile(rb"/[0-9/]*")


def _obj_looks_valid(data: bytes) -> bool:
    """A fast, conservative test of `check_obj_file`'s conditions on the vertex lines and the vertex
    numbers of the faces (False: read the file line by line to find what is wrong)."""
    if data[:1] in (b" ", b"\t") or b"\n " in data or b"\n\t" in data:
        return False  # indented lines
    lines = data.splitlines()
    vertices = [line[2:] for line in lines if line[:2] in (b"v ", b"v\t")]
    if not vertices or min(map(len, map(bytes.split, vertices))) < 3:
        return False
    if b" ".join(vertices).translate(None, b"0123456789.+-eE \t"):
        return False  # other characters (nan, inf, words, comments)
    faces = [line[2:] for line in lines if line[:2] in (b"f ", b"f\t")]
    if not faces:
        return True
    if min(map(len, map(bytes.split, faces))) < 3:
        return False
    text = b" " + b" ".join(faces).replace(b"\t", b" ")
    if text.translate(None, b"0123456789/ ") or b" /" in text or _OBJ_TOO_MANY_SLASHES.search(text):
        return False  # also corners counted back (negative)
    try:
        first = np.array(_OBJ_AFTER_VERTEX_NUMBER.sub(b"", text).split(), dtype=np.int64)
    except (ValueError, OverflowError):
        return False
    return bool(first.min() >= 1 and first.max() <= len(vertices))


def _diagnose_obj(path: Path, data: bytes) -> None:
    """`check_obj_file` line by line: raise naming the first wrong line (slower; for bad files)."""
    counts = dict.fromkeys(_OBJ_ELEMENTS, 0)
    forward: list[tuple[int, str, int]] = []  # (line, element, number) of corners counted from the start
    unknown: tuple[int, str] | None = None
    for number, raw in enumerate(data.decode("utf-8", errors="replace").splitlines(), start=1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        keyword, *values = line.split()
        where = f"{path} line {number}"
        if keyword in _OBJ_ELEMENTS:
            _, _, needed, form = _OBJ_ELEMENTS[keyword]
            try:
                numbers = [float(value) for value in values[:needed]]
            except ValueError:
                numbers = []
            if len(numbers) < needed:
                raise ObjectLoadError(f"{where}: expected {form}, got {_shorten(raw)!r}")
            counts[keyword] += 1
        elif keyword == "f":
            if len(values) < 3:
                raise ObjectLoadError(
                    f"{where}: expected a face 'f i j k' with at least 3 corners, got {_shorten(raw)!r}"
                )
            for corner in values:
                parts = corner.split("/")
                try:
                    indices = [int(text) if text else None for text in parts]
                except ValueError:
                    indices = []
                if not 1 <= len(indices) <= 3 or indices[0] is None:
                    raise ObjectLoadError(
                        f"{where}: face corner {corner!r} is not a vertex number {_OBJ_CORNER}"
                    )
                for element, index in zip(_OBJ_ELEMENTS, indices, strict=False):
                    singular, plural, _, _ = _OBJ_ELEMENTS[element]
                    if index is None:
                        continue
                    if index == 0:
                        raise ObjectLoadError(
                            f"{where}: face refers to {singular} 0, but they are numbered from 1"
                        )
                    if -index > counts[element]:
                        raise ObjectLoadError(
                            f"{where}: face refers to {singular} {index} (counted back from this line), but only "
                            f"{counts[element]} {plural} are defined before it"
                        )
                    if index > 0:
                        forward.append((number, element, index))
        elif keyword not in _OBJ_STATEMENTS and unknown is None:
            unknown = (number, raw)
    for number, element, index in forward:
        if index > counts[element]:
            singular, plural, _, _ = _OBJ_ELEMENTS[element]
            defined = (
                f"only 1 {singular} is" if counts[element] == 1 else f"only {counts[element]} {plural} are"
            )
            raise ObjectLoadError(
                f"{path} line {number}: face refers to {singular} {index}, but {defined} defined"
            )
    if counts["v"] == 0:
        if unknown is not None:
            raise ObjectLoadError(
                f"{path} line {unknown[0]}: expected a Wavefront OBJ statement ('v x y z', 'f i j k', ...), "
                f"got {_shorten(unknown[1])!r}"
            )
        raise ObjectLoadError(
            f"{path}: no vertices (the mesh is empty); expected a Wavefront OBJ mesh ('v x y z' and 'f i j k' lines)"
        )


def _shorten(text: str, limit: int = 60) -> str:
    text = text.strip()
    return text if len(text) <= limit else text[: limit - 3] + "..."


def estimate_normals(points: np.ndarray, *, k: int = 16) -> np.ndarray:
    """Outward unit normals (P, 3) of a point cloud (P, 3) without normals.

    Method: the direction of least variance of the ``k`` nearest neighbours (PCA), first oriented away
    from the centroid, then made consistent by propagation along a minimum spanning tree of the k-NN
    graph weighted by ``1 - |<n_i, n_j>|`` (Hoppe et al. 1992), flipping a child that disagrees with its
    parent. Each connected part of the graph starts from its point farthest from the centroid, whose
    away-from-centroid orientation is outward. Closed, reasonably sampled surfaces come out outward;
    sheets thinner than the sample spacing may not.
    """
    points = np.asarray(points, dtype=np.float64)
    count = len(points)
    if points.ndim != 2 or points.shape[1] != 3 or count < 4 or k < 3:
        raise ValueError(f"estimate_normals needs points (P >= 4, 3) and k >= 3; got {points.shape}, k={k}")
    k = int(min(k, count - 1))
    neighbours = np.asarray(KDTree(points).query(points, k=k + 1)[1])
    local = points[neighbours] - points[neighbours].mean(axis=1, keepdims=True)
    _, eigenvectors = np.linalg.eigh(np.einsum("pki,pkj->pij", local, local))
    normals = eigenvectors[:, :, 0]
    centroid = points.mean(axis=0)
    away = points - centroid
    normals[np.einsum("pi,pi->p", normals, away) < 0] *= -1.0

    rows = np.repeat(np.arange(count), k)
    cols = neighbours[:, 1:].reshape(-1)
    weights = 1.0 - np.abs(np.einsum("pi,pi->p", normals[rows], normals[cols])) + 1e-6
    graph = coo_matrix((weights, (rows, cols)), shape=(count, count)).tocsr()
    graph = graph.maximum(graph.T)
    tree = minimum_spanning_tree(graph)
    tree = tree + tree.T
    _, component = connected_components(tree, directed=False)
    distance_from_centroid = np.linalg.norm(away, axis=1)
    for part in np.unique(component):
        members = np.flatnonzero(component == part)
        root = members[np.argmax(distance_from_centroid[members])]
        order, parent = breadth_first_order(tree, root, directed=False, return_predecessors=True)
        for node in order[1:]:
            if normals[node] @ normals[parent[node]] < 0:
                normals[node] *= -1.0
    return normals / np.linalg.norm(normals, axis=1, keepdims=True)


def _clean_mesh(vertices: np.ndarray, faces: np.ndarray, label: str) -> trimesh.Trimesh:
    mesh = trimesh.Trimesh(vertices=vertices, faces=faces, process=True)
    mesh.update_faces(mesh.nondegenerate_faces(height=1e-12))
    mesh.update_faces(mesh.unique_faces())
    mesh.remove_unreferenced_vertices()
    if len(mesh.faces) == 0 or mesh.area < 1e-12:
        raise ObjectLoadError(
            f"{label}: the mesh is degenerate (zero surface area after removing zero-area faces); "
            "expected a surface with area"
        )
    if not mesh.is_winding_consistent:
        trimesh.repair.fix_winding(mesh)
    if mesh.is_watertight:
        if mesh.volume < 0:
            mesh.invert()
    else:
        warnings.warn(
            f"{label}: the mesh is not watertight (holes or open edges); its SDF sign comes from the "
            "pseudo-normal of the nearest surface feature, which is unreliable near the holes, and the "
            "outward direction of its faces is guessed from the centroid",
            NonWatertightMeshWarning,
            stacklevel=4,
        )
        outward = np.einsum("fi,fi->f", mesh.face_normals, mesh.triangles_center - mesh.centroid)
        if np.sum(mesh.area_faces * outward) < 0:
            mesh.invert()
    return mesh


def _read_point_array(path: Path) -> tuple[np.ndarray, np.ndarray | None]:
    """Points (P, 3) and normals (P, 3) or None from an NPY, NPZ or XYZ file."""
    suffix = path.suffix.lower()
    try:
        if suffix == ".npz":
            with np.load(path, allow_pickle=False) as data:
                if "points" not in data:
                    raise ObjectLoadError(
                        f"{path}: an NPZ point cloud needs the key 'points' (P, 3) and optionally "
                        f"'normals' (P, 3); found keys {sorted(data.keys())}"
                    )
                points = np.asarray(data["points"], dtype=np.float64)
                normals = np.asarray(data["normals"], dtype=np.float64) if "normals" in data else None
            return points, normals
        if suffix == ".npy":
            array = np.load(path, allow_pickle=False)
        else:
            text = path.read_text(encoding="utf-8").replace(",", " ")
            lines = [line for line in text.splitlines() if line.strip() and not line.lstrip().startswith("#")]
            array = np.array([[float(value) for value in line.split()] for line in lines], dtype=np.float64)
    except ObjectLoadError:
        raise
    except (OSError, ValueError) as error:
        raise ObjectLoadError(f"{path}: could not be read as {suffix[1:].upper()}: {error}") from error
    array = np.asarray(array, dtype=np.float64)
    if array.size == 0:
        raise ObjectLoadError(
            f"{path}: the point cloud is empty; expected at least {MIN_CLOUD_POINTS} points"
        )
    if array.ndim != 2 or array.shape[1] not in (3, 6):
        raise ObjectLoadError(
            f"{path}: expected an array (P, 3) of points or (P, 6) of points and normals, got shape {array.shape}"
        )
    return array[:, :3], (array[:, 3:] if array.shape[1] == 6 else None)


def _ply_vertex_normals(geometry: trimesh.PointCloud | trimesh.Trimesh) -> np.ndarray | None:
    raw = geometry.metadata.get("_ply_raw", {}).get("vertex", {}).get("data")
    if isinstance(raw, dict) and all(key in raw for key in ("nx", "ny", "nz")):
        return np.stack(
            [np.asarray(raw[key], dtype=np.float64).reshape(-1) for key in ("nx", "ny", "nz")], axis=1
        )
    return None


def _check_finite(array: np.ndarray, label: str, what: str) -> None:
    """Raise unless every row of ``array`` (n, 3) is finite; ``what`` names the rows (plural)."""
    finite = np.asarray(np.isfinite(array).all(axis=-1))
    if not np.all(finite):
        raise ObjectLoadError(
            f"{label}: {int(np.sum(~finite))} of {len(finite)} {what} have NaN or infinite coordinates; "
            "expected finite values"
        )


def _check_not_degenerate(points: np.ndarray, label: str) -> None:
    singular = np.linalg.svd(points - points.mean(axis=0), compute_uv=False)
    if singular[0] <= 1e-12 * max(1.0, float(np.abs(points).max())):
        raise ObjectLoadError(f"{label}: all points are identical; expected points spread over a surface")
    if singular[1] <= 1e-6 * singular[0]:
        raise ObjectLoadError(f"{label}: all points are collinear; expected points spread over a surface")


def _check_scale(scale: float) -> float:
    if not np.isfinite(scale) or scale <= 0:
        raise ValueError(f"scale must be a positive finite number, got {scale}")
    return float(scale)


def _warn_if_millimetres(extent: np.ndarray, label: str) -> None:
    largest = float(np.max(extent))
    if largest > MILLIMETRE_SUSPECT_EXTENT_M:
        warnings.warn(
            f"{label}: the largest extent is {largest:.3g} m, too large for a graspable object; the file is "
            "probably in millimetres: load it with scale=0.001",
            ObjectUnitsWarning,
            stacklevel=4,
        )


def _check_rigid(T: np.ndarray | torch.Tensor) -> np.ndarray:
    if isinstance(T, torch.Tensor):
        T = T.detach().cpu().numpy()
    T = np.asarray(T, dtype=np.float64)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise ValueError(f"expected a finite (4, 4) homogeneous transform, got shape {T.shape}")
    rot = T[:3, :3]
    if (
        not np.allclose(rot.T @ rot, np.eye(3), atol=1e-5)
        or np.linalg.det(rot) < 0
        or not np.allclose(T[3], [0, 0, 0, 1])
    ):
        raise ValueError(
            "expected a rigid transform: orthonormal rotation with det +1 and last row [0, 0, 0, 1]"
        )
    return T
