"""A library of the gripper's own configurations, for link assignment that one hand can realise.

The links mapper labels every selected point on its own, so the labels of one grasp need not be
reachable together: measured on the demo objects, half of a grasp's points can go to one thumb tip,
or to fingers that would have to pass through the object to get there. The library replaces the
per-point labels by a whole configuration that touches the selected points:

1. built from the gripper alone (as the workspace W is): ``num_configs`` collision-free joint
   configurations Q_j drawn uniformly within the limits, and for each one, per basis point m, the
   distance d_jm from W_m to the nearest point of the handprint H(Q_j) (capped at ``cap``) and
   that point's link l_jm;
2. per grasp, the configurations are ranked by how close their handprint comes to the selected
   points, ``coverage_j = mean_k min(d_{j m_k}, cap)``; the ``candidates`` best are posed at the
   palm pose and scored with the deepest point of their surface inside the object,
   ``score_j = coverage_j + penetration_weight · max_h max(0, −Φ(h))``;
3. the best one gives every selected point m its link l_jm, and is the optimiser's start.

This is not in the paper (which uses the links mapper's labels and the open hand); it is
``PlannerConfig(link_assignment="configurations")``.
"""

from __future__ import annotations

import hashlib
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Literal, NamedTuple

import numpy as np
import torch
import torch.nn.functional as F
from scipy.spatial import KDTree
from torch import Tensor
from tqdm.auto import tqdm

from ..errors import GoagError
from ..files import atomic_write
from ..paths import CACHE_DIR
from ..plan.objects import GraspObject
from .gripper import Gripper
from .workspace import collision_free_batches


@dataclass(frozen=True)
class LibraryConfig:
    """How the configuration library is built and searched."""

    num_configs: int = 2048
    """Collision-free configurations drawn uniformly within the joint limits."""
    cap: float = 0.02
    """Largest basis-point-to-handprint distance kept [m]; farther counts as this."""
    surface_points: int = 256
    """Whole-surface samples per configuration for the penetration score."""
    candidates: int = 16
    """Best-covering configurations per grasp scored for penetration."""
    penetration_weight: float = 1.0
    """Weight of the deepest penetration [m per m of coverage] in the score."""
    seed: int = 0
    """Seed of the configurations (the library is deterministic for it)."""
    start: Literal["configuration", "open"] = "configuration"
    """The optimiser's start: the chosen configuration, or the open hand (labels only)."""

    @property
    def tables(self) -> tuple[int, float, int, int]:
        """The settings the tables are built from (the others only steer the search)."""
        return (self.num_configs, self.cap, self.surface_points, self.seed)

    def __post_init__(self) -> None:
        if self.num_configs < 1 or self.candidates < 1 or self.surface_points < 1:
            raise GoagError(
                "LibraryConfig: num_configs, candidates and surface_points must be >= 1, got "
                f"{self.num_configs}, {self.candidates}, {self.surface_points}"
            )
        if not self.cap > 0 or not self.penetration_weight >= 0:
            raise GoagError(
                f"LibraryConfig: cap must be > 0 and penetration_weight >= 0, got {self.cap}, {self.penetration_weight}"
            )


_ARRAYS = ("q", "distance", "links", "surface")
"""The arrays of a cached library file."""


class LibraryMatch(NamedTuple):
    config: Tensor
    """(B,) index of the chosen configuration."""
    q: Tensor
    """(B, D) its joint values."""
    links: Tensor
    """(B, K) link of each selected point: that of its nearest handprint point of the configuration."""
    coverage: Tensor
    """(B,) mean capped distance from the selected points to its handprint [m]."""
    penetration: Tensor
    """(B,) deepest point of its surface inside the object at the palm pose [m]."""


class ConfigurationLibrary:
    """Configurations of one gripper with their handprint distance on every basis point."""

    def __init__(
        self,
        gripper: Gripper,
        q: Tensor,
        distance: Tensor,
        links: Tensor,
        surface: Tensor,
        cfg: LibraryConfig,
    ):
        self.gripper = gripper
        self.q = q
        """(N, D) joint values."""
        self.distance = distance
        """(M, N) float32 capped distance from each basis point to each configuration's handprint [m]
        (basis points as rows, so that a grasp's selected points are whole rows)."""
        self.links = links
        """(M, N) int16 link of the handprint point nearest each basis point (uncapped)."""
        self.surface = surface
        """(N, S, 3) whole-surface samples in the palm frame [m]."""
        self.cfg = cfg

    def searched_with(self, cfg: LibraryConfig) -> ConfigurationLibrary:
        """This library (the same tables, not copied) searched with the settings of ``cfg``, which
        must build the same tables."""
        if cfg.tables != self.cfg.tables:
            raise GoagError(f"LibraryConfig {cfg} builds other tables than this library's {self.cfg}")
        return (
            self
            if cfg == self.cfg
            else ConfigurationLibrary(self.gripper, self.q, self.distance, self.links, self.surface, cfg)
        )

    @staticmethod
    def cache_key(gripper: Gripper, basis: Tensor, cfg: LibraryConfig) -> str:
        """Hash of everything the tables depend on: the gripper's geometry, W and the build settings."""
        digest = hashlib.sha256()
        digest.update(gripper.geometry_hash.encode())
        digest.update(basis.detach().cpu().numpy().astype(np.float32).tobytes())
        digest.update(repr((_ARRAYS, cfg.tables)).encode())
        return digest.hexdigest()[:16]

    @classmethod
    def for_gripper(
        cls,
        gripper: Gripper,
        basis: Tensor,
        cfg: LibraryConfig = LibraryConfig(),
        cache_dir: Path | None = None,
        progress: bool = True,
    ) -> ConfigurationLibrary:
        """The library from ``cache_dir`` (default ``library/<name>/`` in goag's cache folder,
        :mod:`goag.paths`), built and cached there first when missing; a cache that cannot be
        written only costs the rebuild."""
        folder = CACHE_DIR / "library" / gripper.name if cache_dir is None else cache_dir
        path = folder / f"library_{cls.cache_key(gripper, basis, cfg)}.npz"
        device = basis.device
        if path.is_file():
            try:
                with np.load(path, allow_pickle=False) as data:
                    arrays = [torch.as_tensor(data[k], device=device) for k in _ARRAYS]
                return cls(gripper, arrays[0], arrays[1].float(), arrays[2].to(torch.int16), arrays[3], cfg)
            except (OSError, ValueError, KeyError) as error:
                warnings.warn(
                    f"configuration library cache {path} unreadable ({error}); rebuilding", stacklevel=2
                )
        library = cls.build(gripper, basis, cfg, progress)
        arrays = {
            "q": library.q.cpu().numpy(),
            "distance": library.distance.cpu().numpy().astype(np.float16),
            "links": library.links.cpu()
            .numpy()
            .astype(np.int8 if len(gripper.link_names) <= 127 else np.int16),
            "surface": library.surface.cpu().numpy(),
        }
        try:
            atomic_write(path, lambda f: np.savez_compressed(f, **arrays))
        except OSError as error:
            warnings.warn(f"could not cache the configuration library at {path}: {error}", stacklevel=2)
        return library

    @classmethod
    def build(
        cls, gripper: Gripper, basis: Tensor, cfg: LibraryConfig = LibraryConfig(), progress: bool = True
    ) -> ConfigurationLibrary:
        """Sample the configurations and tabulate them on the basis points ``basis`` (M, 3)."""
        if basis.ndim != 2 or basis.shape[1] != 3:
            raise GoagError(f"basis must have shape (M, 3), got {tuple(basis.shape)}")
        generator = torch.Generator().manual_seed(cfg.seed)
        basis_np = basis.detach().cpu().numpy().astype(np.float64)
        surface_count = len(gripper.surface.points)
        keep = (
            np.linspace(0, surface_count - 1, min(cfg.surface_points, surface_count)).round().astype(np.int64)
        )
        link_of = gripper.handprint.link_index.cpu().numpy().astype(np.int16)
        qs, distances, links, surfaces = [], [], [], []
        bar = tqdm(total=cfg.num_configs, desc=f"{gripper.name}: configuration library", disable=not progress)
        for q in collision_free_batches(gripper, cfg.num_configs, generator):
            with torch.no_grad():
                hand, _ = gripper.handprint_at(q)
                surface, _ = gripper.surface_at(q)
            for h in hand.cpu().numpy().astype(np.float64):
                d, i = KDTree(h).query(basis_np, workers=-1)
                distances.append(np.minimum(d, cfg.cap).astype(np.float32))
                links.append(link_of[i])
            qs.append(q.cpu())
            surfaces.append(surface[:, keep].cpu())
            bar.update(len(q))
        bar.close()
        device = basis.device
        return cls(
            gripper,
            torch.cat(qs).to(device),
            torch.as_tensor(np.stack(distances, axis=1), device=device),
            torch.as_tensor(np.stack(links, axis=1), device=device),
            torch.cat(surfaces).to(device),
            cfg,
        )

    @torch.no_grad()
    def match(self, obj: GraspObject, T_object_palm: Tensor, index: Tensor, valid: Tensor) -> LibraryMatch:
        """The best configuration for each grasp's selected basis points ``index`` (B, K), and the
        link of each point's nearest handprint point in it."""
        B = index.shape[0]
        weight = valid.to(torch.float32)
        weight = weight / weight.sum(1, keepdim=True).clamp(min=1.0)
        # coverage (B, N): the weighted mean of the selected rows of the (M, N) table, in one fused
        # gather-and-sum.
        mean = F.embedding_bag(index, self.distance, per_sample_weights=weight, mode="sum")
        top = mean.topk(min(self.cfg.candidates, len(self.q)), dim=1, largest=False)
        coverage, best = top.values, top.indices  # (B, C)
        surface = self.surface[best]  # (B, C, S, 3)
        R, t = T_object_palm[:, :3, :3], T_object_palm[:, :3, 3]
        x = torch.einsum("bij,bcsj->bcsi", R, surface) + t[:, None, None]
        depth = torch.relu(-obj.signed_distance(x.reshape(B, -1, 3))).reshape(*x.shape[:3]).amax(-1)
        score = coverage + self.cfg.penetration_weight * depth
        choice = score.argmin(1)
        rows = torch.arange(B, device=index.device)
        config = best[rows, choice]
        links = self.links[index, config[:, None]].long()
        return LibraryMatch(config, self.q[config], links, coverage[rows, choice], depth[rows, choice])
