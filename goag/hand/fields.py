"""Aligned distances, distance fields and contact fields on the workspace basis points.

For a point ``p`` with outward unit normal ``n`` and a basis point ``w``, with ``d = ‖w − p‖``:

* ``release`` (default, the authors' public code): ``cos = ⟨w − p, n⟩ / d`` and the field is
  ``F(w) = sqrt(min_p d·e^{γ(1 − cos)} / s)`` with ``s = 0.1``.
* ``paper`` (Eq. 2 as printed): ``F(w) = min_p e^{γ(1 − ⟨w − p, n⟩)} · sqrt(d)``. In metres the dot
  product is tiny, so the exponential is nearly constant; that is why the release normalises the
  direction. Both are kept so that the difference can be measured.

Sign convention: the field is small **in front of** a surface (along its outward normal) and
large behind it, so a basis point just in front of a finger pad is near, one just outside the back
of the finger is far. At inference the object's normals are negated (``negate_normals``): its
field is then small just inside its surface, which is where a hand's pad field was small when the
pad touched it, so a hand and an object touching it give the same small values there.

Contact field ``c̃`` from the distance ``D`` of a contact set:

* ``release``: ``c = 2(σ(1/D) − 0.5)``, then min–max normalised per sample (so its maximum is 1);
  this spreads the values over [0, 1] at the scale of a hand.
* ``paper``: ``c = 1 − 2(σ(D) − 0.5)``.

Every function is vectorised over a batch and chunked over points so that memory stays bounded
(about ``FieldConfig.chunk_elements`` pairs at a time).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import torch
from torch import Tensor

from ..errors import GoagError


@dataclass(frozen=True)
class FieldConfig:
    """How aligned distances and contact fields are computed."""

    distance: Literal["release", "paper"] = "release"
    """Aligned-distance formula (see the module docstring)."""
    contact: Literal["release", "paper"] = "release"
    """Contact-field formula (see the module docstring)."""
    gamma: float = 2.0
    """γ, the weight of misalignment in the aligned distance."""
    release_scale: float = 0.1
    """s in the release's ``sqrt(min d·e^{γ(1−cos)} / s)``."""
    normalize_contact: bool = True
    """Min–max normalise the release contact field per sample."""
    chunk_elements: int = 1 << 23
    """Upper bound on point–basis pairs held in memory at once."""


def pair_cost(points: Tensor, normals: Tensor, basis: Tensor, cfg: FieldConfig) -> Tensor:
    """Per-pair cost whose minimum over points gives the field (before the final transform).

    points (B, P, 3), normals (B, P, 3) outward unit, basis (M, 3) → (B, P, M). For ``release``
    the cost is ``d·e^{γ(1−cos)}`` [m]; for ``paper`` it is ``e^{γ(1−⟨w−p,n⟩)}·sqrt(d)``.
    """
    diff = basis[None, None, :, :] - points[:, :, None, :]  # w − p, (B, P, M, 3)
    sq = (diff * diff).sum(-1)
    dist = torch.sqrt(sq + 1e-12)
    dot = (diff * normals[:, :, None, :]).sum(-1)
    if cfg.distance == "release":
        return dist * torch.exp(cfg.gamma * (1.0 - dot / dist))
    return torch.exp(cfg.gamma * (1.0 - dot)) * torch.sqrt(dist)


def pair_cost_matrix(points: Tensor, normals: Tensor, basis: Tensor, cfg: FieldConfig) -> Tensor:
    """:func:`pair_cost` from matrix products, in place, in cache-sized row blocks.

    points (B, P, 3), normals (B, P, 3), basis (M, 3) → (B, P, M).
    """
    B, P, _ = points.shape
    out = torch.empty(B, P, basis.shape[0], dtype=points.dtype, device=points.device)
    basis_sq = (basis * basis).sum(-1)
    for b in range(B):
        for start in range(0, P, _ROWS):
            p = points[b, start : start + _ROWS]
            n = normals[b, start : start + _ROWS]
            # ‖w − p‖² = ‖w‖² + ‖p‖² − 2⟨w, p⟩ and ⟨w − p, n⟩ = ⟨w, n⟩ − ⟨p, n⟩.
            dist = torch.addmm((p * p).sum(-1, keepdim=True), p, basis.T, alpha=-2.0).add_(basis_sq)
            dist.clamp_min_(1e-12).sqrt_()
            dot = torch.addmm(-(p * n).sum(-1, keepdim=True), n, basis.T)
            if cfg.distance == "release":
                dot.div_(dist).neg_().add_(1.0).mul_(cfg.gamma).exp_().mul_(dist)
            else:
                dot.neg_().add_(1.0).mul_(cfg.gamma).exp_().mul_(dist.sqrt_())
            out[b, start : start + _ROWS] = dot
    return out


_ROWS = 128
"""Rows of the cost matrix computed at once (keeps the temporaries in cache)."""


def finish_distance(min_cost: Tensor, cfg: FieldConfig) -> Tensor:
    """Turn the minimum pair cost into the field value."""
    if cfg.distance == "release":
        return torch.sqrt(min_cost / cfg.release_scale)
    return min_cost


def _check(points: Tensor, normals: Tensor, basis: Tensor) -> tuple[Tensor, Tensor]:
    if points.ndim == 2:
        points, normals = points[None], normals[None]
    if points.ndim != 3 or points.shape[-1] != 3 or normals.shape != points.shape:
        raise GoagError(
            f"points and normals must both have shape (B, P, 3) or (P, 3); got {tuple(points.shape)} and "
            f"{tuple(normals.shape)}"
        )
    if basis.ndim != 2 or basis.shape[1] != 3:
        raise GoagError(f"basis points must have shape (M, 3), got {tuple(basis.shape)}")
    if points.shape[1] == 0:
        raise GoagError("the point cloud is empty")
    return points, normals


def min_pair_cost(
    points: Tensor, normals: Tensor, basis: Tensor, cfg: FieldConfig, mask: Tensor | None = None
) -> tuple[Tensor, Tensor]:
    """Minimum pair cost over the points and the index of the minimising point.

    points/normals (B, P, 3), basis (M, 3), optional mask (B, P) of points to use →
    (min (B, M), argmin (B, M) long). Chunked over P.
    """
    points, normals = _check(points, normals, basis)
    B, P, _ = points.shape
    M = basis.shape[0]
    step = max(1, cfg.chunk_elements // max(1, B * M))
    best = torch.full((B, M), float("inf"), device=points.device, dtype=points.dtype)
    arg = torch.zeros((B, M), dtype=torch.long, device=points.device)
    for start in range(0, P, step):
        cost = pair_cost_matrix(points[:, start : start + step], normals[:, start : start + step], basis, cfg)
        if mask is not None:
            cost = cost.masked_fill(~mask[:, start : start + step, None], float("inf"))
        value, index = cost.min(dim=1)
        better = value < best
        best = torch.where(better, value, best)
        arg = torch.where(better, index + start, arg)
    return best, arg


def distance_field(
    points: Tensor,
    normals: Tensor,
    basis: Tensor,
    cfg: FieldConfig = FieldConfig(),
    mask: Tensor | None = None,
) -> Tensor:
    """F_P: the aligned distance field of an oriented point cloud on the basis points.

    points (B, P, 3) or (P, 3) [m], normals the same shape (outward unit), basis (M, 3) [m] →
    (B, M). Points excluded by ``mask`` (B, P) are ignored.
    """
    best, _ = min_pair_cost(points, normals, basis, cfg, mask)
    return finish_distance(best, cfg)


def contact_from_distance(distance: Tensor, cfg: FieldConfig = FieldConfig()) -> Tensor:
    """c̃ from the aligned distance of a contact set: (B, M) → (B, M) in [0, 1]."""
    if cfg.contact == "paper":
        return 1.0 - 2.0 * (torch.sigmoid(distance) - 0.5)
    c = 2.0 * (torch.sigmoid(1.0 / distance.clamp_min(1e-9)) - 0.5)
    if cfg.normalize_contact:
        lo = c.min(dim=-1, keepdim=True).values
        hi = c.max(dim=-1, keepdim=True).values
        c = (c - lo) / (hi - lo).clamp_min(1e-9)
    return c.clamp(0.0, 1.0)


def contact_field(
    contact_points: Tensor,
    contact_normals: Tensor,
    basis: Tensor,
    cfg: FieldConfig = FieldConfig(),
    mask: Tensor | None = None,
) -> Tensor:
    """c̃: the contact field of a set of contact points on the basis points, (B, M) in [0, 1]."""
    return contact_from_distance(distance_field(contact_points, contact_normals, basis, cfg, mask), cfg)


def negate_normals(normals: Tensor) -> Tensor:
    """Object normals as encoded at inference (see the module docstring)."""
    return -normals
