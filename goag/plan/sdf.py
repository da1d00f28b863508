"""Signed distance of a triangle mesh, precomputed on a regular grid and queried in torch.

Signed distances are precomputed on a regular grid over the padded bounding box (`SdfGridConfig`)
and queried by trilinear interpolation in torch (differentiable in the query point). Outside the
grid the value is the grid value at the nearest grid point plus the distance to the grid box, so
the gradient still points away from the object. The grid is built from exact point-to-triangle
distances in a narrow band around the surface (candidate triangles from a k-d tree over dense
surface samples), signed with the angle-weighted pseudo-normal of the closest feature (face, edge
or vertex; Baerentzen & Aanaes 2005), which is exact for closed manifold meshes. Away from the band
each node takes the closest surface point of its nearest band node (a Euclidean distance
transform), and that node's sign. Grids are cached on disk (`DEFAULT_SDF_CACHE_DIR`), keyed by a
hash of the processed mesh and the grid settings.

Frames and units: metres; a grid is queried in the object frame through ``T_grid_object``.
"""

from __future__ import annotations

import hashlib
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
import trimesh
from scipy import ndimage
from scipy.spatial import KDTree

from ..files import atomic_write
from ..paths import CACHE_DIR

__all__ = [
    "DEFAULT_SDF_CACHE_DIR",
    "SdfGrid",
    "SdfGridConfig",
    "empty_grid",
    "mesh_sdf_grid",
    "sample_surface",
    "trilinear",
]

DEFAULT_SDF_CACHE_DIR: Path = CACHE_DIR / "sdf"
"""Where mesh SDF grids are cached: ``sdf/`` in goag's cache folder (:mod:`goag.paths`)."""

_SDF_CACHE_VERSION = b"goag-sdf-grid-v1"
_CANDIDATE_TRIANGLES = 4
_REFINEMENT_PASSES = 1
_SAMPLE_SPACING = 0.5
_NEIGHBOUR_SHIFTS = ((1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1))


@dataclass(frozen=True)
class SdfGridConfig:
    """How the signed-distance grid of a mesh is built."""

    resolution: int = 64
    """Grid nodes along each axis of the padded bounding box."""
    padding: float = 0.1
    """Padding on every side of the bounding box, as a fraction of the largest extent."""
    min_padding: float = 0.01
    """Smallest padding on every side [m]."""
    band: float = 1.5
    """Half-width of the band of exact distances, in voxel diagonals."""

    def __post_init__(self) -> None:
        if self.resolution < 4:
            raise ValueError(f"SdfGridConfig.resolution must be >= 4, got {self.resolution}")
        if self.padding < 0 or self.min_padding <= 0 or self.band <= 0:
            raise ValueError(f"SdfGridConfig padding, min_padding and band must be positive, got {self}")


@dataclass(frozen=True, eq=False)
class SdfGrid:
    """Signed distances on a regular grid, queried by trilinear interpolation.

    Node ``(i, j, k)`` sits at ``origin + (i, j, k) * spacing`` in the grid frame; a query point ``x``
    given in the object frame is first mapped to the grid frame with ``T_grid_object``.
    """

    values: np.ndarray = field(repr=False)
    """(X, Y, Z) float32 signed distance at the nodes [m]."""
    origin: np.ndarray
    """(3,) position of node (0, 0, 0) in the grid frame [m]."""
    spacing: np.ndarray
    """(3,) node spacing along each axis [m]."""
    T_grid_object: np.ndarray = field(default_factory=lambda: np.eye(4), repr=False)
    """(4, 4) rigid transform from the object frame to the grid frame."""
    _tensors: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        """Signed distance at ``x`` (..., 3) in the object frame [m] -> (...) [m], differentiable in x."""
        values, _, u, u_in, beyond = self._node_coordinates(x)
        return trilinear(values, u_in) + torch.linalg.vector_norm(beyond, dim=-1)

    def value_and_gradient(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Signed distance (...) [m] and its gradient with respect to ``x`` (..., 3), object frame,
        written out (no autograd): the same values and gradients as autograd through ``self(x)``."""
        values, upper, u, u_in, beyond = self._node_coordinates(x)
        _, _, spacing, rot, _ = self._as_tensors(x.device, x.dtype)
        outside = torch.linalg.vector_norm(beyond, dim=-1)
        inner, d_inner = _trilinear_and_gradient(values, u_in)
        # The clamp passes the interpolation's gradient only along axes within the grid; beyond it,
        # the distance to the grid's box takes over.
        within = (u >= 0.0) & (u <= upper)
        d_outside = beyond * spacing / outside.clamp(min=1e-30)[..., None]
        d_u = torch.where(within, d_inner, 0.0) + torch.where(outside[..., None] > 0, d_outside, 0.0)
        return inner + outside, (d_u / spacing) @ rot

    def _node_coordinates(self, x: torch.Tensor) -> tuple[torch.Tensor, ...]:
        """For object-frame points x (..., 3): the grid values, the largest node index (3,), the
        continuous node indices u, u clamped into the grid, and the offset beyond the grid's box
        [m] (zero inside it)."""
        values, origin, spacing, rot, trans = self._as_tensors(x.device, x.dtype)
        upper = torch.tensor(self.values.shape, device=x.device, dtype=x.dtype) - 1
        u = (x @ rot.T + trans - origin) / spacing
        u_in = torch.minimum(torch.clamp(u, min=0.0), upper)
        return values, upper, u, u_in, (u - u_in) * spacing

    def transformed(self, T_new_old: np.ndarray) -> SdfGrid:
        """The same grid seen from a new object frame (``T_new_old`` rigid (4, 4))."""
        return SdfGrid(
            values=self.values,
            origin=self.origin,
            spacing=self.spacing,
            T_grid_object=self.T_grid_object @ _rigid_inverse(T_new_old),
        )

    def node_positions(self) -> np.ndarray:
        """(X*Y*Z, 3) node positions in the grid frame [m], C order (x slowest)."""
        axes = [self.origin[i] + self.spacing[i] * np.arange(self.values.shape[i]) for i in range(3)]
        return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)

    def _as_tensors(self, device: torch.device, dtype: torch.dtype) -> tuple[torch.Tensor, ...]:
        key = (str(device), dtype)
        if key not in self._tensors:
            self._tensors[key] = tuple(
                torch.as_tensor(np.ascontiguousarray(a), dtype=dtype).to(device)
                for a in (
                    self.values,
                    self.origin,
                    self.spacing,
                    self.T_grid_object[:3, :3],
                    self.T_grid_object[:3, 3],
                )
            )
        return self._tensors[key]


def mesh_sdf_grid(
    mesh: trimesh.Trimesh, config: SdfGridConfig = SdfGridConfig(), *, cache_dir: Path | None = None
) -> SdfGrid:
    """The signed-distance grid of an outward-wound mesh, read from or written to ``cache_dir``.

    See the module docstring for the method. Cache files are ``sdf_<hash>.npz`` (no pickles), written
    atomically; an unreadable or mismatching cache file is rebuilt.
    """
    key = _sdf_cache_key(mesh, config)
    cache_file = None if cache_dir is None else Path(cache_dir) / f"sdf_{key[:24]}.npz"
    if cache_file is not None and cache_file.is_file():
        try:
            with np.load(cache_file, allow_pickle=False) as data:
                if str(data["key"]) == key:
                    return SdfGrid(
                        values=data["values"].astype(np.float32),
                        origin=data["origin"].astype(np.float64),
                        spacing=data["spacing"].astype(np.float64),
                    )
        except (OSError, KeyError, ValueError):
            pass
    grid = _build_sdf_grid(mesh, config)
    if cache_file is not None:
        _write_cache(cache_file, key, grid)
    return grid


def sample_surface(mesh: trimesh.Trimesh, count: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Area-uniform surface samples (count, 3) and their face indices (count,), deterministic for a seed."""
    result = trimesh.sample.sample_surface(mesh, count, seed=seed)
    return np.asarray(result[0], dtype=np.float64), np.asarray(result[1], dtype=np.int64)


def empty_grid(low: np.ndarray, high: np.ndarray, config: SdfGridConfig) -> SdfGrid:
    """A zero grid over the box [low, high] (3,) padded as ``config`` says."""
    pad = max(config.padding * float(np.max(high - low)), config.min_padding)
    low, high = low - pad, high + pad
    shape = (config.resolution,) * 3
    return SdfGrid(
        values=np.zeros(shape, np.float32), origin=low, spacing=(high - low) / (config.resolution - 1)
    )


def _build_sdf_grid(mesh: trimesh.Trimesh, config: SdfGridConfig) -> SdfGrid:
    # Our own builder rather than a library's: point-cloud-utils' exact signed distance gave the same
    # signs (holed scans included) but was several times slower per core on the demo set, and
    # pysdf, mesh-to-sdf and trimesh were ruled out; see docs/results/sdf_libraries.md.
    grid = empty_grid(mesh.bounds[0], mesh.bounds[1], config)
    low, spacing, shape = grid.origin, grid.spacing, grid.values.shape
    nodes = grid.node_positions()

    # Band: nodes within `band` of a dense surface sample (found on the grid, not by k-d tree queries,
    # which are slow for nodes far from every sample).
    sample_count = int(np.clip(mesh.area / (_SAMPLE_SPACING * spacing.max()) ** 2, 10_000, 300_000))
    samples, sample_face = sample_surface(mesh, sample_count, 0)
    samples = np.concatenate([samples, mesh.triangles_center])
    sample_face = np.concatenate([sample_face, np.arange(len(mesh.faces))])
    occupied = np.zeros(shape, dtype=bool)
    occupied[tuple(np.rint((samples - low) / spacing).astype(np.int64).T)] = True
    band = config.band * float(np.linalg.norm(spacing))
    distance_to_samples = np.asarray(ndimage.distance_transform_edt(~occupied, sampling=spacing))
    in_band = (distance_to_samples <= band).reshape(-1)
    band_nodes = nodes[in_band]

    _, candidates = KDTree(samples).query(band_nodes, k=_CANDIDATE_TRIANGLES)
    candidate_faces = sample_face[candidates.reshape(len(band_nodes), -1)]
    triangles = mesh.triangles[candidate_faces.reshape(-1)]
    queries = np.repeat(band_nodes, candidate_faces.shape[1], axis=0)
    closest, feature = _closest_point_on_triangles(queries, triangles)
    distance = np.linalg.norm(queries - closest, axis=1).reshape(candidate_faces.shape)
    rows = np.arange(len(band_nodes))
    flat_best = rows * candidate_faces.shape[1] + np.argmin(distance, axis=1)
    closest = closest[flat_best]
    pseudo_normals = _pseudo_normals(mesh)[candidate_faces.reshape(-1)[flat_best], feature[flat_best]]
    sign = np.where(np.einsum("pi,pi->p", band_nodes - closest, pseudo_normals) < 0, -1.0, 1.0)

    # Away from the band: the closest surface point and sign of the nearest band node, then refined
    # by taking the best closest point among the neighbours' (a vector distance transform pass).
    node_closest = np.zeros((len(nodes), 3))
    node_sign = np.zeros(len(nodes))
    node_closest[in_band] = closest
    node_sign[in_band] = sign
    nearest_band = np.asarray(
        ndimage.distance_transform_edt(
            ~in_band.reshape(shape), sampling=spacing, return_distances=False, return_indices=True
        )
    )
    source = np.ravel_multi_index(tuple(nearest_band.reshape(3, -1)), shape)
    node_closest = node_closest[source].reshape(*shape, 3)
    node_sign = node_sign[source].reshape(shape)
    nodes = nodes.reshape(*shape, 3)
    far = ~in_band.reshape(shape)
    best = np.einsum("...i,...i->...", nodes - node_closest, nodes - node_closest)
    for _ in range(_REFINEMENT_PASSES):
        for shift in _NEIGHBOUR_SHIFTS:
            moved_closest = np.roll(node_closest, shift, axis=(0, 1, 2))
            offset = nodes - moved_closest
            candidate = np.einsum("...i,...i->...", offset, offset)
            better = far & (candidate < best)
            best[better] = candidate[better]
            node_closest[better] = moved_closest[better]
            node_sign[better] = np.roll(node_sign, shift, axis=(0, 1, 2))[better]
    best = np.sqrt(best)
    return SdfGrid(values=(node_sign * best).astype(np.float32), origin=low, spacing=spacing)


def _closest_point_on_triangles(points: np.ndarray, triangles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Closest points (n, 3) on triangles (n, 3, 3) to points (n, 3), and the closest feature (n,).

    Feature codes: 0 face interior; 1, 2, 3 edges (v0 v1), (v1 v2), (v2 v0); 4, 5, 6 vertices v0, v1,
    v2. Ericson, Real-Time Collision Detection, 5.1.5, vectorised.
    """
    a, b, c = triangles[:, 0], triangles[:, 1], triangles[:, 2]
    ab, ac = b - a, c - a
    ap, bp, cp = points - a, points - b, points - c
    d1, d2 = np.einsum("ij,ij->i", ab, ap), np.einsum("ij,ij->i", ac, ap)
    d3, d4 = np.einsum("ij,ij->i", ab, bp), np.einsum("ij,ij->i", ac, bp)
    d5, d6 = np.einsum("ij,ij->i", ab, cp), np.einsum("ij,ij->i", ac, cp)
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
    with np.errstate(divide="ignore", invalid="ignore"):
        denom = va + vb + vc
        v, w = vb / denom, vc / denom
        closest = a + ab * v[:, None] + ac * w[:, None]
        feature = np.zeros(len(points), dtype=np.int64)
        # Later regions override earlier ones: vertices beat edges beat the face interior.
        edge_regions = (
            (2, (va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0), b, c - b, (d4 - d3) / ((d4 - d3) + (d5 - d6))),
            (3, (vb <= 0) & (d2 >= 0) & (d6 <= 0), a, ac, d2 / (d2 - d6)),
            (1, (vc <= 0) & (d1 >= 0) & (d3 <= 0), a, ab, d1 / (d1 - d3)),
        )
        for code, mask, start, direction, t in edge_regions:
            closest[mask] = start[mask] + t[mask, None] * direction[mask]
            feature[mask] = code
    for code, mask, corner in (
        (6, (d6 >= 0) & (d5 <= d6), c),
        (5, (d3 >= 0) & (d4 <= d3), b),
        (4, (d1 <= 0) & (d2 <= 0), a),
    ):
        closest[mask] = corner[mask]
        feature[mask] = code
    bad = ~np.isfinite(closest).all(axis=1)
    if np.any(bad):
        closest[bad] = a[bad]
        feature[bad] = 4
    return closest, feature


def _pseudo_normals(mesh: trimesh.Trimesh) -> np.ndarray:
    """(F, 7, 3) angle-weighted pseudo-normal per face and feature code of `_closest_point_on_triangles`."""
    faces = np.asarray(mesh.faces)
    face_normals = np.asarray(mesh.face_normals)
    edges = np.sort(faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    _, edge_id = np.unique(edges, axis=0, return_inverse=True)
    edge_id = edge_id.reshape(-1)
    edge_normals = np.zeros((edge_id.max() + 1, 3))
    np.add.at(edge_normals, edge_id, np.repeat(face_normals, 3, axis=0))
    vertex_normals = np.zeros((len(mesh.vertices), 3))
    np.add.at(
        vertex_normals,
        faces.reshape(-1),
        (np.asarray(mesh.face_angles)[..., None] * face_normals[:, None]).reshape(-1, 3),
    )
    table = np.concatenate(
        [face_normals[:, None], edge_normals[edge_id].reshape(-1, 3, 3), vertex_normals[faces]], axis=1
    )
    return table


def _sdf_cache_key(mesh: trimesh.Trimesh, config: SdfGridConfig) -> str:
    digest = hashlib.sha256(_SDF_CACHE_VERSION)
    digest.update(np.ascontiguousarray(mesh.vertices, dtype=np.float64).tobytes())
    digest.update(np.ascontiguousarray(mesh.faces, dtype=np.int64).tobytes())
    digest.update(repr((config.resolution, config.padding, config.min_padding, config.band)).encode())
    return digest.hexdigest()


def _write_cache(cache_file: Path, key: str, grid: SdfGrid) -> None:
    arrays = {"key": np.array(key), "values": grid.values, "origin": grid.origin, "spacing": grid.spacing}
    try:
        atomic_write(cache_file, lambda stream: np.savez(stream, **arrays))  # type: ignore[arg-type]
    except OSError as error:
        warnings.warn(
            f"could not write the SDF cache {cache_file}: {error}; continuing without it", stacklevel=3
        )


def _cell(values: torch.Tensor, u: torch.Tensor) -> tuple[dict, tuple[torch.Tensor, ...]]:
    """The eight node values of the grid cell around each u (..., 3) (continuous node indices inside
    the grid), keyed (i, j, k) ∈ {0, 1}³, and u's fractions (fx, fy, fz) within the cell."""
    size_x, size_y, size_z = values.shape
    upper = torch.tensor([size_x - 2, size_y - 2, size_z - 2], device=u.device)
    base = torch.minimum(u.detach().floor().long().clamp(min=0), upper)
    frac = u - base.to(u.dtype)
    flat = values.reshape(-1)
    index = (base[..., 0] * size_y + base[..., 1]) * size_z + base[..., 2]
    corner = {
        (i, j, k): flat[index + (i * size_y + j) * size_z + k] for i in (0, 1) for j in (0, 1) for k in (0, 1)
    }
    return corner, (frac[..., 0], frac[..., 1], frac[..., 2])


def trilinear(values: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
    """Trilinear interpolation of values (X, Y, Z) at continuous node indices u (..., 3) inside the
    grid (``0 <= u <= shape − 1``; clamp first for the border's value beyond it): the one grid
    interpolation of the package (the SDF grid and the object field, `goag.plan.object_field`)."""
    corner, (fx, fy, fz) = _cell(values, u)
    c00 = torch.lerp(corner[0, 0, 0], corner[1, 0, 0], fx)
    c01 = torch.lerp(corner[0, 0, 1], corner[1, 0, 1], fx)
    c10 = torch.lerp(corner[0, 1, 0], corner[1, 1, 0], fx)
    c11 = torch.lerp(corner[0, 1, 1], corner[1, 1, 1], fx)
    return torch.lerp(torch.lerp(c00, c10, fy), torch.lerp(c01, c11, fy), fz)


def _trilinear_and_gradient(values: torch.Tensor, u: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """`trilinear` and its gradient with respect to u (..., 3), computed directly."""
    corner, (fx, fy, fz) = _cell(values, u)
    # Along x first (c_jk), then y (c0, c1), then z, as `trilinear`; each derivative is the
    # difference along its axis interpolated along the other two.
    c = {(j, k): torch.lerp(corner[0, j, k], corner[1, j, k], fx) for j in (0, 1) for k in (0, 1)}
    d_x = {(j, k): corner[1, j, k] - corner[0, j, k] for j in (0, 1) for k in (0, 1)}
    c0, c1 = torch.lerp(c[0, 0], c[1, 0], fy), torch.lerp(c[0, 1], c[1, 1], fy)
    gradient = torch.stack(
        [
            torch.lerp(torch.lerp(d_x[0, 0], d_x[1, 0], fy), torch.lerp(d_x[0, 1], d_x[1, 1], fy), fz),
            torch.lerp(c[1, 0] - c[0, 0], c[1, 1] - c[0, 1], fz),
            c1 - c0,
        ],
        dim=-1,
    )
    return torch.lerp(c0, c1, fz), gradient


def _rigid_inverse(T: np.ndarray) -> np.ndarray:
    inverse = np.eye(4)
    inverse[:3, :3] = T[:3, :3].T
    inverse[:3, 3] = -T[:3, :3].T @ T[:3, 3]
    return inverse
