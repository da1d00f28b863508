"""The aligned distance field of an object, precomputed once and looked up for any palm pose.

The aligned distance is invariant under one rigid motion applied to the basis point, the surface
point and its normal together. So the field F_O of an object seen from a palm pose is the field of
the object *in its own frame*, read at the basis points moved into the object frame:
``F_O(w; T_object_palm) = f(T_object_palm · w)``. :class:`ObjectField` computes ``f`` exactly
(minimum over every object point, normals negated as at inference) on two nested regular grids in
the object frame — a fine one around the object and a coarse one over the whole reach of a hand —
and reads it by trilinear interpolation. The pair cost (before the final square root of the
release formula) is what is interpolated, since it varies linearly with distance near the surface.

Far outside the coarse grid the cost grows like the distance, which is how it is extrapolated.
Planning a new pose then costs one lookup of M points instead of M × P pair costs; the benchmark
reports the error against the exact field.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from ..hand.fields import FieldConfig, finish_distance, min_pair_cost
from .objects import GraspObject
from .sdf import trilinear


@dataclass(frozen=True)
class ObjectFieldConfig:
    """Grid settings of :class:`ObjectField`."""

    fine_spacing: float = 0.004
    """Node spacing of the grid around the object [m]."""
    fine_padding: float = 0.02
    """Margin of the fine grid around the object's bounding box [m]."""
    coarse_spacing: float = 0.02
    """Node spacing of the grid over a hand's reach [m]."""
    coarse_padding: float = 0.3
    """Margin of the coarse grid around the object's bounding box [m] (a hand's reach)."""
    max_points: int = 2048
    """Object surface points used (a deterministic subset when the object has more)."""


class _Grid:
    def __init__(self, low: np.ndarray, high: np.ndarray, spacing: float):
        self.shape = np.maximum(np.ceil((high - low) / spacing).astype(int) + 1, 2)
        self.low = low
        self.spacing = (high - low) / (self.shape - 1)
        self.values: Tensor | None = None

    def nodes(self) -> np.ndarray:
        axes = [self.low[i] + self.spacing[i] * np.arange(self.shape[i]) for i in range(3)]
        return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)

    def lookup(self, x: Tensor) -> tuple[Tensor, Tensor]:
        """Trilinear values at x (..., 3) (the border's beyond the grid) and whether x is inside it."""
        assert self.values is not None
        low = torch.as_tensor(self.low, dtype=x.dtype, device=x.device)
        spacing = torch.as_tensor(self.spacing, dtype=x.dtype, device=x.device)
        upper = torch.as_tensor(self.shape - 1, dtype=x.dtype, device=x.device)
        u = (x - low) / spacing  # continuous node indices
        inside = ((u >= 0) & (u <= upper)).all(-1)
        values = self.values.to(device=x.device, dtype=x.dtype)
        return trilinear(values, torch.minimum(u.clamp(min=0.0), upper)), inside


class ObjectField:
    """Precomputed aligned-distance field of one object (object frame), see the module docstring."""

    def __init__(
        self,
        obj: GraspObject,
        fields: FieldConfig = FieldConfig(),
        cfg: ObjectFieldConfig = ObjectFieldConfig(),
    ):
        self.fields = fields
        self.cfg = cfg
        points = np.asarray(obj.points, dtype=np.float32)
        normals = np.asarray(obj.normals, dtype=np.float32)
        if len(points) > cfg.max_points:
            keep = np.random.default_rng(0).choice(len(points), cfg.max_points, replace=False)
            points, normals = points[keep], normals[keep]
        low, high = points.min(0).astype(np.float64), points.max(0).astype(np.float64)
        self.fine = _Grid(low - cfg.fine_padding, high + cfg.fine_padding, cfg.fine_spacing)
        self.coarse = _Grid(low - cfg.coarse_padding, high + cfg.coarse_padding, cfg.coarse_spacing)
        p = torch.from_numpy(points)[None]
        n = -torch.from_numpy(normals)[None]
        for grid in (self.fine, self.coarse):
            nodes = torch.from_numpy(grid.nodes()).float()
            cost, _ = min_pair_cost(p, n, nodes, fields)
            grid.values = cost[0].reshape(*grid.shape)
        self._center = torch.from_numpy((low + high) / 2).float()
        self._points = torch.from_numpy(points)

    def cost(self, x: Tensor) -> Tensor:
        """Minimum pair cost at object-frame points x (..., 3)."""
        fine, in_fine = self.fine.lookup(x)
        coarse, in_coarse = self.coarse.lookup(x)
        out = torch.where(in_fine, fine, coarse)
        # Beyond the coarse grid: the boundary value plus the distance to the grid box, scaled
        # like the cost (which grows at least linearly with distance).
        if not bool(in_coarse.all()):
            low = torch.as_tensor(self.coarse.low, dtype=x.dtype)
            high = low + torch.as_tensor(self.coarse.spacing * (self.coarse.shape - 1), dtype=x.dtype)
            outside = (x - x.clamp(low, high)).norm(dim=-1)
            out = torch.where(in_coarse, out, out + outside)
        return out

    def __call__(self, T_object_palm: Tensor, basis: Tensor) -> Tensor:
        """F_O (B, M) for palm poses (B, 4, 4) and basis points (M, 3) in the palm frame."""
        w = basis[None] @ T_object_palm[:, :3, :3].transpose(1, 2) + T_object_palm[:, None, :3, 3]
        return finish_distance(self.cost(w.cpu()), self.fields).to(basis.device)
