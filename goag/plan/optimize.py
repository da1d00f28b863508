"""Joint optimisation (paper, "Grasp Generation", Eq. energy_opti): put the assigned links on the
predicted contacts without hand–object or self penetration.

    Q* = argmin_Q  λ_d E_dist + λ_p E_pen + λ_s E_spen + λ_j E_j

Each term is computed by one function returning one value per grasp (B,) and, when asked, its
gradient with respect to the link poses [R | t] (B, L, 3, 4): `_LinkFrameTargets.value_and_gradient`
(E_dist), `_PosedTemplate.penetration_and_gradient` (E_pen), `_self_penetration` (E_spen); E_j is
`joint_limit_energy` with `_joint_limit_gradient`. `optimize_grasps` weights and sums them over all
B grasps and runs one optimiser (torch.optim.Adam) over all of them at once. The grasps share no
term, so the gradient of the sum with respect to grasp b's parameters is the gradient of grasp b's
own energy; Adam updates every parameter element-wise from its own gradient alone, so the batched
run equals B separate runs up to floating-point error.

Frames and units: targets, hand points and link poses are in the **palm frame** [m];
``T_object_palm`` (B, 4, 4) is the palm pose in the object frame (fixed); the object's signed
distance Φ is evaluated in the object frame [m], positive outside. Joint values [rad or m].

Speed. Per step the optimiser needs one forward kinematics (pytorch-kinematics) and the energies;
on the CPU they cost more than the kinematics unless computed with care. Four exact rewritings
(same values, same gradients) and one approximation keep them cheap:

- E_dist is computed in the **link frames**: each target is moved into the frame of its assigned
  link (a rigid map, so distances are unchanged) and matched against that link's fixed handprint
  template, so the handprint is never posed. The nearest point is found without autograd (the
  gradient of a min is the gradient at the argmin) by an incremental search that only searches a
  target again when it may have changed (`_LinkFrameTargets`).
- E_pen tests every hand point against a conservative bound read from the SDF grid (one lookup,
  `_InsideCandidates`) and evaluates Φ and its gradient only where the point may be inside: the
  others contribute neither value nor gradient.
- Hand points are posed by one matrix product over all links (`goag.hand.gripper.PosedPoints`).
- E_dist, E_pen and E_spen are computed without autograd, and their gradients with respect to the
  link poses are written out; weighted and summed, they go to the joints in one backward pass of
  the forward kinematics (pytorch-kinematics' analytical Jacobian, `Gripper.link_poses`), and E_j's
  gradient is added (`_Problem.energies_and_gradient`). On a grid, Φ's gradient is the trilinear
  interpolant's, also written out (`SdfGrid.value_and_gradient`).
- Approximation: E_pen uses an evenly spread subset of the hand points
  (`OptimizeConfig.penetration_samples`), rescaled to estimate the sum over all of them.

The naive energies (posed points, brute-force nearest points, autograd) live in
tests/test_optimize.py as the reference these are checked against.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
import torch
from jaxtyping import Bool, Float, Int
from torch import Tensor

from ..errors import GoagError
from ..hand.gripper import Gripper, Handprint, PosedPoints
from .objects import GraspObject

__all__ = [
    "Energies",
    "OptimizationResult",
    "OptimizeConfig",
    "joint_limit_energy",
    "link_box_centres",
    "optimize_grasps",
]

_SEARCH_CHUNK = 1 << 20
"""Largest number of target–point pairs held at once by a nearest-point search."""
_FAR = 1e3
"""Coordinate of padding points [m], beyond any real distance."""


class Energies(NamedTuple):
    """The energy of each grasp and its four terms, each (B,); the terms are unweighted."""

    total: Tensor
    """λ_d E_dist + λ_p E_pen + λ_s E_spen + λ_j E_j + λ_x E_cross."""
    dist: Tensor
    """E_dist, contact distance [m²]."""
    pen: Tensor
    """E_pen, hand–object penetration [m]."""
    spen: Tensor
    """E_spen, self-penetration [m²]."""
    joints: Tensor
    """E_j, joint-limit violation [rad or m]."""
    cross: Tensor
    """E_cross, links of the hand inside one another (crossed fingers) [m]."""


# Energies ---------------------------------------------------------------------------------------


def joint_limit_energy(
    q: Float[Tensor, "B D"], lower: Float[Tensor, " D"], upper: Float[Tensor, " D"]
) -> Float[Tensor, " B"]:
    """Joint-limit violation E_j [rad or m] per grasp:

    E_j = ‖max(0, Q − Q_max)‖ + ‖max(0, Q_min − Q)‖   (Euclidean norms over the D joints)
    """
    above = torch.linalg.vector_norm(torch.relu(q - upper), dim=-1)
    below = torch.linalg.vector_norm(torch.relu(lower - q), dim=-1)
    return above + below


def _joint_limit_gradient(q: Tensor, lower: Tensor, upper: Tensor) -> Tensor:
    """∂E_j/∂q (B, D): each violation's unit vector, a/‖a‖ above the limits and −b/‖b‖ below
    (zero where there is none, as autograd's subgradient of the norm at 0)."""
    above, below = torch.relu(q - upper), torch.relu(lower - q)
    unit = lambda a: a / torch.linalg.vector_norm(a, dim=-1, keepdim=True).clamp(min=1e-30)  # noqa: E731
    return unit(above) - unit(below)


def link_box_centres(gripper: Gripper) -> Float[Tensor, "L 3"]:
    """Centre of each link's axis-aligned bounding box, in its link frame [m] (k_i of E_spen)."""
    centres = np.stack([gripper.link_meshes[name].bounds.mean(axis=0) for name in gripper.link_names])
    return torch.tensor(centres, dtype=torch.float32, device=gripper.device)


# Configuration and result -----------------------------------------------------------------------


@dataclass(frozen=True)
class OptimizeConfig:
    """Settings of `optimize_grasps`; the defaults are those of the paper and its public release.

    The start is the open hand (`Gripper.open_q`, as in the release) unless ``optimize_grasps`` is
    given ``q_init``.
    """

    lr: float = 0.02
    """Learning rate of the joint values [rad or m per step, for Adam]."""
    iterations: int = 150
    """Optimiser steps."""
    weight_dist: float = 1.0
    """λ_d, weight of the contact distance E_dist."""
    weight_pen: float = 50.0
    """λ_p, weight of the hand–object penetration E_pen. Its hand points are area samples over the
    whole link surfaces (`Gripper.surface`), not the handprint H(Q) the paper writes: the backs and
    sides of the fingers (and the palm's edges) can sink into the object too, and the handprint,
    which only covers the grasping side, cannot see that."""
    weight_spen: float = 0.1
    """λ_s, weight of the self-penetration E_spen."""
    weight_joints: float = 1.0
    """λ_j, weight of the joint-limit violation E_j."""
    weight_cross: float = 50.0
    """λ_x, weight of E_cross, the depth of links inside one another on the hand's collision
    geometry (`_crossing`). Not in the paper, whose E_spen only keeps link centres apart and lets
    adjacent fingers overlap; the weight is E_pen's, the other penetration of a hand solid."""
    penetration_margin: float = 0.0
    """Clearance δ [m] kept from the object: E_pen sums max(0, δ − Φ) instead of max(0, −Φ). 0 is
    the paper's energy, whose optimum puts the fingers exactly on the surface; a small δ keeps them
    off it by about that much, so that the simulator's geometry (the object's convex parts) does
    not start overlapping the hand. The reported ``max_penetration`` is always the true depth."""
    penetration_samples: int | None = 1024
    """Evenly spread subset of the hand points of E_pen used during the optimisation (rescaled by
    N / n to estimate the sum over all N); ``None`` uses all. The final ``max_penetration`` always
    checks all the surface samples."""
    self_penetration_margin: float | None = None
    """ε of E_spen [m]; ``None`` takes the gripper's ``self_penetration_margin`` (the release's
    per-hand values; the paper states 0.025 m)."""
    clamp_to_limits: bool = True
    """Project the joint values into their limits after every step (and the start before the first),
    so the result never leaves them; E_j is then always 0 and matters only with ``False``."""
    keep_best: bool = True
    """Return each grasp's lowest-total-energy iterate (``True``) rather than the last one. Adam at
    this learning rate does not settle on a minimum: the last iterate can sit on the wrong side of a
    penetration jump, and the best one costs nothing to keep."""
    record_history: bool = False
    """Keep the energies of every iterate in ``OptimizationResult.history``."""

    def __post_init__(self) -> None:
        problems = []
        if not self.lr > 0:
            problems.append(f"lr must be > 0, got {self.lr}")
        if self.iterations < 0:
            problems.append(f"iterations must be >= 0, got {self.iterations}")
        weights = (self.weight_dist, self.weight_pen, self.weight_spen, self.weight_joints)
        if any(not w >= 0 for w in weights):
            problems.append(f"weights must be >= 0, got {weights}")
        if self.penetration_samples is not None and self.penetration_samples < 1:
            problems.append(f"penetration_samples must be >= 1 or None, got {self.penetration_samples}")
        if not self.penetration_margin >= 0:
            problems.append(f"penetration_margin must be >= 0 [m], got {self.penetration_margin}")
        if self.self_penetration_margin is not None and not self.self_penetration_margin >= 0:
            problems.append(f"self_penetration_margin must be >= 0, got {self.self_penetration_margin}")
        if problems:
            raise GoagError("OptimizeConfig: " + "; ".join(problems))


@dataclass(frozen=True)
class OptimizationResult:
    """Optimised grasps; every tensor is detached, on the gripper's device."""

    q: Float[Tensor, "B D"]
    """Joint values, within the limits when ``clamp_to_limits``."""
    T_object_palm: Float[Tensor, "B 4 4"]
    """Palm poses in the object frame (the input ones: the optimiser keeps them fixed)."""
    energies: Energies
    """Energies of the returned iterate, as optimised (E_pen on the ``penetration_samples``)."""
    max_penetration: Float[Tensor, " B"]
    """Deepest penetration of the hand into the object at Q*, max_h max(0, −Φ(h)) [m], over the
    surface samples: the optimiser's own diagnostic, one way only. A planned grasp's
    ``max_penetration`` (`Grasps`, `Realisation`, `ClosedHand`) is measured both ways, after closing,
    by `goag.plan.closing.link_distances`."""
    contact_distance: Float[Tensor, " B"]
    """Mean distance from each valid target to the nearest handprint point of its link [m]; NaN
    where a grasp has no such target."""
    best_step: Int[Tensor, " B"]
    """Iterate returned per grasp: 0 is the start, ``iterations`` the last."""
    history: list[Energies] = field(default_factory=list)
    """Energies of iterates 0 … ``iterations`` when ``record_history``, else empty."""


# The optimiser ----------------------------------------------------------------------------------


def optimize_grasps(
    gripper: Gripper,
    obj: GraspObject,
    T_object_palm: Float[Tensor, "B 4 4"] | np.ndarray,
    targets: Float[Tensor, "B K 3"] | np.ndarray,
    target_links: Int[Tensor, "B K"] | np.ndarray,
    target_valid: Bool[Tensor, "B K"] | np.ndarray,
    cfg: OptimizeConfig = OptimizeConfig(),
    q_init: Float[Tensor, "B D"] | np.ndarray | None = None,
    callback: Callable[[int, Tensor, Energies], None] | None = None,
) -> OptimizationResult:
    """Optimise the joint values of B grasps at once (vectorised over B).

    Args:
        gripper: the hand.
        obj: the object, in its own frame (a point cloud is best given a grid first,
            `GraspObject.with_sdf_grid`, since its exact SDF is a nearest-neighbour search).
        T_object_palm: (B, 4, 4) palm poses in the object frame, or one (4, 4) for all.
        targets: (B, K, 3) contact targets in the palm frame [m].
        target_links: (B, K) link label of each target (index into ``gripper.link_names``).
        target_valid: (B, K) which targets count (padding is False).
        cfg: the optimiser settings.
        q_init: start (B, D) or (D,); default the open hand ``gripper.open_q``.
        callback: called as ``callback(step, q, energies)`` for every iterate, step = 0 (the start)
            … ``cfg.iterations``, with detached copies of q (B, D) and its energies.

    Returns:
        The best (or last, ``cfg.keep_best``) iterate per grasp with its energies and diagnostics.
    """
    problem = _Problem(gripper, obj, T_object_palm, targets, target_links, target_valid, cfg)
    B, D = problem.batch, gripper.num_joints
    if q_init is None:
        q0 = gripper.open_q.expand(B, D)
    else:
        q0 = gripper.check_q(q_init)
        q0 = q0.expand(B, D) if q0.shape[0] == 1 else q0
        if q0.shape[0] != B:
            raise GoagError(f"q_init must have shape ({B}, {D}) or ({D},), got {tuple(q0.shape)}")
    if cfg.clamp_to_limits:
        q0 = gripper.clamp_q(q0)
    q = q0.detach().clone()
    # torch.optim's Adam takes on the CPU bit for bit the steps of the hand-written loop it
    # replaced; its one cost is that a process's first optimiser imports torch._dynamo
    # (docs/results/one_implementation.md).
    optimizer = torch.optim.Adam([q], lr=cfg.lr)

    best_total = torch.full((B,), math.inf, device=gripper.device)
    best_q = q0.detach().clone()
    best_terms = [torch.zeros(B, device=gripper.device) for _ in Energies._fields]
    best_step = torch.zeros(B, dtype=torch.long, device=gripper.device)
    history: list[Energies] = []
    search: _Search | None = None
    for step in range(cfg.iterations + 1):
        last = step == cfg.iterations
        seen, gradient, search = problem.energies_and_gradient(q, search, not last)
        better = (seen.total < best_total) if cfg.keep_best else torch.ones_like(best_step, dtype=torch.bool)
        best_total = torch.where(better, seen.total, best_total)
        best_q = torch.where(better[:, None], q, best_q)
        best_terms = [torch.where(better, e, b) for e, b in zip(seen, best_terms, strict=True)]
        best_step = torch.where(better, torch.full_like(best_step, step), best_step)
        if cfg.record_history:
            history.append(seen)
        if callback is not None:
            callback(step, q.clone(), seen)
        if last:
            break
        q.grad = gradient
        optimizer.step()
        if cfg.clamp_to_limits:
            q.copy_(gripper.clamp_q(q))

    with torch.no_grad():
        poses = gripper.link_poses(best_q)
        max_penetration = problem.max_penetration(poses, problem.T_object_palm)
        contact_distance = problem.contact_distance(poses)
    return OptimizationResult(
        q=best_q,
        T_object_palm=problem.T_object_palm,
        energies=Energies(*best_terms),
        max_penetration=max_penetration,
        contact_distance=contact_distance,
        best_step=best_step,
        history=history,
    )


class _Problem:
    """The energy of one `optimize_grasps` call, with every index tensor built once.

    ``energies_and_gradient(q, search, gradient)`` is a pure function of the joint values
    (``search`` only saves work, see `_LinkFrameTargets`).
    """

    def __init__(
        self,
        gripper: Gripper,
        obj: GraspObject,
        T_object_palm: Tensor | np.ndarray,
        targets: Tensor | np.ndarray,
        target_links: Tensor | np.ndarray,
        target_valid: Tensor | np.ndarray,
        cfg: OptimizeConfig,
    ):
        dev = gripper.device
        targets = torch.as_tensor(targets, dtype=torch.float32, device=dev)
        target_links = torch.as_tensor(target_links, device=dev)
        target_valid = torch.as_tensor(target_valid, device=dev)
        if targets.ndim != 3 or targets.shape[-1] != 3:
            raise GoagError(f"targets must have shape (B, K, 3), got {tuple(targets.shape)}")
        B, K = targets.shape[:2]
        if target_links.shape != (B, K) or target_links.dtype.is_floating_point:
            raise GoagError(
                f"target_links must be integer labels of shape ({B}, {K}), got {tuple(target_links.shape)} "
                f"{target_links.dtype}"
            )
        if target_valid.shape != (B, K) or target_valid.dtype != torch.bool:
            raise GoagError(
                f"target_valid must be a bool mask of shape ({B}, {K}), got {tuple(target_valid.shape)} "
                f"{target_valid.dtype}"
            )
        if not torch.isfinite(targets[target_valid]).all():
            raise GoagError("valid targets contain NaN or inf")
        target_links = target_links.long()
        L = len(gripper.link_names)
        bad = target_valid & ((target_links < 0) | (target_links >= L))
        if bad.any():
            raise GoagError(
                f"target_links of valid targets must lie in [0, {L}) (links of {gripper.name}); "
                f"got {sorted(set(target_links[bad].tolist()))}"
            )
        T = torch.as_tensor(T_object_palm, dtype=torch.float32, device=dev)
        if T.shape == (4, 4):
            T = T.expand(B, 4, 4)
        if T.shape != (B, 4, 4) or not torch.isfinite(T).all():
            raise GoagError(
                f"T_object_palm must be finite, of shape ({B}, 4, 4) or (4, 4), got {tuple(T.shape)}"
            )

        self.gripper, self.obj, self.cfg = gripper, obj, cfg
        self.batch, self.num_links = B, L
        self.T_object_palm = T.contiguous()
        self.centres = link_box_centres(gripper)
        self.pairs = torch.as_tensor(gripper.collision_pairs, dtype=torch.long, device=dev).reshape(-1, 2)
        self.margin = (
            gripper.config.self_penetration_margin
            if cfg.self_penetration_margin is None
            else cfg.self_penetration_margin
        )
        self.targets = _LinkFrameTargets(targets, target_links, target_valid, gripper.handprint, L)
        self.penetration = _PosedTemplate(gripper.surface, L, cfg.penetration_samples)
        self.surface = gripper.posed_points(gripper.surface)
        self.inside = _InsideCandidates(obj, dev, cfg.penetration_margin)

    def _weighted(self, dist: Tensor, pen: Tensor, spen: Tensor, joints: Tensor, cross: Tensor) -> Energies:
        cfg = self.cfg
        total = (
            cfg.weight_dist * dist
            + cfg.weight_pen * pen
            + cfg.weight_spen * spen
            + cfg.weight_joints * joints
            + cfg.weight_cross * cross
        )
        return Energies(total, dist, pen, spen, joints, cross)

    @torch.no_grad()
    def energies_and_gradient(
        self, q: Tensor, search: _Search | None, gradient: bool
    ) -> tuple[Energies, Tensor | None, _Search]:
        """The energies of joint values (B, D) and, with ``gradient``, ∂total/∂q (B, D) (else None),
        and the next search state. Each term's gradient with respect to the link poses is written
        out; weighted and summed, it goes to the joints in one backward pass of the forward
        kinematics (`Gripper.link_poses`), the only autograd of a step."""
        cfg, gripper = self.cfg, self.gripper
        with torch.enable_grad():
            leaf = q.detach().requires_grad_(gradient)
            taped = gripper.link_poses(leaf)
        poses = taped.detach()
        dist, d_dist, search = self.targets.value_and_gradient(poses, search, gradient)
        pen, d_pen = self.penetration.penetration_and_gradient(
            self.obj, self.inside, self.T_object_palm, poses, cfg.penetration_margin, gradient
        )
        spen, d_spen = _self_penetration(poses, self.centres, self.pairs, self.margin, gradient)
        if cfg.weight_cross != 0.0:
            cross, d_cross = _crossing(gripper, poses, self.pairs, gradient)
        else:  # off: not computed (it costs as much as the rest of a step)
            cross, d_cross = poses.new_zeros(len(q)), None
        energies = self._weighted(dist, pen, spen, joint_limit_energy(q, gripper.lower, gripper.upper), cross)
        if not gradient:
            return energies, None, search
        assert d_dist is not None and d_pen is not None and d_spen is not None
        d_links = (
            d_dist.mul_(cfg.weight_dist).add_(d_pen, alpha=cfg.weight_pen).add_(d_spen, alpha=cfg.weight_spen)
        )
        if d_cross is not None:
            d_links.add_(d_cross, alpha=cfg.weight_cross)
        with torch.enable_grad():
            (d_q,) = torch.autograd.grad(taped[..., :3, :], leaf, d_links)
        if cfg.weight_joints != 0.0:
            d_q += cfg.weight_joints * _joint_limit_gradient(q, gripper.lower, gripper.upper)
        return energies, d_q, search

    def max_penetration(self, poses: Tensor, T_object_palm: Tensor) -> Tensor:
        x = self.surface.posed(T_object_palm[:, None] @ poses)
        return torch.relu(-self.obj.signed_distance(x)).amax(dim=1)

    def contact_distance(self, poses: Tensor) -> Tensor:
        return self.targets.mean_distance(poses)


class _Search(NamedTuple):
    """State of the nearest-point search carried from one iterate to the next.

    It only saves work: with it or without, the chosen points are the nearest ones.
    """

    candidates: Tensor
    """(T, m, 3) each target's m nearest template points (link frame) at its last full search."""
    slack: Tensor
    """(T,) distance to the (m+1)-th nearest point at that search, minus the distance moved since."""
    position: Tensor
    """(T, 3) link-frame position of each target at the previous iterate."""


class _LinkFrameTargets:
    """Targets grouped by their link once, for E_dist computed in the link frames.

    For a target p assigned to link l with pose T_palm_link = [R | t], ‖p − h‖ = ‖Rᵀ(p − t) − h_l‖
    where h_l is the handprint point in the link frame: only the targets are moved, and the search
    runs against each link's fixed template.

    The search is incremental and exact: a full search keeps each target's m nearest points and the
    distance d_{m+1} to the next one. After the target has moved by δ in total, every other point is
    at least d_{m+1} − δ away (triangle inequality), so while the best of the m candidates is closer
    than that, it is the nearest point; otherwise that target is searched again. Links are searched
    in a few buckets of similar template size (`_width_buckets`), one batched search per bucket.

    The gradient is written out (`value_and_gradient`): with r = Rᵀ(p − t) − h the residual,
    ∂‖r‖²/∂R = (p − t) (2r)ᵀ and ∂‖r‖²/∂t = −R 2r, summed per link pose by one scatter.
    """

    candidates = 16
    """m, the points kept per target between full searches."""
    tolerance = 1e-5
    """Taken off d_{m+1} [m]: covers rounding."""

    def __init__(self, targets: Tensor, links: Tensor, valid: Tensor, handprint: Handprint, num_links: int):
        B = targets.shape[0]
        device = handprint.points.device
        counts = torch.bincount(handprint.link_index, minlength=num_links)
        kept = valid & (counts > 0)[links.clamp(0, num_links - 1)]
        b, k = kept.nonzero(as_tuple=True)
        self.batch_size, self.num_links = B, num_links
        self.batch = b
        self.points = targets[b, k]
        self.flat_link = b * num_links + links[b, k]
        self.count = torch.bincount(b, minlength=B)
        # Each bucket holds its links' templates padded to the bucket's width with far-away points
        # (`points`, searched) whose stand-in is the link's first point (`stand_in`, returned).
        first = torch.cumsum(counts, 0) - counts
        bucket_of = torch.zeros(num_links, dtype=torch.long, device=device)
        slot_of = torch.zeros(num_links, dtype=torch.long, device=device)
        self.buckets: list[tuple[Tensor, Tensor]] = []
        for i, members in enumerate(_width_buckets(counts.tolist(), self.candidates + 1)):
            width = max(max(int(counts[link]) for link in members), self.candidates + 1)
            points = torch.full((len(members), width, 3), _FAR, device=device)
            stand_in = torch.empty(len(members), width, 3, device=device)
            for s, link in enumerate(members):
                n, f = int(counts[link]), int(first[link])
                points[s, :n] = handprint.points[f : f + n]
                stand_in[s] = handprint.points[f]
                stand_in[s, :n] = handprint.points[f : f + n]
                bucket_of[link], slot_of[link] = i, s
            self.buckets.append((points, stand_in))
        target_link = links[b, k]
        self.bucket = bucket_of[target_link]
        self.slot = slot_of[target_link]

    def _local(self, poses: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """Each target in its link's frame (T, 3), with p − t (T, 3) and R (T, 3, 3)."""
        pose = poses.reshape(-1, 4, 4).index_select(0, self.flat_link)
        rotation = pose[:, :3, :3]
        offset = self.points - pose[:, :3, 3]
        return (offset[:, None, :] @ rotation).squeeze(1), offset, rotation

    def _nearest(self, position: Tensor, search: _Search | None) -> tuple[Tensor, _Search]:
        """Nearest template point (T, 3) of each link-frame target position (T, 3), exact."""
        m = self.candidates
        if search is None:
            candidates = torch.zeros(len(position), m, 3, device=position.device)
            slack = torch.full((len(position),), -math.inf, device=position.device)
            choice = torch.zeros(len(position), dtype=torch.long, device=position.device)
            redo = torch.arange(len(position), device=position.device)
        else:
            candidates = search.candidates.clone()
            slack = search.slack - torch.linalg.vector_norm(position - search.position, dim=-1)
            best, choice = _distances(position, candidates).min(dim=1)
            redo = (best > slack).nonzero(as_tuple=True)[0]
        redo_bucket = self.bucket[redo]
        for i, (points, stand_in) in enumerate(self.buckets):
            rows_in = redo[redo_bucket == i] if len(self.buckets) > 1 else redo
            for rows in rows_in.split(max(1, _SEARCH_CHUNK // points.shape[1])):
                if len(points) == 1:  # one link: its template is shared, not gathered per target
                    distance = torch.cdist(position[rows], points[0], compute_mode=_DIRECT)
                    near = distance.topk(m + 1, dim=1, largest=False)
                    candidates[rows] = stand_in[0][near.indices[:, :m]]
                else:
                    slot = self.slot[rows]
                    near = _distances(position[rows], points[slot]).topk(m + 1, dim=1, largest=False)
                    candidates[rows] = stand_in[slot[:, None], near.indices[:, :m]]
                slack[rows] = near.values[:, m] - self.tolerance
        # A target searched again has its candidates in increasing distance: the first is nearest.
        choice[redo] = 0
        nearest = candidates[torch.arange(len(choice), device=choice.device), choice]
        return nearest, _Search(candidates, slack, position)

    @torch.no_grad()
    def residuals(self, poses: Tensor, search: _Search | None = None) -> tuple[Tensor, _Search]:
        """(T, 3) offset of each target from its nearest template point, in its link frame, from
        link poses T_palm_link (B, L, 4, 4); and the search state for the next call."""
        local, _, _ = self._local(poses)
        nearest, search = self._nearest(local, search)
        return local - nearest, search

    @torch.no_grad()
    def value_and_gradient(
        self, poses: Tensor, search: _Search | None, gradient: bool
    ) -> tuple[Tensor, Tensor | None, _Search]:
        """Contact distance E_dist [m²] (B,) from link poses T_palm_link (B, L, 4, 4), with
        ``gradient`` its gradient with respect to the poses [R | t] (B, L, 3, 4) (else None), and
        the next search state:

            E_dist = Σ_{p valid} min_{h ∈ H_l(p)} ‖p − h‖²

        with H_l the handprint points of the link l(p) assigned to target p; a target whose link
        has no handprint point contributes nothing. The gradient of the min is the gradient at the
        nearest point."""
        local, offset, rotation = self._local(poses)
        nearest, search = self._nearest(local, search)
        residual = local - nearest
        value = poses.new_zeros(self.batch_size).index_add_(0, self.batch, residual.square().sum(-1))
        if not gradient:
            return value, None, search
        twice = 2 * residual
        d_rotation = offset[:, :, None] * twice[:, None, :]
        d_translation = -(rotation @ twice[:, :, None]).squeeze(-1)
        per_target = torch.cat([d_rotation, d_translation[:, :, None]], dim=2).reshape(-1, 12)
        total = poses.new_zeros(self.batch_size * self.num_links, 12).index_add_(
            0, self.flat_link, per_target
        )
        return value, total.view(*poses.shape[:2], 3, 4), search

    def mean_distance(self, poses: Tensor) -> Tensor:
        """Mean target-to-nearest-point distance (B,) [m]; NaN for grasps without targets."""
        distance = torch.linalg.vector_norm(self.residuals(poses)[0], dim=-1)
        total = poses.new_zeros(self.batch_size).index_add(0, self.batch, distance)
        return torch.where(self.count > 0, total / self.count.clamp(min=1), torch.full_like(total, math.nan))


@torch.no_grad()
def _self_penetration(
    poses: Tensor, centres: Tensor, pairs: Tensor, margin: float, gradient: bool
) -> tuple[Tensor, Tensor | None]:
    """Self-penetration E_spen [m²] (B,) of link poses T_palm_link (B, L, 4, 4) and, with
    ``gradient``, its gradient (B, L, 3, 4) with respect to the link poses [R | t] (else None):

        E_spen = Σ_{(i,j) ∈ pairs} max(0, ε − ‖k_i − k_j‖)²

    with k_i = T_palm_link_i c_i the centre of link i's bounding box (``centres`` (L, 3), link
    frames [m], `link_box_centres`), ε = ``margin`` [m] and ``pairs`` (P, 2) the disjoint link
    pairs (`Gripper.collision_pairs`). With d = k_i − k_j and s = max(0, ε − ‖d‖),
    ∂E/∂k_i = −2 s d / ‖d‖ = −∂E/∂k_j, and k = R c + t gives ∂E/∂R = (∂E/∂k) cᵀ, ∂E/∂t = ∂E/∂k."""
    B, L = poses.shape[:2]
    if pairs.shape[0] == 0:
        return poses.new_zeros(B), poses.new_zeros(B, L, 3, 4) if gradient else None
    k = (poses[..., :3, :3] @ centres[..., None]).squeeze(-1) + poses[..., :3, 3]
    offset = k.index_select(1, pairs[:, 0]) - k.index_select(1, pairs[:, 1])
    distance = torch.linalg.vector_norm(offset, dim=-1)
    short = torch.relu(margin - distance)
    value = short.square().sum(1)
    if not gradient:
        return value, None
    push = (-2.0 * short / distance.clamp(min=1e-12))[..., None] * offset
    d_centre = poses.new_zeros(B, L, 3).index_add_(1, pairs[:, 0], push).index_add_(1, pairs[:, 1], -push)
    return value, _point_pose_gradient(d_centre, centres)


def _crossing(gripper: Gripper, poses: Tensor, pairs: Tensor, gradient: bool) -> tuple[Tensor, Tensor | None]:
    """Crossed fingers E_cross [m] (B,) of link poses T_palm_link (B, L, 4, 4) and, with
    ``gradient``, its gradient (B, L, 3, 4) with respect to the link poses [R | t] (else None):

        E_cross = Σ_{(i,j) ∈ pairs} max(0, depth_ij)

    with depth_ij the coarse `Gripper.pair_penetration_at`: the deepest test point of one link
    inside the other's convex hull. Only pairs whose bounding spheres overlap are evaluated. Each
    depth is d − n·R_dstᵀ(R_src s + t_src − t_dst) at its witness point s and plane (n, d)
    (`Gripper.pair_penetration_witness`); with w = R_dst n and p = R_src s + t_src,
    ∂/∂R_src = −w sᵀ, ∂/∂t_src = −w, ∂/∂R_dst = −(p − t_dst) nᵀ, ∂/∂t_dst = w."""
    B, L = poses.shape[:2]
    value = poses.new_zeros(B)
    d_poses = poses.new_zeros(B, L, 3, 4) if gradient else None
    if pairs.shape[0] == 0:
        return value, d_poses
    centre, radius, _ = gripper.link_bounds
    world = (poses[..., :3, :3] @ centre[..., None]).squeeze(-1) + poses[..., :3, 3]
    a, b = pairs[:, 0], pairs[:, 1]
    gap = torch.linalg.vector_norm(world[:, a] - world[:, b], dim=-1) - radius[a] - radius[b]
    rows, k = torch.nonzero(gap <= 0, as_tuple=True)
    if len(rows) == 0:
        return value, d_poses
    # Only positive depths count (and have a gradient), so pairs shown apart are not searched.
    witness = gripper.pair_penetration_witness(
        poses[rows, a[k]], poses[rows, b[k]], a[k], b[k], coarse=True, positive_only=True
    )
    inside = witness.depth > 0
    value.index_add_(0, rows, witness.depth.clamp(min=0.0))
    if d_poses is None or not inside.any():
        return value, d_poses
    rows, k, first = rows[inside], k[inside], witness.a_in_b[inside]
    src = torch.where(first, a[k], b[k])
    dst = torch.where(first, b[k], a[k])
    T_src, T_dst = poses[rows, src], poses[rows, dst]
    point, normal = witness.point[inside], witness.plane[inside, :3]
    w = (T_dst[:, :3, :3] @ normal[:, :, None]).squeeze(-1)
    p = (T_src[:, :3, :3] @ point[:, :, None]).squeeze(-1) + T_src[:, :3, 3]
    flat = d_poses.view(B * L, 3, 4)
    flat.index_add_(0, rows * L + src, _point_pose_gradient(-w, point))
    lever = p - T_dst[:, :3, 3]
    d_dst = torch.cat([-lever[:, :, None] * normal[:, None, :], w[:, :, None]], dim=-1)
    flat.index_add_(0, rows * L + dst, d_dst)
    return value, d_poses


def _point_pose_gradient(d_point: Tensor, local: Tensor) -> Tensor:
    """Gradient (..., 3, 4) with respect to a link pose [R | t] of a value whose gradient with
    respect to the posed point x = R h + t is ``d_point`` (..., 3), h = ``local`` (..., 3) in the
    link frame: ∂/∂R = (∂/∂x) hᵀ, ∂/∂t = ∂/∂x."""
    return torch.cat([d_point[..., :, None] * local[..., None, :], d_point[..., None]], dim=-1)


def _width_buckets(widths: list[int], least: int) -> list[list[int]]:
    """Links with points grouped for batched searches: sorted by template width (at least
    ``least``), a new bucket starts where a link has under half the bucket's widest, so padding
    at most doubles a bucket's work."""
    order = sorted((i for i, w in enumerate(widths) if w > 0), key=lambda i: -widths[i])
    buckets: list[list[int]] = []
    for link in order:
        if buckets and 2 * max(widths[link], least) >= max(widths[buckets[-1][0]], least):
            buckets[-1].append(link)
        else:
            buckets.append([link])
    return buckets


def _distances(points: Tensor, sets: Tensor) -> Tensor:
    """(T, n) distances from each point (T, 3) to its own set of points (T, n, 3), computed
    directly (not through the expansion ‖a‖² − 2a·b + ‖b‖², which loses digits)."""
    return torch.cdist(points[:, None], sets, compute_mode=_DIRECT).squeeze(1)


_DIRECT = "donot_use_mm_for_euclid_dist"
"""`torch.cdist`'s mode that computes each distance from the coordinate differences."""


class _PosedTemplate(PosedPoints):
    """Hand points on their links (an optional even subset, `PosedPoints`) with E_pen on them."""

    @torch.no_grad()
    def penetration_and_gradient(
        self,
        obj: GraspObject,
        inside: _InsideCandidates,
        T_object_palm: Tensor,
        poses: Tensor,
        margin: float,
        gradient: bool,
    ) -> tuple[Tensor, Tensor | None]:
        """Hand–object penetration E_pen [m] (B,) from palm poses T_object_palm (B, 4, 4) and link
        poses T_palm_link (B, L, 4, 4) and, with ``gradient``, its gradient (B, L, 3, 4) with
        respect to the link poses [R | t] (else None):

            E_pen = (N / n) Σ_h max(0, δ − Φ(T_object_palm h))

        over the n template points h (palm frame), Φ the object's signed distance (object frame,
        positive outside) and δ = ``margin`` [m] (0 in the paper: points inside count by their
        depth); N / n rescales an even subset to the sum over all N points.

        Only the points that may be inside are evaluated, and Φ's gradient g (object frame) is taken
        on those alone; with R_p the palm's rotation and h a point in its link's frame,
        ∂E/∂R_link = (R_pᵀ g) hᵀ and ∂E/∂t_link = R_pᵀ g.
        """
        B = poses.shape[0]
        if inside.grid_from_object is None:
            maybe = torch.ones(B, len(self.points), dtype=torch.bool, device=self.points.device)
        else:
            maybe = inside(self.posed((inside.grid_from_object @ T_object_palm)[:, None] @ poses))
        b, j = maybe.nonzero(as_tuple=True)
        flat = b * self.num_links + self.links[j]
        pose = poses.reshape(-1, 4, 4).index_select(0, flat)
        h = self.points[j]
        x_palm = (pose[:, :3, :3] @ h[:, :, None]).squeeze(-1) + pose[:, :3, 3]
        palm = T_object_palm.index_select(0, b)
        x = (palm[:, :3, :3] @ x_palm[:, :, None]).squeeze(-1) + palm[:, :3, 3]
        if not gradient or len(b) == 0:
            depth = torch.relu(margin - obj.signed_distance(x))
            value = self.scale * poses.new_zeros(B).index_add_(0, b, depth)
            return value, poses.new_zeros(B, self.num_links, 3, 4) if gradient else None
        distance, d_distance = obj.signed_distance_and_gradient(x)
        depth = torch.relu(margin - distance)
        d_object = torch.where((depth > 0)[:, None], -d_distance, 0.0)
        value = self.scale * poses.new_zeros(B).index_add_(0, b, depth)
        d_palm = (d_object[:, None, :] @ palm[:, :3, :3]).squeeze(1)  # R_pᵀ g
        per_point = _point_pose_gradient(d_palm, h).reshape(-1, 12)
        total = poses.new_zeros(B * self.num_links, 12).index_add_(0, flat, per_point)
        total *= self.scale
        return value, total.view(B, self.num_links, 3, 4)


class _InsideCandidates:
    """A cheap, conservative test for points that may lie inside an object (Φ < δ, the margin).

    On a grid SDF, Φ is trilinear in each cell, so its derivative along axis a is a weighted mean
    of the cell's differences along a, divided by the spacing h_a: ‖∇Φ‖ ≤ G = √Σ_a (Δ_a / h_a)²,
    with Δ_a the grid's largest difference between neighbours along a. The node nearest x is a
    corner of x's cell, at most half a cell diagonal r = ½√Σ_a h_a² away, so
    Φ(x) ≥ v(nearest node) − G r (outside the grid Φ only grows). Points where v ≥ G r are
    certainly outside (v ≥ G r + δ: farther than δ): one gather per point instead of eight and the
    interpolation. Without a grid (point clouds) there is no test (``grid_from_object`` is None).
    """

    def __init__(self, obj: GraspObject, device: torch.device, margin: float = 0.0):
        grid = obj.sdf_grid
        self.grid_from_object: Tensor | None = None
        """(4, 4) affine map from the object frame to continuous node indices."""
        if grid is None:
            return
        values = grid.values.astype(np.float64)
        steps = [np.abs(np.diff(values, axis=a)).max(initial=0.0) / grid.spacing[a] for a in range(3)]
        self.bound = float(np.linalg.norm(steps) * 0.5 * np.linalg.norm(grid.spacing)) + margin
        # Continuous node index + 0.5, so that flooring rounds to the nearest node.
        index_from_grid = np.diag([*(1.0 / grid.spacing), 1.0])
        index_from_grid[:3, 3] = 0.5 - grid.origin / grid.spacing
        as_tensor = lambda a: torch.as_tensor(np.ascontiguousarray(a), dtype=torch.float32).to(device)  # noqa: E731
        self.grid_from_object = as_tensor(index_from_grid @ grid.T_grid_object)
        self.values = as_tensor(grid.values).reshape(-1)
        X, Y, Z = grid.values.shape
        # Clamping to a scalar is much faster than to per-axis bounds (grids are usually cubic).
        self.upper: float | Tensor = float(X - 1) if X == Y == Z else as_tensor([X - 1, Y - 1, Z - 1])
        # Flat node indices are exact in float32 below 2^24 nodes; beyond, they are built in int64.
        self.strides = torch.tensor([Y * Z, Z, 1], device=device)
        self.float_strides = self.strides.float() if X * Y * Z < 2**24 else None

    def __call__(self, u: Tensor) -> Tensor:
        """(..., 3) continuous node indices + 0.5 → (...) bool, False only where Φ ≥ δ for sure."""
        node = torch.clamp(u, min=0.0).floor_()
        node = (
            torch.minimum(node, self.upper) if isinstance(self.upper, Tensor) else node.clamp_(max=self.upper)
        )
        if self.float_strides is not None:
            flat = (node @ self.float_strides).long()
        else:
            flat = (node.long() * self.strides).sum(-1)
        return self.values[flat] < self.bound
