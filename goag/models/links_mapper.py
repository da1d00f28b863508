"""The links mapper: a PointNet++ that labels each contact point with the gripper link to reach it.

Paper, "Links Mapper": a PointNet++ (Qi et al. 2017, segmentation variant, single-scale
grouping) is trained on the contact points of the training samples, as they will appear at
inference: the basis points whose contact value passes a threshold (:func:`select_contact_points`).
Plain torch (no compiled extensions): farthest point sampling, ball query, two set-abstraction
levels and inverse-distance-weighted 3-NN feature propagation back to every input point. Training
and evaluation run the same layers (in evaluation the batch norms use their running statistics).

Size at the defaults: 155 k parameters (16 links; 0.3 MB as float16).

Input points are in the palm frame [m]. Absolute coordinates are a feature too (divided by
``coordinate_scale``): which link a point belongs to depends on where it is relative to the palm.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple

import torch
import torch.nn.functional as F
from torch import Tensor, nn

if TYPE_CHECKING:
    from jaxtyping import Bool, Float, Int


@dataclass(frozen=True)
class LinksMapperConfig:
    """Architecture of the links mapper and the selection of its input points."""

    num_links: int | None = None
    """L, the number of output labels; None = the gripper's number of links (set by training)."""
    point_features: int = 0
    """Extra per-point input features: 0 = coordinates only, 1 = also the contact value."""
    coordinate_scale: float = 0.1
    """Absolute coordinates [m] are divided by this before entering the network."""
    sa1_points: int = 64
    """Centroids of the first set-abstraction level (farthest point sampling)."""
    sa1_radius: float = 0.02
    """Ball-query radius of the first level [m]."""
    sa1_samples: int = 16
    """Neighbours grouped per centroid at the first level."""
    sa1_mlp: tuple[int, ...] = (32, 32, 64)
    """Shared MLP widths of the first level."""
    sa2_points: int = 16
    """Centroids of the second set-abstraction level."""
    sa2_radius: float = 0.05
    """Ball-query radius of the second level [m]."""
    sa2_samples: int = 16
    """Neighbours grouped per centroid at the second level."""
    sa2_mlp: tuple[int, ...] = (64, 64, 128)
    """Shared MLP widths of the second level."""
    fp2_mlp: tuple[int, ...] = (256, 128)
    """Feature propagation level 2 -> level 1."""
    fp1_mlp: tuple[int, ...] = (128, 128)
    """Feature propagation level 1 -> input points."""
    dropout: float = 0.3
    """Dropout before the per-point classifier."""
    contact_threshold: float = 0.75
    """Training inputs: basis points whose contact value c~ is above this."""
    num_points: int = 256
    """P, points per training input (subsampled or padded)."""


class ContactSelection(NamedTuple):
    """Selected contact points: the links mapper's input in training (`select_contact_points`) and
    the planner's stage 2 (`GraspPlanner.select_contacts`)."""

    points: Tensor
    """(B, P, 3) selected basis points, palm frame [m]."""
    index: Tensor
    """(B, P) int64 index of each point in the basis (-1 for points that are no basis points)."""
    valid: Tensor
    """(B, P) bool, False on padding (repeats of valid points, or anything when none passed)."""
    values: Tensor
    """(B, P) contact value of each selected point."""
    labels: Tensor
    """(B, P) int64 link labels, -1 where invalid or unknown (at inference: the links mapper's
    labels are apart, `Proposal.links`)."""


class LinksMapperLoss(NamedTuple):
    total: Tensor
    """Scalar cross entropy over valid, labelled points."""
    accuracy: Tensor
    """Scalar share of valid, labelled points whose argmax is the label."""


def select_contact_points(
    basis: Float[Tensor, "M 3"],
    contact: Float[Tensor, "B M"],
    labels: Int[Tensor, "B M"] | None = None,
    threshold: float = 0.75,
    num_points: int = 256,
    generator: torch.Generator | None = None,
) -> ContactSelection:
    """Keep the basis points whose contact value exceeds ``threshold``, P = ``num_points`` per row.

    More than P: a uniform random subset. Fewer: the kept points are repeated to fill P and the
    repeats are marked invalid, so each real point counts once in a loss. None: every slot is
    invalid. ``labels`` None (inference) gives labels -1. ``generator`` may live on any device.
    """
    if basis.ndim != 2 or basis.shape[1] != 3:
        raise ValueError(f"basis must have shape (M, 3), got {tuple(basis.shape)}")
    if contact.ndim != 2 or contact.shape[1] != basis.shape[0]:
        raise ValueError(f"contact must have shape (B, {basis.shape[0]}), got {tuple(contact.shape)}")
    b, m = contact.shape
    device = contact.device
    keep = contact > threshold
    gen_device = generator.device if generator is not None else device
    # Kept points get keys in [1, 2), the others in [0, 1): top-k picks kept points in random order.
    keys = torch.rand(b, m, generator=generator, device=gen_device).to(device) + keep.float()
    k = min(num_points, m)
    order = keys.topk(k, dim=-1).indices  # (B, k)
    count = keep.sum(-1, keepdim=True)  # (B, 1)
    slot = torch.arange(num_points, device=device)[None, :]
    source = torch.where(count > 0, slot % count.clamp_min(1), slot % k)
    index = order.gather(1, source)
    valid = (slot < count).expand(b, num_points)
    if labels is None:
        out_labels = torch.full((b, num_points), -1, dtype=torch.long, device=device)
    else:
        if labels.shape != contact.shape:
            raise ValueError(f"labels must have shape {tuple(contact.shape)}, got {tuple(labels.shape)}")
        out_labels = torch.where(valid, labels.gather(1, index), torch.full_like(index, -1))
    return ContactSelection(basis[index], index, valid, contact.gather(1, index), out_labels)


def farthest_point_sampling(
    points: Float[Tensor, "B P 3"], num_samples: int, start: Int[Tensor, " B"] | None = None
) -> Int[Tensor, "B S"]:
    """Indices of ``num_samples`` well-spread points per row, greedy: each next point is the one
    farthest from those already chosen (ties go to the first), starting at ``start`` (default
    point 0). A row with fewer distinct points than ``num_samples`` returns to its first point."""
    b, p, _ = points.shape
    index = torch.zeros(b, num_samples, dtype=torch.long, device=points.device)
    nearest = torch.full((b, p), float("inf"), device=points.device, dtype=points.dtype)
    current = (
        torch.zeros(b, dtype=torch.long, device=points.device)
        if start is None
        else start.to(device=points.device, dtype=torch.long)
    )
    rows = torch.arange(b, device=points.device)
    planar = points.detach().permute(2, 0, 1).contiguous()  # (3, B, P): the distance sums over a leading axis
    for i in range(num_samples):
        index[:, i] = current
        d = (planar - planar[:, rows, current][..., None]).square().sum(0)
        nearest = torch.minimum(nearest, d)
        current = nearest.argmax(-1)
    return index


def ball_query(
    points: Float[Tensor, "B P 3"], centroids: Float[Tensor, "B S 3"], radius: float, num_samples: int
) -> Int[Tensor, "B S K"]:
    """Up to K nearest points within ``radius`` of each centroid (K = ``num_samples``).

    Slots beyond the points inside the ball repeat the nearest point, which is also the
    fallback when the ball is empty.
    """
    d = torch.cdist(centroids, points).square()  # (B, S, P)
    k = min(num_samples, points.shape[1])
    dist, index = d.topk(k, dim=-1, largest=False)
    index = torch.where(dist <= radius * radius, index, index[..., :1])
    if k < num_samples:
        index = torch.cat([index, index[..., :1].expand(*index.shape[:2], num_samples - k)], dim=-1)
    return index


def _gather(x: Tensor, index: Tensor) -> Tensor:
    """x (B, P, C), index (B, *S) -> (B, *S, C): whole rows, one index per row (much faster on the
    CPU than `torch.gather`'s index per element)."""
    b, p, c = x.shape
    offset = torch.arange(b, device=index.device).mul_(p).view(b, *([1] * (index.ndim - 1)))
    return x.reshape(b * p, c).index_select(0, (index + offset).reshape(-1)).view(*index.shape, c)


class SharedMLP(nn.Module):
    """Per-point Linear-BatchNorm-ReLU layers on channel-last tensors (..., C)."""

    def __init__(self, in_features: int, widths: tuple[int, ...]) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        for w in widths:
            layers += [nn.Linear(in_features, w, bias=False), nn.BatchNorm1d(w), nn.ReLU()]
            in_features = w
        self.layers = nn.ModuleList(layers)
        self.out_features = in_features

    def forward(self, x: Tensor) -> Tensor:
        shape = x.shape[:-1]
        x = x.reshape(-1, x.shape[-1])
        for layer in self.layers:
            x = layer(x)
        return x.view(*shape, -1)


class SetAbstraction(nn.Module):
    """Sample centroids, group neighbours, PointNet (shared MLP + max pool) per group."""

    def __init__(self, num_points: int, radius: float, num_samples: int, in_features: int, mlp) -> None:
        super().__init__()
        self.num_points, self.radius, self.num_samples = num_points, radius, num_samples
        self.mlp = SharedMLP(in_features + 3, tuple(mlp))

    def forward(self, xyz: Tensor, features: Tensor) -> tuple[Tensor, Tensor]:
        """Centroids (B, S, 3) and their features (B, S, C) of points (B, P, 3) with features
        (B, P, F)."""
        index = farthest_point_sampling(xyz, min(self.num_points, xyz.shape[1]))
        centroids = _gather(xyz, index)
        group = ball_query(xyz, centroids, self.radius, self.num_samples)
        local = (_gather(xyz, group) - centroids[:, :, None, :]) / self.radius
        grouped = torch.cat([local, _gather(features, group)], dim=-1)  # (B, S, K, 3 + C)
        return centroids, self.mlp(grouped).amax(dim=2)


class FeaturePropagation(nn.Module):
    """Inverse-distance-weighted 3-NN interpolation to denser points, skip link, shared MLP."""

    def __init__(self, in_features: int, mlp) -> None:
        super().__init__()
        self.mlp = SharedMLP(in_features, tuple(mlp))

    def forward(self, xyz_dense: Tensor, xyz_sparse: Tensor, dense: Tensor, sparse: Tensor) -> Tensor:
        """Features (B, P, C) of the dense points (B, P, 3) with skip features ``dense``, from
        the sparse points (B, S, 3) and their features ``sparse``."""
        k = min(3, xyz_sparse.shape[1])
        d, index = torch.cdist(xyz_dense, xyz_sparse).square().topk(k, dim=-1, largest=False)
        w = 1.0 / (d + 1e-8)
        w = w / w.sum(-1, keepdim=True)
        interpolated = (_gather(sparse, index) * w[..., None]).sum(2)
        return self.mlp(torch.cat([interpolated, dense], dim=-1))


class LinksMapper(nn.Module):
    """PointNet++ segmentation network: points (B, P, 3) -> per-point link logits (B, P, L)."""

    def __init__(self, config: LinksMapperConfig) -> None:
        super().__init__()
        num_links = config.num_links
        if num_links is None or num_links < 1:
            raise ValueError("LinksMapperConfig.num_links must be set (the gripper's number of links)")
        self.config = config
        c = config
        in_features = 3 + c.point_features
        self.sa1 = SetAbstraction(c.sa1_points, c.sa1_radius, c.sa1_samples, in_features, c.sa1_mlp)
        self.sa2 = SetAbstraction(
            c.sa2_points, c.sa2_radius, c.sa2_samples, self.sa1.mlp.out_features, c.sa2_mlp
        )
        self.fp2 = FeaturePropagation(self.sa2.mlp.out_features + self.sa1.mlp.out_features, c.fp2_mlp)
        self.fp1 = FeaturePropagation(self.fp2.mlp.out_features + in_features, c.fp1_mlp)
        width = self.fp1.mlp.out_features
        self.head = nn.Sequential(
            nn.Linear(width, width, bias=False),
            nn.BatchNorm1d(width),
            nn.ReLU(),
            nn.Dropout(c.dropout),
            nn.Linear(width, num_links),
        )

    def forward(
        self, points: Float[Tensor, "B P 3"], features: Float[Tensor, "B P F"] | None = None
    ) -> Float[Tensor, "B P L"]:
        """Link logits for every input point. ``features``: (B, P, point_features) or None."""
        if points.ndim != 3 or points.shape[-1] != 3:
            raise ValueError(f"points must have shape (B, P, 3), got {tuple(points.shape)}")
        nf = self.config.point_features
        if nf > 0 and (features is None or features.shape != (*points.shape[:2], nf)):
            got = None if features is None else tuple(features.shape)
            raise ValueError(f"features must have shape {(*points.shape[:2], nf)}, got {got}")
        x0 = points / self.config.coordinate_scale
        if nf > 0:
            assert features is not None
            x0 = torch.cat([x0, features], dim=-1)
        b, p, _ = points.shape
        xyz1, x1 = self.sa1(points, x0)
        xyz2, x2 = self.sa2(xyz1, x1)
        x1 = self.fp2(xyz1, xyz2, x1, x2)
        return self.head(self.fp1(points, xyz1, x0, x1).reshape(b * p, -1)).view(b, p, -1)


def links_mapper_loss(
    logits: Float[Tensor, "B P L"], labels: Int[Tensor, "B P"], valid: Bool[Tensor, "B P"] | None = None
) -> LinksMapperLoss:
    """Cross entropy and accuracy over points that are valid and labelled (label >= 0).

    No such point in the batch gives a zero loss (with a gradient path) and NaN accuracy.
    """
    mask = labels >= 0
    if valid is not None:
        mask = mask & valid
    flat_logits, flat_labels = logits[mask], labels[mask]
    if flat_labels.numel() == 0:
        return LinksMapperLoss(logits.sum() * 0.0, torch.tensor(float("nan"), device=logits.device))
    loss = F.cross_entropy(flat_logits, flat_labels)
    accuracy = (flat_logits.argmax(-1) == flat_labels).float().mean()
    return LinksMapperLoss(loss, accuracy)
