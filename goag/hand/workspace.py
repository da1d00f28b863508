"""The workspace basis point set W: where the handprint can be, in the palm frame.

Built as in the authors' release: sample many joint configurations uniformly within the limits,
reject self-colliding ones, pool their handprints, and keep M well-spread points by farthest
point sampling. The result is deterministic for a seed and stored in the gripper folder
(``grippers/<name>/workspace_<M>.npz``, shipped with the trained weights that depend on it),
keyed by the gripper's geometry hash so that it is rebuilt whenever the URDF, the config or the
link geometry changes.
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import Tensor
from tqdm.auto import tqdm

from ..files import atomic_write
from ..models.links_mapper import farthest_point_sampling
from .gripper import Gripper

POOL_POINTS = 100_000
"""Points drawn at random from the pooled handprints before farthest point sampling."""


def collision_free_batches(
    gripper: Gripper, num_configs: int, generator: torch.Generator, batch: int = 256
) -> Iterator[Tensor]:
    """``num_configs`` joint configurations drawn uniformly within the limits, those that
    self-collide rejected, in batches of at most ``batch`` (B, D); lazily, so the caller may draw
    from ``generator`` between batches."""
    done = 0
    while done < num_configs:
        q = gripper.sample_q(batch, generator)
        q = q[~gripper.self_collision(q)][: num_configs - done]
        if len(q) == 0:
            continue
        done += len(q)
        yield q


@dataclass(frozen=True)
class Workspace:
    """M basis points (M, 3) in the palm frame [m], with the hash that identifies them."""

    points: Tensor
    gripper_hash: str
    seed: int

    @property
    def hash(self) -> str:
        """Hash of the basis points themselves (checked when loading a checkpoint)."""
        return hashlib.sha256(self.points.cpu().numpy().astype(np.float32).tobytes()).hexdigest()[:16]

    @property
    def num_points(self) -> int:
        return int(self.points.shape[0])

    @staticmethod
    def cache_path(gripper: Gripper, num_points: int | None = None) -> Path:
        m = num_points or gripper.config.workspace_points
        return gripper.folder / f"workspace_{m}.npz"

    @classmethod
    def for_gripper(
        cls,
        gripper: Gripper,
        num_points: int | None = None,
        num_configs: int | None = None,
        rebuild: bool = False,
        progress: bool = True,
    ) -> Workspace:
        """The cached workspace of ``gripper``, built first if missing or stale."""
        m = num_points or gripper.config.workspace_points
        path = cls.cache_path(gripper, m)
        if path.is_file() and not rebuild:
            with np.load(path, allow_pickle=False) as data:
                if (
                    str(data["gripper_hash"]) == gripper.geometry_hash
                    and int(data["seed"]) == gripper.config.seed
                ):
                    return cls(
                        torch.tensor(data["points"], device=gripper.device),
                        gripper.geometry_hash,
                        gripper.config.seed,
                    )
        ws = cls.build(gripper, m, num_configs or gripper.config.workspace_configs, progress=progress)
        ws.save(path)
        return ws

    @classmethod
    def build(cls, gripper: Gripper, num_points: int, num_configs: int, progress: bool = True) -> Workspace:
        """Farthest point sampling over the pooled handprints of ``num_configs`` valid configurations."""
        gen = torch.Generator().manual_seed(gripper.config.seed)
        pooled = []
        bar = tqdm(total=num_configs, desc=f"workspace {gripper.name}: configurations", disable=not progress)
        per_config = max(1, min(POOL_POINTS, 50 * num_points) // num_configs)
        with torch.no_grad():
            for q in collision_free_batches(gripper, num_configs, gen):
                points, _ = gripper.handprint_at(q)
                pick = torch.randint(points.shape[1], (len(q), per_config), generator=gen).to(points.device)
                pooled.append(torch.gather(points, 1, pick[..., None].expand(-1, -1, 3)).reshape(-1, 3).cpu())
                bar.update(len(q))
        bar.close()
        pool = torch.cat(pooled)
        if len(pool) < num_points:
            raise ValueError(
                f"only {len(pool)} pooled points for {num_points} basis points; raise num_configs"
            )
        start = torch.randint(len(pool), (1,), generator=gen)
        idx = farthest_point_sampling(pool[None], num_points, start)[0]
        return cls(pool[idx].to(gripper.device), gripper.geometry_hash, gripper.config.seed)

    @torch.no_grad()
    def reach(self, gripper: Gripper, links: Tensor, num_configs: int = 256, seed: int = 0) -> Tensor:
        """(M,) bool: the basis points some of ``links`` (L,) bool can reach, those within the basis's
        spacing (the median distance between nearest basis points) of their handprint points in any
        of ``num_configs`` valid configurations drawn as the basis's were."""
        from scipy.spatial import cKDTree

        if links.shape != (len(gripper.link_names),) or not bool(links.any()):
            raise ValueError(f"links must be a non-empty (L,) = ({len(gripper.link_names)},) bool mask")
        on = links.to(gripper.device)[gripper.handprint.link_index.to(gripper.device)]
        gen = torch.Generator().manual_seed(seed)
        pooled = [
            gripper.handprint_at(q)[0][:, on].reshape(-1, 3).cpu()
            for q in collision_free_batches(gripper, num_configs, gen)
        ]
        basis = self.points.cpu().double().numpy()
        spacing = float(np.median(cKDTree(basis).query(basis, k=2)[0][:, 1]))
        nearest, _ = cKDTree(torch.cat(pooled).double().numpy()).query(basis, k=1)
        return torch.as_tensor(nearest <= spacing, device=self.points.device)

    def save(self, path: Path) -> None:
        """Write atomically (a temporary file renamed into place)."""
        arrays = {
            "points": self.points.cpu().numpy().astype(np.float32),
            "gripper_hash": np.array(self.gripper_hash),
            "seed": np.array(self.seed),
        }
        atomic_write(path, lambda f: np.savez(f, **arrays))
