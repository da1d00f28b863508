"""The links mapper: a PointNet++ that labels each contact point with the gripper link to reach it.

Paper, "Links Mapper": a PointNet++ (Qi et al. 2017, segmentation variant, single-scale
grouping) is trained on the contact points of the training samples, as they will appear at
inference: the basis points whose contact value passes a threshold (:func:`select_contact_points`).
Plain torch (no compiled extensions): farthest point sampling, ball query, two set-abstraction
levels and inverse-distance-weighted 3-NN feature propagation back to every input point.

Size at the defaults: 155 k parameters (16 links; 0.3 MB as float16), about 10 ms of CPU time
per sample for a training step at P = 256.

Input points are in the palm frame [m]. Absolute coordinates are a feature too (divided by
``coordinate_scale``): which link a point belongs to depends on where it is relative to the palm.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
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
    points: Tensor
    """(B, P, 3) selected basis points, palm frame [m]."""
    labels: Tensor
    """(B, P) int64 link labels, -1 where invalid or unknown."""
    valid: Tensor
    """(B, P) bool, False on padding (repeats of valid points, or anything when none passed)."""
    index: Tensor
    """(B, P) int64 index of each point in the basis."""
    values: Tensor
    """(B, P) contact value of each selected point."""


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
    return ContactSelection(basis[index], out_labels, valid, index, contact.gather(1, index))


def padding_originals(valid: Bool[Tensor, "B P"]) -> Int[Tensor, "B P"]:
    """The ``copy_of`` map (`LinksMapper.forward`) of rows padded as `select_contact_points` pads
    them: slot s repeats slot s mod count, count = the row's valid slots (a row with none holds
    distinct points)."""
    slots = torch.arange(valid.shape[1], device=valid.device)
    count = valid.sum(1, keepdim=True)
    return torch.where(valid | (count == 0), slots, slots % count.clamp(min=1))


def farthest_point_sampling(points: Float[Tensor, "B P 3"], num_samples: int) -> Int[Tensor, "B S"]:
    """Indices of ``num_samples`` well-spread points per row, greedy, starting at point 0 (ties go
    to the first point). On the CPU the loop runs in numpy (its per-step overhead is a few times
    smaller than torch's), with the same arithmetic and so the same indices as elsewhere."""
    if points.device.type == "cpu":
        return _farthest_point_sampling_numpy(points.detach(), num_samples)
    return _farthest_point_sampling_torch(points, num_samples)


def _farthest_point_sampling_torch(points: Tensor, num_samples: int) -> Tensor:
    b, p, _ = points.shape
    index = torch.zeros(b, num_samples, dtype=torch.long, device=points.device)
    nearest = torch.full((b, p), float("inf"), device=points.device, dtype=points.dtype)
    current = torch.zeros(b, dtype=torch.long, device=points.device)
    rows = torch.arange(b, device=points.device)
    planar = points.permute(2, 0, 1).contiguous()  # (3, B, P): the distance sums over a leading axis
    for i in range(num_samples):
        index[:, i] = current
        d = (planar - planar[:, rows, current][..., None]).square().sum(0)
        nearest = torch.minimum(nearest, d)
        current = nearest.argmax(-1)
    return index


def _farthest_point_sampling_numpy(points: Tensor, num_samples: int) -> Tensor:
    b, p, _ = points.shape
    planar = points.permute(2, 0, 1).contiguous().numpy()
    index = np.zeros((b, num_samples), dtype=np.int64)
    nearest = np.full((b, p), np.inf, dtype=planar.dtype)
    current = np.zeros(b, dtype=np.int64)
    rows = np.arange(b)
    d = np.empty((b, p), dtype=planar.dtype)
    for i in range(num_samples):
        index[:, i] = current
        diff = planar - planar[:, rows, current][..., None]
        np.square(diff, out=diff)
        np.add(diff[0], diff[1], out=d)
        d += diff[2]
        np.minimum(nearest, d, out=nearest)
        current = nearest.argmax(-1)
    return torch.from_numpy(index)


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
        if self.training:
            for layer in self.layers:
                x = layer(x)
        else:
            # In evaluation the batch norm is affine: folded into the linear layer, one product.
            for weight, bias in self.folded():
                x = torch.relu_(F.linear(x, weight, bias))
        return x.view(*shape, -1)

    def folded(self) -> list[tuple[Tensor, Tensor]]:
        """Evaluation-mode layers as (weight, bias), each batch norm folded into its linear layer."""
        pairs = []
        for i in range(0, len(self.layers), 3):
            linear, norm = self.layers[i], self.layers[i + 1]
            assert isinstance(linear, nn.Linear) and isinstance(norm, nn.BatchNorm1d)
            pairs.append(_fold_batch_norm(linear, norm))
        return pairs

    def after_first(self, pre: Tensor, folded: list[tuple[Tensor, Tensor]]) -> Tensor:
        """Evaluation mode, from the first layer's pre-activation (..., widths[0]) on, with the
        layers as `folded` gives them; ``pre`` is overwritten."""
        shape = pre.shape[:-1]
        x = torch.relu_(pre.reshape(-1, pre.shape[-1]))
        for weight, bias in folded[1:]:
            x = torch.relu_(F.linear(x, weight, bias))
        return x.view(*shape, -1)


def _fold_batch_norm(linear: nn.Linear, norm: nn.BatchNorm1d) -> tuple[Tensor, Tensor]:
    """Weight and bias of ``norm(linear(x))`` in evaluation mode as one linear map."""
    assert norm.running_mean is not None and norm.running_var is not None
    scale = torch.rsqrt(norm.running_var + norm.eps)
    if norm.weight is not None:
        scale = scale * norm.weight
    bias = -norm.running_mean * scale
    if norm.bias is not None:
        bias = bias + norm.bias
    if linear.bias is not None:
        bias = bias + linear.bias * scale
    return linear.weight * scale[:, None], bias


class SetAbstraction(nn.Module):
    """Sample centroids, group neighbours, PointNet (shared MLP + max pool) per group."""

    def __init__(self, num_points: int, radius: float, num_samples: int, in_features: int, mlp) -> None:
        super().__init__()
        self.num_points, self.radius, self.num_samples = num_points, radius, num_samples
        self.mlp = SharedMLP(in_features + 3, tuple(mlp))

    def forward(
        self, xyz: Tensor, features: Tensor, copy_of: Tensor | None = None
    ) -> tuple[Tensor, Tensor, Tensor | None]:
        """Centroids (B, S, 3) and their features (B, S, C) of points (B, P, 3) with features
        (B, P, F); in evaluation with ``copy_of`` (B, P) (see `LinksMapper.forward`) also the
        centroids' own copy map (B, S), else None."""
        index = farthest_point_sampling(xyz, min(self.num_points, xyz.shape[1]))
        centroids = _gather(xyz, index)
        group = ball_query(xyz, centroids, self.radius, self.num_samples)
        if self.training:
            local = (_gather(xyz, group) - centroids[:, :, None, :]) / self.radius
            grouped = torch.cat([local, _gather(features, group)], dim=-1)  # (B, S, K, 3 + C)
            return centroids, self.mlp(grouped).amax(dim=2), None
        # The first layer is linear in [(x - c) / r, f]: applied to each point once, before
        # grouping repeats it, and the centroid's share is taken off per group. Same result.
        folded = self.mlp.folded()
        weight, bias = folded[0]
        position, feature = weight[:, :3] / self.radius, weight[:, 3:]
        per_point = F.linear(xyz, position) + F.linear(features, feature)
        per_centroid = F.linear(centroids, position, -bias)
        if copy_of is None:
            pre = _gather(per_point, group) - per_centroid[:, :, None, :]
            return centroids, self.mlp.after_first(pre, folded).amax(dim=2), None
        return centroids, *self._pooled_once(per_point, per_centroid, index, group, copy_of, folded)

    def _pooled_once(
        self,
        per_point: Tensor,
        per_centroid: Tensor,
        index: Tensor,
        group: Tensor,
        copy_of: Tensor,
        folded: list[tuple[Tensor, Tensor]],
    ) -> tuple[Tensor, Tensor]:
        """The pooled features (B, S, C) with the MLP run once per distinct (centroid, point) pair,
        and the centroids' copy map (B, S); ``index`` (B, S) names the centroids' points.

        A group names copies of one point (padding repeats points, and a ball with few points is
        filled with the nearest), and a centroid can repeat another (farthest point sampling of a
        row with fewer distinct points than centroids returns to its first point). Copies have the
        same first-layer values, so the MLP gives them the same outputs and the max over a group
        is the max over its distinct points; a repeated centroid has its original's group and so
        its features.
        """
        B, P, _ = per_point.shape
        S = group.shape[1]
        slots = torch.arange(S, device=group.device)
        original = copy_of.gather(1, group.reshape(B, -1)).view_as(group)  # (B, S, K)
        # A centroid repeats the first centroid that is a copy of the same point.
        centroid_point = copy_of.gather(1, index)
        first = torch.full((B, P), S, dtype=torch.long, device=group.device)
        first.scatter_reduce_(1, centroid_point, slots.expand(B, S), reduce="amin")
        centroid_copy = first.gather(1, centroid_point)
        ordered = original.sort(dim=-1).values
        keep = torch.ones_like(ordered, dtype=torch.bool)
        keep[..., 1:] = ordered[..., 1:] != ordered[..., :-1]
        keep &= (centroid_copy == slots)[..., None]
        b, s, k = keep.nonzero(as_tuple=True)
        row = b * S + s
        pre = per_point.reshape(B * P, -1).index_select(0, b * P + ordered[b, s, k])
        pre -= per_centroid.reshape(B * S, -1).index_select(0, row)
        out = self.mlp.after_first(pre, folded)
        pooled = out.new_zeros(B * S, out.shape[-1])
        pooled.scatter_reduce_(0, row[:, None].expand_as(out), out, reduce="amax", include_self=False)
        pooled = pooled.view(B, S, -1)
        return pooled.gather(1, centroid_copy[..., None].expand_as(pooled)), centroid_copy


class FeaturePropagation(nn.Module):
    """Inverse-distance-weighted 3-NN interpolation to denser points, skip link, shared MLP."""

    def __init__(self, in_features: int, mlp) -> None:
        super().__init__()
        self.mlp = SharedMLP(in_features, tuple(mlp))

    def forward(
        self, xyz_dense: Tensor, xyz_sparse: Tensor, dense: Tensor, sparse: Tensor, rows: Tensor | None = None
    ) -> Tensor:
        """Features (B, P, C) of the dense points; in evaluation with ``rows`` (flat indices into
        B × P), only those points' features, (len(rows), C)."""
        k = min(3, xyz_sparse.shape[1])
        d, index = torch.cdist(xyz_dense, xyz_sparse).square().topk(k, dim=-1, largest=False)
        w = 1.0 / (d + 1e-8)
        w = w / w.sum(-1, keepdim=True)
        if not self.training:
            # The first layer is linear in the interpolated features: it is applied to the fewer
            # sparse points and the results are interpolated instead. Same result.
            folded = self.mlp.folded()
            weight, bias = folded[0]
            b, p, s = index.shape[0], index.shape[1], sparse.shape[1]
            width = sparse.shape[-1]
            projected = F.linear(sparse, weight[:, :width]).reshape(b * s, -1)
            flat = index + (torch.arange(b, device=index.device) * s)[:, None, None]
            w, flat, dense = w.reshape(b * p, k), flat.reshape(b * p, k), dense.reshape(b * p, -1)
            if rows is not None:
                w, flat, dense = w[rows], flat[rows], dense[rows]
            # Σ_j w_j projected[n_j], neighbour by neighbour (the same sums, in the same order, as
            # reducing a gathered (rows, k, C) tensor, without building it).
            pre = projected.index_select(0, flat[:, 0]).mul_(w[:, :1])
            for j in range(1, k):
                pre += projected.index_select(0, flat[:, j]).mul_(w[:, j : j + 1])
            pre += F.linear(dense, weight[:, width:], bias)
            x = self.mlp.after_first(pre, folded)
            return x if rows is not None else x.view(b, p, -1)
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
        self,
        points: Float[Tensor, "B P 3"],
        features: Float[Tensor, "B P F"] | None = None,
        copy_of: Int[Tensor, "B P"] | None = None,
    ) -> Float[Tensor, "B P L"]:
        """Link logits for every input point. ``features``: (B, P, point_features) or None.

        ``copy_of`` (evaluation only): for each point, the index of a point of its row with the
        same coordinates and features that is its own original (itself if none), as
        `select_contact_points` pads rows. The network's values are the same at both, so each
        layer runs once per distinct point (and per distinct group member and centroid in the first
        set abstraction); the logits are bit for bit those computed without it.
        """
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
        if self.training:
            xyz1, x1, _ = self.sa1(points, x0)
            xyz2, x2, _ = self.sa2(xyz1, x1)
            x1 = self.fp2(xyz1, xyz2, x1, x2)
            return self.head(self.fp1(points, xyz1, x0, x1).reshape(b * p, -1)).view(b, p, -1)
        if copy_of is not None:
            if copy_of.shape != (b, p):
                raise ValueError(f"copy_of must have shape {(b, p)}, got {tuple(copy_of.shape)}")
            if not torch.equal(copy_of.gather(1, copy_of), copy_of):
                raise ValueError("copy_of must name originals: copy_of[copy_of[i]] == copy_of[i]")
        xyz1, x1, copy1 = self.sa1(points, x0, copy_of)
        # The second level's groups repeat too little to gain from the same (measured).
        xyz2, x2, _ = self.sa2(xyz1, x1)
        if copy1 is None:
            x1 = self.fp2(xyz1, xyz2, x1, x2)
        else:
            rows1 = _originals(copy1)
            x1 = _spread(self.fp2(xyz1, xyz2, x1, x2, rows1), rows1, copy1)
        rows = None if copy_of is None else _originals(copy_of)
        x0 = self.fp1(points, xyz1, x0, x1, rows)
        hidden, norm, _, _, out = self.head
        assert (
            isinstance(hidden, nn.Linear) and isinstance(norm, nn.BatchNorm1d) and isinstance(out, nn.Linear)
        )
        logits = out(torch.relu_(F.linear(x0.reshape(-1, x0.shape[-1]), *_fold_batch_norm(hidden, norm))))
        if rows is None:
            return logits.view(b, p, -1)
        assert copy_of is not None
        return _spread(logits, rows, copy_of)


def _originals(copy_of: Tensor) -> Tensor:
    """Flat indices into B × P of the points that are their own originals in ``copy_of`` (B, P)."""
    slots = torch.arange(copy_of.shape[1], device=copy_of.device)
    return (copy_of == slots).reshape(-1).nonzero().squeeze(1)


def _spread(values: Tensor, rows: Tensor, copy_of: Tensor) -> Tensor:
    """(B, P, C) from the values (len(rows), C) of the originals at flat ``rows``: each original's
    at its slot, then every copy takes its original's."""
    b, p = copy_of.shape
    distinct = values.new_zeros(b * p, values.shape[-1]).index_copy_(0, rows, values).view(b, p, -1)
    return distinct.gather(1, copy_of[..., None].expand(-1, -1, values.shape[-1]))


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
