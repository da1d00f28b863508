"""Object-agnostic training data: gripper configurations, taxonomy contacts, fields on W.

One training sample is ``(F_H(Q), c̃, labels)`` on the M basis points, for a joint configuration
Q (uniform within the limits, self-colliding ones rejected), a grasp type of the taxonomy and a
set of contact points inside that type's admissible regions.

The conditioning field of a sample is that of the grasp type's admissible handprint (the points of
the links its regions name), one field per configuration × type, as in the authors' release. The
field of the whole handprint always holds the palm, so it barely varies on the basis points in
front of the palm, and the network's input normalisation then sees any object there as far out of
its training range (``docs/results/prior_factors.md``).

Contact recipe (``release``, the default, as in the authors' code): per sample keep a random
subset of at least ``min_regions`` of the type's regions; in each kept region the
``region_fraction`` (25 %) of its handprint points nearest a random seed point are the contacts.
The ``paper`` recipe instead draws that fraction uniformly at random inside every region.

Vectorisation: for each configuration the aligned-distance cost between the handprint and W is
computed once, and for every region ``seeds_per_region`` seed patches are reduced to their
minimum over W. Each of the ``sets_per_type`` samples of a grasp type then combines one patch per
kept region, so all samples of a configuration share the expensive part.

Link labels (links-mapper targets): each basis point whose contact value exceeds
``label_threshold`` (0.75) takes the link of its nearest contact (in aligned distance); others -1.
"""

from __future__ import annotations

import copy
import hashlib
import json
import multiprocessing
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np
import torch
from torch import Tensor
from torch.utils.data import Dataset, IterableDataset
from tqdm.auto import tqdm

from ..errors import GoagError
from ..files import atomic_write
from ..hand.fields import FieldConfig, contact_from_distance, finish_distance, pair_cost_matrix
from ..hand.gripper import Gripper
from ..hand.taxonomy import Taxonomy


@dataclass(frozen=True)
class DataConfig:
    """How training samples are generated."""

    recipe: Literal["release", "paper"] = "release"
    """Contact recipe (see the module docstring)."""
    sets_per_type: int = 50
    """Contact sets drawn per configuration and grasp type (as in the paper)."""
    region_fraction: float = 0.25
    """Share of a region's handprint points that form one contact patch."""
    min_regions: int = 2
    """Minimum number of the type's regions kept per sample (release recipe)."""
    seeds_per_region: int = 4
    """Seed patches computed per region and configuration, shared by its samples."""
    label_threshold: float = 0.75
    """Contact value above which a basis point gets a link label."""
    grasp_types: tuple[str, ...] = ()
    """Grasp types used (empty: all types of the taxonomy)."""
    fields: FieldConfig = field(default_factory=FieldConfig)
    """Aligned-distance and contact-field formulas."""


class SampleGenerator:
    """Generates training samples for one gripper, taxonomy and basis."""

    def __init__(self, gripper: Gripper, taxonomy: Taxonomy, basis: Tensor, cfg: DataConfig = DataConfig()):
        self.gripper = gripper
        self.taxonomy = taxonomy
        self.basis = basis.to(gripper.device)
        self.cfg = cfg
        names = list(cfg.grasp_types) or list(taxonomy.grasp_type_names)
        unknown = [n for n in names if n not in taxonomy.grasp_type_names]
        if unknown:
            raise ValueError(
                f"unknown grasp types {unknown} (taxonomy has {list(taxonomy.grasp_type_names)})"
            )
        self.type_names = names
        # Unique region masks across types (types often share regions).
        self.region_masks: list[Tensor] = []
        self.type_regions: list[list[int]] = []
        keys: dict[bytes, int] = {}
        for t in names:
            ids = []
            for r in taxonomy.grasp_types[t].regions:
                mask = taxonomy.region_mask(t, r).to(gripper.device)
                key = mask.cpu().numpy().tobytes()
                if key not in keys:
                    keys[key] = len(self.region_masks)
                    self.region_masks.append(mask)
                ids.append(keys[key])
            self.type_regions.append(ids)
        # The field of a type is that of the handprint points on the links of its regions.
        link_of_point = gripper.handprint.link_index.to(gripper.device)
        self.type_masks: list[Tensor] = []
        for ids in self.type_regions:
            links = torch.unique(torch.cat([link_of_point[self.region_masks[r]] for r in ids]))
            self.type_masks.append(torch.isin(link_of_point, links))

    @property
    def samples_per_config(self) -> int:
        return len(self.type_names) * self.cfg.sets_per_type

    @property
    def taxonomy_hash(self) -> str:
        """Hash of the part of the taxonomy that shapes the samples: the grasp types used, in
        order, and the handprint points each of their regions selects, in order."""
        h = hashlib.sha256(b"goag-taxonomy-regions-1")
        for name, ids in zip(self.type_names, self.type_regions, strict=True):
            h.update(f"type {name} {len(ids)}".encode())
            for r in ids:
                h.update(self.region_masks[r].cpu().numpy().tobytes())
        return h.hexdigest()[:16]

    def sample_configurations(self, n: int, generator: torch.Generator) -> Tensor:
        """(n, D) valid configurations: uniform within limits, self-colliding ones rejected."""
        out, kept = [], 0
        while kept < n:
            q = self.gripper.sample_q(max(64, 2 * (n - kept)), generator)
            q = q[~self.gripper.self_collision(q)]
            out.append(q)
            kept += len(q)
        return torch.cat(out)[:n]

    def region_patch(self, points: Tensor, region: Tensor, generator: torch.Generator) -> Tensor:
        """Indices of one contact patch inside a region (see the module docstring).

        points (N, 3) posed handprint, region (N,) bool → (K,) long.
        """
        idx = torch.nonzero(region).squeeze(1)
        k = max(1, int(round(self.cfg.region_fraction * len(idx))))
        if self.cfg.recipe == "paper":
            return idx[torch.randperm(len(idx), generator=generator)[:k].to(idx.device)]
        seed = idx[int(torch.randint(len(idx), (1,), generator=generator))]
        d = ((points[idx] - points[seed]) ** 2).sum(-1)
        return idx[torch.topk(d, k, largest=False).indices]

    def contact_sets(self, q: Tensor, grasp_type: str, generator: torch.Generator) -> list[Tensor]:
        """Example contact sets for a configuration (D,): a list of (K,) handprint indices, one
        per kept region; for inspection (the workbench shows them)."""
        t = self.type_names.index(grasp_type)
        points, _ = self.gripper.handprint_at(q[None])
        regions = self._pick_regions(len(self.type_regions[t]), 1, generator)[0]
        return [
            self.region_patch(points[0], self.region_masks[self.type_regions[t][i]], generator)
            for i in torch.nonzero(regions).squeeze(1).tolist()
        ]

    def _pick_regions(self, num_regions: int, count: int, generator: torch.Generator) -> Tensor:
        """(count, R) bool: random subsets of at least ``min_regions`` regions."""
        lo = min(self.cfg.min_regions, num_regions)
        if self.cfg.recipe == "paper":
            return torch.ones(count, num_regions, dtype=torch.bool)
        sizes = torch.randint(lo, num_regions + 1, (count,), generator=generator)
        order = torch.rand(count, num_regions, generator=generator).argsort(dim=1)
        return order < sizes[:, None]

    @torch.no_grad()
    def config_samples(self, q: Tensor, generator: torch.Generator) -> dict[str, Tensor]:
        """All samples of one configuration q (D,): a batch of ``samples_per_config``."""
        cfg = self.cfg
        g = self.gripper
        points, normals = g.handprint_at(q[None])
        cost = pair_cost_matrix(points, normals, self.basis, cfg.fields)[0]  # (N, M)
        link_of_point = g.handprint.link_index
        S = cfg.seeds_per_region
        M = self.basis.shape[0]
        patch_min = torch.empty(len(self.region_masks), S, M, device=g.device)
        patch_label = torch.empty(len(self.region_masks), S, M, dtype=torch.int16, device=g.device)
        for r, mask in enumerate(self.region_masks):
            for s in range(S):
                idx = self.region_patch(points[0], mask, generator)
                # Minimum per link first (amin is much faster than min-with-indices), then the
                # patch minimum and the link that attains it.
                links = link_of_point[idx]
                present = torch.unique(links)
                per_link = torch.stack([cost.index_select(0, idx[links == k]).amin(dim=0) for k in present])
                value, arg = per_link.min(dim=0)
                patch_min[r, s] = value
                patch_label[r, s] = present[arg].to(torch.int16)
        fields, contacts, labels, types = [], [], [], []
        n = cfg.sets_per_type
        for t, regions in enumerate(self.type_regions):
            keep = self._pick_regions(len(regions), n, generator).to(g.device)  # (n, R)
            seed = torch.randint(S, (n, len(regions)), generator=generator).to(g.device)
            best = torch.full((n, M), float("inf"), device=g.device)
            lab = torch.full((n, M), -1, dtype=torch.int16, device=g.device)
            for j, r in enumerate(regions):
                value = patch_min[r].index_select(0, seed[:, j]).masked_fill_(~keep[:, j, None], float("inf"))
                better = value < best
                best = torch.minimum(best, value)
                lab = torch.where(better, patch_label[r].index_select(0, seed[:, j]), lab)
            c = contact_from_distance(finish_distance(best, cfg.fields), cfg.fields)
            lab = torch.where(c > cfg.label_threshold, lab, torch.full_like(lab, -1))
            contacts.append(c)
            labels.append(lab)
            field_t = finish_distance(cost[self.type_masks[t]].amin(dim=0), cfg.fields)
            fields.append(field_t.expand(n, M))
            types.append(torch.full((n,), t, dtype=torch.long))
        return {
            "field": torch.cat(fields).cpu(),
            "contact": torch.cat(contacts).cpu(),
            "labels": torch.cat(labels).long().cpu(),
            "q": q.expand(self.samples_per_config, -1).cpu(),
            "grasp_type": torch.cat(types),
        }

    def batches(self, num_configs: int, seed: int, progress: bool = False) -> Iterator[dict[str, Tensor]]:
        """Per-configuration batches for ``num_configs`` configurations, deterministic for a seed."""
        gen = torch.Generator().manual_seed(seed)
        qs = self.sample_configurations(num_configs, gen)
        for q in tqdm(qs, desc=f"data {self.gripper.name}", disable=not progress, unit="config"):
            yield self.config_samples(q, gen)


class OnTheFlyDataset(IterableDataset):
    """An endless (or ``num_configs``-long) stream of fresh samples, shuffled within a buffer."""

    def __init__(
        self, generator: SampleGenerator, seed: int = 0, num_configs: int | None = None, buffer: int = 8
    ):
        self.generator = generator
        self.seed = seed
        self.num_configs = num_configs
        self.buffer = buffer

    def __iter__(self) -> Iterator[dict[str, Tensor]]:
        info = torch.utils.data.get_worker_info()
        seed = self.seed + (info.id * 1_000_003 if info else 0)
        rng = torch.Generator().manual_seed(seed + 1)
        chunk = 0
        while self.num_configs is None or chunk * 64 < self.num_configs:
            count = 64 if self.num_configs is None else min(64, self.num_configs - chunk * 64)
            pending: list[dict[str, Tensor]] = []
            for batch in self.generator.batches(count, seed=seed + chunk):
                pending.append(batch)
                if len(pending) >= self.buffer:
                    yield from _shuffled(pending, rng)
                    pending = []
            yield from _shuffled(pending, rng)
            chunk += 1


def _shuffled(batches: list[dict[str, Tensor]], rng: torch.Generator) -> Iterator[dict[str, Tensor]]:
    if not batches:
        return
    merged = {k: torch.cat([b[k] for b in batches]) for k in batches[0]}
    for i in torch.randperm(len(merged["field"]), generator=rng).tolist():
        yield {k: v[i] for k, v in merged.items()}


def supertype_fields(generator: SampleGenerator) -> Tensor:
    """(T, T) bool: ``[t, u]`` where type u's field covers type t's, i.e. u's links include t's.

    A typed CVAE trained on each sample's own field could tell the type from the field alone, since
    that field shows only the type's links, and would then ignore the type it is given; at inference
    the object's field carries no type. Drawing a sample's field from any type whose links include
    its own (`CachedDataset(field_types=...)`) keeps the fields those of the same types, so their
    distribution is unchanged, while only the type says which of the links shown carry the contacts.
    """
    masks = torch.stack(generator.type_masks)  # (T, N) bool over the handprint
    covers = ~(masks[:, None, :] & ~masks[None, :, :]).any(dim=2)  # [t, u]: t's points all in u
    return covers.cpu()


# Offline cache -----------------------------------------------------------------------------------

CACHE_FORMAT = "goag-data/2"
"""Version 2: one field per configuration and grasp type (version 1 had one per configuration)."""

_INPUT_NAMES = {
    "format": "the data format",
    "gripper": "the gripper's name",
    "gripper_hash": "the gripper (its URDF, meshes or config)",
    "grasp_types": "the taxonomy",
    "taxonomy_hash": "the taxonomy",
    "workspace_hash": "the workspace",
}
"""What a manifest entry stands for, in a message; every other entry is part of the recipe."""


def cache_manifest(
    generator: SampleGenerator,
    num_configs: int,
    seed: int = 0,
    configs_per_shard: int = 50,
    meta: dict | None = None,
) -> dict:
    """The manifest :func:`build_cache` writes: everything that shapes the data, so that data
    made from other inputs is never taken for it (the gripper's geometry hash, the taxonomy's
    regions, the data recipe and what ``meta`` adds, e.g. the workspace hash)."""
    return {
        "format": CACHE_FORMAT,
        "gripper": generator.gripper.name,
        "gripper_hash": generator.gripper.geometry_hash,
        "num_configs": num_configs,
        "configs_per_shard": configs_per_shard,
        "samples_per_config": generator.samples_per_config,
        "seed": seed,
        "grasp_types": generator.type_names,
        "taxonomy_hash": generator.taxonomy_hash,
        "data_config": _jsonable(asdict(generator.cfg)),
        **(meta or {}),
    }


def changed_inputs(old: dict, new: dict) -> str:
    """Which inputs differ between two manifests, in words (``the taxonomy and the recipe
    (seed)``); empty when none does."""
    keys = sorted(k for k in set(old) | set(new) if old.get(k) != new.get(k))
    named = list(dict.fromkeys(_INPUT_NAMES[k] for k in keys if k in _INPUT_NAMES))
    recipe = [k for k in keys if k not in _INPUT_NAMES]
    if recipe:
        named.append(f"the recipe ({', '.join(recipe)})")
    return " and ".join(named)


def build_cache(
    generator: SampleGenerator,
    out_dir: Path,
    num_configs: int,
    seed: int = 0,
    configs_per_shard: int = 50,
    progress: bool = True,
    meta: dict | None = None,
    workers: int = 1,
    replace_stale: bool = False,
    say: Callable[[str], object] = print,
) -> Path:
    """Write ``num_configs`` configurations' samples as shards under ``out_dir`` (resumable).

    Each shard holds ``configs_per_shard`` configurations and is generated from its own seed, so
    a resumed run produces the same files as an uninterrupted one. Contact values are stored as
    uint8 (1/255 steps), fields as float16 once per configuration and grasp type, labels as int16. ``workers`` > 1
    writes shards in parallel processes (the same files as one process).

    Data already in ``out_dir`` is reused (and completed) when its manifest
    (:func:`cache_manifest`) matches. Data made from other inputs is refused (:class:`GoagError`), or, with
    ``replace_stale``, deleted and made afresh; ``say`` gets one line saying which of these
    happened and, for stale data, which inputs changed.
    """
    manifest = cache_manifest(generator, num_configs, seed, configs_per_shard, meta)
    manifest_path = out_dir / "manifest.json"
    if manifest_path.is_file():
        changed = changed_inputs(json.loads(manifest_path.read_text()), manifest)
        if changed and not replace_stale:
            raise GoagError(
                f"{out_dir} holds data made from other inputs ({changed} changed); "
                "use another folder or delete it"
            )
        if changed:
            say(f"data {out_dir}: {changed} changed since it was made; generating it afresh")
            for old in [manifest_path, *out_dir.glob("shard_*.npz")]:
                old.unlink()
    out_dir.mkdir(parents=True, exist_ok=True)
    num_shards = -(-num_configs // configs_per_shard)
    atomic_write(manifest_path, lambda f: f.write(json.dumps(manifest, indent=2)), binary=False)
    todo = []
    for shard in range(num_shards):
        count = min(configs_per_shard, num_configs - shard * configs_per_shard)
        if not (out_dir / f"shard_{shard:05d}.npz").is_file():
            todo.append((shard, count))
    if not todo:
        configs = f"{num_configs} configuration{'s' if num_configs != 1 else ''}"
        say(f"data {out_dir}: reusing its {configs} (made from the same inputs)")
    elif len(todo) < num_shards:
        say(f"data {out_dir}: resuming, {len(todo)} of {num_shards} shards to make")
    bar = tqdm(total=num_configs, desc=f"data {generator.gripper.name}", unit="config", disable=not progress)
    bar.update(num_configs - sum(c for _, c in todo))
    if workers <= 1 or len(todo) <= 1:
        for shard, count in todo:
            _write_shard(generator, out_dir, shard, count, seed, bar.update)
    else:
        ctx = multiprocessing.get_context("spawn")
        spec = (
            str(generator.gripper.folder),
            generator.taxonomy.to_json(),
            generator.basis.cpu(),
            generator.cfg,
        )
        with ctx.Pool(workers, initializer=_init_worker, initargs=spec) as pool:
            for count in pool.imap_unordered(_worker_shard, [(str(out_dir), s, c, seed) for s, c in todo]):
                bar.update(count)
    bar.close()
    return out_dir


def _write_shard(
    generator: SampleGenerator, out_dir: Path, shard: int, count: int, seed: int, update=lambda n: None
) -> int:
    fields, contacts, labels, qs, types, owners = [], [], [], [], [], []
    for k, batch in enumerate(generator.batches(count, seed=seed * 100_003 + shard)):
        per_type = batch["field"].numpy()[:: generator.cfg.sets_per_type]  # (T, M)
        fields.append(per_type.astype(np.float16))
        contacts.append(np.round(batch["contact"].numpy() * 255).astype(np.uint8))
        labels.append(batch["labels"].numpy().astype(np.int16))
        qs.append(batch["q"][0].numpy())
        types.append(batch["grasp_type"].numpy().astype(np.int16))
        owners.append(np.full(len(batch["contact"]), k, dtype=np.int32))
        update(1)
    arrays = {
        "field": np.stack(fields),  # (configs, T, M)
        "q": np.stack(qs),
        "contact": np.concatenate(contacts),
        "labels": np.concatenate(labels),
        "grasp_type": np.concatenate(types),
        "config": np.concatenate(owners),
    }
    atomic_write(out_dir / f"shard_{shard:05d}.npz", lambda f: np.savez(f, **arrays))
    return count


_WORKER: SampleGenerator | None = None


def _init_worker(folder: str, taxonomy_json: str, basis: Tensor, cfg: DataConfig) -> None:
    """Each worker process rebuilds the generator (one torch thread each)."""
    global _WORKER
    torch.set_num_threads(1)
    gripper = Gripper.load(folder)
    _WORKER = SampleGenerator(gripper, Taxonomy.from_json(taxonomy_json, gripper), basis, cfg)


def _worker_shard(task: tuple[str, int, int, int]) -> int:
    out_dir, shard, count, seed = task
    assert _WORKER is not None
    _write_shard(_WORKER, Path(out_dir), shard, count, seed)
    return count


def _jsonable(value: object) -> object:
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    return value


class CachedDataset(Dataset):
    """A map-style dataset over the shards written by :func:`build_cache` (held in memory)."""

    def __init__(self, folder: Path, field_types: Tensor | None = None):
        """``field_types`` (T, T) bool, optional: a sample of type t takes the field of a type drawn
        uniformly from those where ``field_types[t]`` is True (its own field otherwise); see
        :func:`supertype_fields`."""
        manifest_path = folder / "manifest.json"
        if not manifest_path.is_file():
            raise FileNotFoundError(
                f"{folder} holds no goag data (no manifest.json); build it with `goag data`"
            )
        self.manifest = json.loads(manifest_path.read_text())
        if self.manifest.get("format") != CACHE_FORMAT:
            raise ValueError(
                f"{folder} holds data of format {self.manifest.get('format')!r}, this goag reads {CACHE_FORMAT!r} "
                "(one field per configuration and grasp type); delete the folder and rebuild it"
            )
        shards = sorted(folder.glob("shard_*.npz"))
        if not shards:
            raise FileNotFoundError(f"{folder} holds no shards yet; build it with `goag data`")
        fields, qs, contacts, labels, types, owners = [], [], [], [], [], []
        offset = 0
        for path in shards:
            with np.load(path, allow_pickle=False) as s:
                fields.append(s["field"])
                qs.append(s["q"])
                contacts.append(s["contact"])
                labels.append(s["labels"])
                types.append(s["grasp_type"])
                owners.append(s["config"] + offset)
                offset += len(s["field"])
        self.fields = torch.from_numpy(np.concatenate(fields))
        self.q = torch.from_numpy(np.concatenate(qs))
        self.contacts = torch.from_numpy(np.concatenate(contacts))
        self.labels = torch.from_numpy(np.concatenate(labels))
        self.types = torch.from_numpy(np.concatenate(types))
        self.owner = torch.from_numpy(np.concatenate(owners)).long()
        self.field_types = None
        if field_types is not None:
            num_types = self.fields.shape[1]
            if field_types.shape != (num_types, num_types) or not bool(field_types.diagonal().all()):
                raise ValueError(
                    f"field_types must be ({num_types}, {num_types}) bool with a True diagonal, got {tuple(field_types.shape)}"
                )
            self.field_types = [torch.nonzero(row).squeeze(1) for row in field_types]

    def __len__(self) -> int:
        return len(self.contacts)

    KEYS = ("field", "contact", "labels", "q", "grasp_type")
    """What a sample holds (unless narrowed by :meth:`only`)."""

    keys: tuple[str, ...] = KEYS

    def only(self, *keys: str) -> CachedDataset:
        """The same samples (shared memory) holding only ``keys``: a training step then converts
        no more than it reads (the CVAE needs no labels, the links mapper no fields)."""
        unknown = [k for k in keys if k not in self.KEYS]
        if unknown:
            raise ValueError(f"unknown sample keys {unknown}; a sample holds {list(self.KEYS)}")
        view = copy.copy(self)
        view.keys = tuple(keys)
        return view

    def __getitem__(self, i: int) -> dict[str, Tensor]:
        c = int(self.owner[i])
        sample = {}
        for key in self.keys:
            if key == "field":
                t = int(self.types[i])
                if self.field_types is not None and len(self.field_types[t]) > 1:
                    options = self.field_types[t]
                    t = int(options[torch.randint(len(options), (1,))])
                sample[key] = self.fields[c, t].float()
            elif key == "contact":
                sample[key] = self.contacts[i].float() / 255.0
            elif key == "labels":
                sample[key] = self.labels[i].long()
            elif key == "q":
                sample[key] = self.q[c].float()
            else:
                sample[key] = self.types[i].long()
        return sample
