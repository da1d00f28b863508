"""Training of the contact CVAE and of the links mapper, on one device or many (torchrun).

Both loops share one driver: AdamW with an optional cosine schedule, tqdm progress, validation
on held-out samples (gripper configurations never seen in training) every ``val_every`` steps
and at every epoch end, a CSV row per validation (and TensorBoard when it is installed), a
resumable training state and the exported weights + model card under ``out_dir``:

    out_dir/train_config.json          the resolved configs and the git revision
    out_dir/<kind>_state.pt            model, optimizer, epoch, step, RNG states (resume)
    out_dir/<kind>.safetensors/.json   latest weights + model card (goag.models.checkpoint)
    out_dir/<kind>_best.safetensors/.json   the weights with the best validation loss
    out_dir/<kind>_metrics.csv         one row per validation

``<kind>`` is "cvae" or "links_mapper". Multi-GPU: launch with
``torchrun --nproc_per_node=N ...``; when ``WORLD_SIZE`` > 1 the model is wrapped in
DistributedDataParallel (NCCL on CUDA, gloo on CPU), map-style datasets are split by a
DistributedSampler, and only rank 0 validates, logs and saves. ``batch_size`` is per process.
An IterableDataset must give each rank its own stream (e.g. seed by ``torch.distributed.get_rank()``)
and should be bounded by ``steps_per_epoch``; if it has ``set_epoch(epoch)`` it is called at every
epoch. Resume is exact for map-style datasets (same batches, same RNG draws); an iterable dataset
restarts its stream.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import os
import random
import time
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, Protocol

import numpy as np
import torch
import torch.distributed as dist
from torch import Tensor, nn
from torch.utils.data import DataLoader, Dataset, DistributedSampler, IterableDataset, RandomSampler, Sampler
from tqdm.auto import tqdm

from ..errors import GoagError
from ..files import atomic_write
from ..models.checkpoint import (
    EXPECTED_KEYS,
    config_to_dict,
    git_revision,
    hardware_string,
    save_checkpoint,
)
from ..models.cvae import CVAE, CVAEConfig, contact_iou, cvae_loss, sample_diversity
from ..models.links_mapper import LinksMapper, LinksMapperConfig, links_mapper_loss, select_contact_points
from ..settings import check_device


@dataclass(frozen=True)
class TrainConfig:
    """How to train (shared by the CVAE and the links mapper)."""

    epochs: int = 100
    """Passes over the training data (paper: 100 for the CVAE, 50 for the links mapper)."""
    batch_size: int = 128
    """Samples per optimiser step and per process (global batch = batch_size x WORLD_SIZE)."""
    lr: float = 1e-3
    """AdamW learning rate."""
    weight_decay: float = 0.0
    """AdamW weight decay."""
    lr_schedule: Literal["constant", "cosine"] = "cosine"
    """Learning rate over training: constant, or cosine decay to 1 % of ``lr``."""
    grad_clip: float | None = None
    """Clip the gradient norm to this; None = no clipping."""
    seed: int = 0
    """Seed of torch, numpy and random (rank r uses seed + r)."""
    device: str = "auto"
    """"auto" (CUDA when available, else CPU), "cpu", "cuda" or "cuda:N"."""
    num_workers: int = 0
    """DataLoader worker processes."""
    steps_per_epoch: int | None = None
    """Steps per epoch; required for an IterableDataset without a length, a cap otherwise."""
    val_every: int = 1000
    """Validate every this many steps (0 = only at epoch ends, which always validate)."""
    val_batches: int | None = 50
    """Validation batches per validation; None = the whole validation set."""
    diversity_batches: int = 1
    """Validation batches on which prior samples are drawn for the diversity metrics."""
    diversity_samples: int = 16
    """Samples of z per input for the diversity metrics."""
    tau: float = 0.8
    """Contact threshold of the IoU metrics (paper: tau = 0.8)."""
    checkpoint_every: int = 1000
    """Save the training state every this many steps (0 = only at epoch ends and at the end)."""
    out_dir: Path = Path("runs/train")
    """Where states, weights, model cards and logs go."""
    log_csv: bool = True
    """Write a CSV row per validation to ``out_dir/<kind>_metrics.csv``."""
    tensorboard: bool = True
    """Also log to TensorBoard under ``out_dir/tb`` when the tensorboard package is installed."""
    max_minutes: float | None = None
    """Time budget of this run: stop (validate and save) once exceeded; None = no budget."""
    resume: bool = True
    """Continue from ``out_dir/<kind>_state.pt`` when it exists."""
    progress: bool = True
    """Show tqdm progress bars."""


@dataclass
class TrainResult:
    model: nn.Module
    """The trained model (unwrapped, on the training device, eval mode)."""
    checkpoint: Path
    """Stem of the latest exported weights + card (``<stem>.safetensors`` / ``<stem>.json``)."""
    best_checkpoint: Path | None
    """Stem of the weights with the best validation loss (None without validation)."""
    metrics: dict[str, float]
    """Metrics of the last validation."""
    history: list[dict[str, float]] = field(default_factory=list)
    """Every validation of this run (rank 0)."""
    steps: int = 0
    """Optimiser steps done, including those before a resume."""
    epochs_completed: float = 0.0
    """steps / steps_per_epoch."""
    wall_time_s: float = 0.0
    """Training wall time, including the runs before a resume."""
    samples_per_s: float = 0.0
    """Training throughput of this run (all processes)."""
    stopped_early: bool = False
    """True when ``max_minutes`` ran out."""
    resumed_step: int = 0
    """The step the run resumed from (``out_dir/<kind>_state.pt``); 0 when it started afresh."""


# ---------------------------------------------------------------- metrics on held-out data


@torch.no_grad()
def evaluate_cvae(
    model: CVAE,
    loader: Any,
    config: CVAEConfig,
    tau: float = 0.8,
    max_batches: int | None = None,
    diversity_batches: int = 1,
    diversity_samples: int = 16,
    seed: int = 0,
    device: torch.device | str = "cpu",
) -> dict[str, float]:
    """Metrics of the CVAE on held-out batches (means over samples).

    ``loss``/``recon``/``kl``: the training loss with z = posterior mean; ``iou``: IoU of
    {c^ > tau} and {c~ > tau}; on the first ``diversity_batches`` batches, with 16 prior samples
    of z per input: ``div_std`` (mean over basis points of the std of c^), ``div_pairwise_iou``
    (mean pairwise IoU of the {c^ > tau} sets; 1 = collapsed) and ``prior_best_iou`` (best IoU
    of any sample with the target); ``target_fraction``/``pred_fraction``: share of basis
    points above tau.
    """
    was_training = model.training
    model.eval()
    generator = torch.Generator().manual_seed(seed)
    sums: dict[str, float] = {}
    counts: dict[str, int] = {}

    def add(name: str, values: Tensor) -> None:
        sums[name] = sums.get(name, 0.0) + float(values.sum())
        counts[name] = counts.get(name, 0) + values.numel()

    for i, batch in enumerate(loader):
        if max_batches is not None and i >= max_batches:
            break
        fieldv, contact = _batch_tensor(batch, "field", device), _batch_tensor(batch, "contact", device)
        types = _batch_types(config, batch, device)
        out = model(fieldv, contact, sample_posterior=False, grasp_type=types)
        losses = cvae_loss(out, contact, config)
        n = fieldv.shape[0]
        add("loss", losses.total.expand(n))
        add("recon", losses.recon.expand(n))
        add("kl", losses.kl.expand(n))
        add("iou", contact_iou(out.pred, contact, tau))
        add("target_fraction", (contact > tau).float().mean(-1))
        add("pred_fraction", (out.pred > tau).float().mean(-1))
        if i < diversity_batches and diversity_samples >= 2:
            samples = model.sample(fieldv, diversity_samples, generator, grasp_type=types)
            div = sample_diversity(samples, tau, contact)
            add("div_std", div.std)
            add("div_pairwise_iou", div.pairwise_iou)
            add("prior_best_iou", div.best_iou)
    model.train(was_training)
    return {name: sums[name] / max(counts[name], 1) for name in sums}


@torch.no_grad()
def evaluate_links_mapper(
    model: LinksMapper,
    loader: Any,
    basis: Tensor,
    max_batches: int | None = None,
    seed: int = 0,
    device: torch.device | str = "cpu",
) -> dict[str, float]:
    """Cross entropy and accuracy of the links mapper on valid, labelled held-out points.

    The inputs are chosen as in training (:func:`select_contact_points` with the model config's
    threshold and number of points) with a fixed seed, so successive validations compare.
    """
    was_training = model.training
    model.eval()
    generator = torch.Generator().manual_seed(seed)
    basis = basis.to(device)
    loss_sum, correct, total, samples, valid_points = 0.0, 0, 0, 0, 0
    for i, batch in enumerate(loader):
        if max_batches is not None and i >= max_batches:
            break
        logits, selection = _links_mapper_forward(model, batch, basis, device, generator)
        mask = selection.valid & (selection.labels >= 0)
        n = int(mask.sum())
        if n > 0:
            loss_sum += float(links_mapper_loss(logits, selection.labels, selection.valid).total) * n
            correct += int((logits.argmax(-1) == selection.labels)[mask].sum())
        total += n
        samples += selection.points.shape[0]
        valid_points += int(selection.valid.sum())
    model.train(was_training)
    return {
        "loss": loss_sum / total if total else math.nan,
        "accuracy": correct / total if total else math.nan,
        "valid_points": valid_points / max(samples, 1),
    }


# ---------------------------------------------------------------- entry points


def train_cvae(
    model_cfg: CVAEConfig,
    train_cfg: TrainConfig,
    train_data: Dataset | IterableDataset,
    val_data: Dataset | IterableDataset | None,
    basis_meta: Mapping[str, Any],
) -> TrainResult:
    """Train the contact CVAE on contract batches (``field``, ``contact`` of shape (M,) per sample).

    ``basis_meta``: gripper, joint_names, link_names, num_basis, workspace_hash (copied into the
    model card) and optionally data_recipe (a JSON-ready dict describing how the data was made).
    """
    _check_meta(basis_meta)
    if model_cfg.num_basis != basis_meta["num_basis"]:
        raise ValueError(
            f"CVAEConfig.num_basis is {model_cfg.num_basis} but the workspace has {basis_meta['num_basis']} "
            "basis points"
        )
    return _fit(_CVAETask(model_cfg, train_cfg), model_cfg, train_cfg, train_data, val_data, basis_meta)


def train_links_mapper(
    model_cfg: LinksMapperConfig,
    train_cfg: TrainConfig,
    train_data: Dataset | IterableDataset,
    val_data: Dataset | IterableDataset | None,
    basis_meta: Mapping[str, Any],
    basis: Tensor | np.ndarray,
) -> TrainResult:
    """Train the links mapper on contract batches (``contact``, ``labels`` of shape (M,) per sample).

    ``basis`` (M, 3): the workspace basis points, palm frame [m]. ``model_cfg.num_links`` None is
    filled in from ``basis_meta["link_names"]``.
    """
    _check_meta(basis_meta)
    num_links = len(basis_meta["link_names"])
    if model_cfg.num_links is None:
        model_cfg = dataclasses.replace(model_cfg, num_links=num_links)
    elif model_cfg.num_links != num_links:
        raise ValueError(
            f"LinksMapperConfig.num_links is {model_cfg.num_links} but the gripper has {num_links} links"
        )
    basis_t = torch.as_tensor(basis, dtype=torch.float32)
    if basis_t.shape != (basis_meta["num_basis"], 3):
        raise ValueError(f"basis must have shape ({basis_meta['num_basis']}, 3), got {tuple(basis_t.shape)}")
    task = _LinksMapperTask(model_cfg, train_cfg, basis_t)
    return _fit(task, model_cfg, train_cfg, train_data, val_data, basis_meta)


# ---------------------------------------------------------------- tasks


class _Task(Protocol):
    kind: str

    def build(self) -> nn.Module: ...

    def loss(
        self, model: nn.Module, batch: Mapping[str, Tensor], device: torch.device
    ) -> tuple[Tensor, dict]: ...

    def validate(self, model: nn.Module, loader: Any, device: torch.device) -> dict[str, float]: ...


class _CVAETask:
    kind = "cvae"

    def __init__(self, config: CVAEConfig, train_cfg: TrainConfig) -> None:
        self.config, self.train_cfg = config, train_cfg

    def build(self) -> nn.Module:
        return CVAE(self.config)

    def loss(
        self, model: nn.Module, batch: Mapping[str, Tensor], device: torch.device
    ) -> tuple[Tensor, dict]:
        fieldv, contact = _batch_tensor(batch, "field", device), _batch_tensor(batch, "contact", device)
        # Under torchrun the model comes wrapped in DistributedDataParallel.
        types = _batch_types(self.config, batch, device)
        output = model(fieldv, contact, grasp_type=types)
        losses = cvae_loss(output, contact, self.config)
        return losses.total, {"recon": losses.recon.detach(), "kl": losses.kl.detach()}

    def validate(self, model: nn.Module, loader: Any, device: torch.device) -> dict[str, float]:
        c = self.train_cfg
        assert isinstance(model, CVAE)
        return evaluate_cvae(
            model,
            loader,
            self.config,
            c.tau,
            c.val_batches,
            c.diversity_batches,
            c.diversity_samples,
            c.seed,
            device,
        )


class _LinksMapperTask:
    kind = "links_mapper"

    def __init__(self, config: LinksMapperConfig, train_cfg: TrainConfig, basis: Tensor) -> None:
        self.config, self.train_cfg, self.basis = config, train_cfg, basis
        self._basis_on: dict[torch.device, Tensor] = {}

    def _basis(self, device: torch.device) -> Tensor:
        if device not in self._basis_on:
            self._basis_on[device] = self.basis.to(device)
        return self._basis_on[device]

    def build(self) -> nn.Module:
        return LinksMapper(self.config)

    def loss(
        self, model: nn.Module, batch: Mapping[str, Tensor], device: torch.device
    ) -> tuple[Tensor, dict]:
        logits, selection = _links_mapper_forward(
            model, batch, self._basis(device), device, None, self.config
        )
        losses = links_mapper_loss(logits, selection.labels, selection.valid)
        return losses.total, {"accuracy": losses.accuracy.detach()}

    def validate(self, model: nn.Module, loader: Any, device: torch.device) -> dict[str, float]:
        assert isinstance(model, LinksMapper)
        c = self.train_cfg
        return evaluate_links_mapper(model, loader, self._basis(device), c.val_batches, c.seed, device)


def _links_mapper_forward(
    model: nn.Module,
    batch: Mapping[str, Tensor],
    basis: Tensor,
    device: torch.device | str,
    generator: torch.Generator | None,
    config: LinksMapperConfig | None = None,
):
    if config is None:
        config = model.config  # type: ignore[assignment]
        assert isinstance(config, LinksMapperConfig)
    contact, labels = _batch_tensor(batch, "contact", device), _batch_tensor(batch, "labels", device)
    selection = select_contact_points(
        basis, contact, labels.long(), config.contact_threshold, config.num_points, generator
    )
    features = selection.values[..., None] if config.point_features == 1 else None
    return model(selection.points, features), selection


def _batch_types(
    config: CVAEConfig, batch: Mapping[str, Tensor], device: torch.device | str
) -> Tensor | None:
    """The batch's grasp types (B,) for a typed CVAE, None for an unconditioned one."""
    if config.num_types == 0:
        return None
    if "grasp_type" not in batch:
        raise ValueError("a typed CVAE (num_types > 0) trains on batches with a 'grasp_type' key")
    return _batch_tensor(batch, "grasp_type", device).long()


def _batch_tensor(batch: Mapping[str, Tensor], key: str, device: torch.device | str) -> Tensor:
    try:
        value = batch[key]
    except (KeyError, TypeError) as e:
        keys = list(batch) if isinstance(batch, Mapping) else type(batch).__name__
        raise KeyError(
            f"training batches must be dicts with {key!r} (see docs/CONTRACTS.md); got {keys}"
        ) from e
    return value.to(device, non_blocking=True)


def _check_meta(meta: Mapping[str, Any]) -> None:
    missing = [k for k in EXPECTED_KEYS if k not in meta]
    if missing:
        raise KeyError(f"basis_meta lacks {missing}; it needs {list(EXPECTED_KEYS)} (+ optional data_recipe)")


# ---------------------------------------------------------------- the shared driver


class _SkipSampler(Sampler[int]):
    """Drops the first ``skip`` indices of an epoch's sampler (mid-epoch resume)."""

    def __init__(self, sampler: Sampler[int], skip: int) -> None:
        self.sampler, self.skip = sampler, skip

    def __iter__(self) -> Iterator[int]:
        for i, index in enumerate(self.sampler):
            if i >= self.skip:
                yield index

    def __len__(self) -> int:
        return max(len(self.sampler) - self.skip, 0)  # type: ignore[arg-type]


@dataclass
class _Dist:
    rank: int = 0
    world: int = 1
    local_rank: int = 0
    owns_group: bool = False

    @property
    def main(self) -> bool:
        return self.rank == 0

    def barrier(self) -> None:
        if self.world > 1:
            dist.barrier()


def _setup(train_cfg: TrainConfig) -> tuple[_Dist, torch.device]:
    world = int(os.environ.get("WORLD_SIZE", "1"))
    local_rank = int(os.environ.get("LOCAL_RANK", "0"))
    device = check_device(train_cfg.device, "TrainConfig.device")
    if device.type == "cuda" and world > 1 and ":" not in train_cfg.device:
        device = torch.device("cuda", local_rank)
    if device.type == "cuda":
        torch.cuda.set_device(device)
    state = _Dist(local_rank=local_rank)
    if world > 1:
        if not dist.is_initialized():
            dist.init_process_group("nccl" if device.type == "cuda" else "gloo")
            state.owns_group = True
        state.rank, state.world = dist.get_rank(), dist.get_world_size()
    return state, device


def _rng_state() -> dict[str, Any]:
    # numpy's global RNG is legacy, but data code may still draw from it: keep it reproducible.
    name, keys, pos, has_gauss, cached = np.random.get_state()  # type: ignore[misc]  # noqa: NPY002
    state: dict[str, Any] = {
        "torch": torch.get_rng_state(),
        "numpy": {"name": name, "keys": torch.from_numpy(np.asarray(keys).astype(np.int64)), "pos": int(pos)},
        "numpy_gauss": [int(has_gauss), float(cached)],
        "python": random.getstate(),
    }
    if torch.cuda.is_available():
        state["cuda"] = torch.cuda.get_rng_state_all()
    return state


def _set_rng_state(state: Mapping[str, Any]) -> None:
    torch.set_rng_state(state["torch"])
    n = state["numpy"]
    has_gauss, cached = state["numpy_gauss"]
    np.random.set_state((n["name"], n["keys"].numpy().astype(np.uint32), n["pos"], has_gauss, cached))  # noqa: NPY002
    random.setstate(state["python"])
    if "cuda" in state and torch.cuda.is_available() and len(state["cuda"]) == torch.cuda.device_count():
        torch.cuda.set_rng_state_all(state["cuda"])


def _seed_all(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed % 2**32)  # noqa: NPY002
    torch.manual_seed(seed)


def _lr_factor(schedule: str, progress: float) -> float:
    if schedule == "constant":
        return 1.0
    return 0.01 + 0.99 * 0.5 * (1.0 + math.cos(math.pi * min(max(progress, 0.0), 1.0)))


class _Logger:
    """CSV (+ TensorBoard) rows on rank 0."""

    def __init__(self, out_dir: Path, kind: str, cfg: TrainConfig) -> None:
        self.csv_path = out_dir / f"{kind}_metrics.csv" if cfg.log_csv else None
        self.writer = None
        if cfg.tensorboard:
            try:
                from torch.utils.tensorboard import SummaryWriter
            except ImportError:
                tqdm.write("tensorboard is not installed; logging to CSV only (pip install tensorboard)")
            else:
                self.writer = SummaryWriter(str(out_dir / "tb" / kind))

    def log(self, row: dict[str, float], step: int) -> None:
        if self.csv_path is not None:
            exists = self.csv_path.exists() and self.csv_path.stat().st_size > 0
            fieldnames = list(row)
            if exists:
                with open(self.csv_path, newline="") as f:
                    fieldnames = next(csv.reader(f), fieldnames)
            with open(self.csv_path, "a", newline="") as f:
                writer = csv.DictWriter(f, fieldnames=fieldnames, extrasaction="ignore")
                if not exists:
                    writer.writeheader()
                writer.writerow(row)
        if self.writer is not None:
            for name, value in row.items():
                if name not in ("step", "epoch"):
                    self.writer.add_scalar(name, value, step)
            self.writer.flush()

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()


def _steps_per_epoch(cfg: TrainConfig, data: Dataset | IterableDataset, world: int) -> int:
    length: int | None
    try:
        length = len(data)  # type: ignore[arg-type]
    except TypeError:
        length = None
    if isinstance(data, IterableDataset):
        if cfg.steps_per_epoch is not None:
            return cfg.steps_per_epoch
        if length is None:
            raise ValueError("an IterableDataset without __len__ needs TrainConfig.steps_per_epoch")
        return max(length // (cfg.batch_size * world), 1)
    assert length is not None
    per_rank = math.ceil(length / world)
    steps = per_rank // cfg.batch_size if per_rank >= cfg.batch_size else 1
    return min(steps, cfg.steps_per_epoch) if cfg.steps_per_epoch is not None else steps


def _train_loader(
    cfg: TrainConfig,
    data: Dataset | IterableDataset,
    d: _Dist,
    epoch: int,
    skip_steps: int,
    device: torch.device,
) -> DataLoader:
    # A dedicated generator keeps the global RNG (saved for resume) free of loader draws.
    common: dict[str, Any] = {
        "batch_size": cfg.batch_size,
        "num_workers": cfg.num_workers,
        "pin_memory": device.type == "cuda",
        "generator": torch.Generator().manual_seed(cfg.seed * 100_003 + 1000 * d.rank + epoch),
    }
    if isinstance(data, IterableDataset):
        if hasattr(data, "set_epoch"):
            data.set_epoch(epoch)  # type: ignore[attr-defined]
        return DataLoader(data, **common)
    n = len(data)  # type: ignore[arg-type]
    sampler: Sampler[int]
    if d.world > 1:
        sampler = DistributedSampler(data, num_replicas=d.world, rank=d.rank, shuffle=True, seed=cfg.seed)
        sampler.set_epoch(epoch)
    else:
        generator = torch.Generator().manual_seed(cfg.seed * 100_003 + epoch + 1)
        sampler = RandomSampler(data, generator=generator)  # type: ignore[arg-type]
    drop_last = math.ceil(n / d.world) >= cfg.batch_size  # keep BatchNorm away from a batch of one
    return DataLoader(
        data, sampler=_SkipSampler(sampler, skip_steps * cfg.batch_size), drop_last=drop_last, **common
    )


_RESUME_FIELDS = ("epochs", "batch_size", "lr", "weight_decay", "lr_schedule", "seed", "steps_per_epoch")


def resume_setup(model_cfg: Any, train_cfg: TrainConfig) -> dict[str, dict[str, Any]]:
    """What a resumed run must share with the saved one: the model config and the training
    settings that shape the weights (the time budget, validation and logging may change)."""
    return {
        "model_config": config_to_dict(model_cfg),
        "train_config": {k: v for k, v in config_to_dict(train_cfg).items() if k in _RESUME_FIELDS},
    }


def _fit(
    task: _Task,
    model_cfg: Any,
    cfg: TrainConfig,
    train_data: Dataset | IterableDataset,
    val_data: Dataset | IterableDataset | None,
    meta: Mapping[str, Any],
) -> TrainResult:
    d, device = _setup(cfg)
    try:
        return _Run(task, model_cfg, cfg, train_data, val_data, meta, d, device).train()
    finally:
        if d.owns_group:
            dist.destroy_process_group()


def _size(data: Dataset | IterableDataset | None) -> int | None:
    try:
        return len(data)  # type: ignore[arg-type]
    except TypeError:
        return None


class _Run:
    """One training run on this process: the model, its optimiser and the progress counters, with
    the steps the loop takes (resume, validate, save, stop on the time budget)."""

    def __init__(
        self,
        task: _Task,
        model_cfg: Any,
        cfg: TrainConfig,
        train_data: Dataset | IterableDataset,
        val_data: Dataset | IterableDataset | None,
        meta: Mapping[str, Any],
        d: _Dist,
        device: torch.device,
    ) -> None:
        self.t_start = time.monotonic()
        self.task, self.model_cfg, self.cfg, self.meta = task, model_cfg, cfg, meta
        self.train_data, self.val_data, self.d, self.device = train_data, val_data, d, device
        self.kind = task.kind
        self.out_dir = Path(cfg.out_dir)
        self.state_path = self.out_dir / f"{self.kind}_state.pt"
        # Seeded before the model is built so that its initial weights depend on the seed only.
        _seed_all(cfg.seed + d.rank)
        self.model = task.build().to(device)
        self.optimizer = torch.optim.AdamW(self.model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
        self.steps_per_epoch = _steps_per_epoch(cfg, train_data, d.world)
        self.total_steps = cfg.epochs * self.steps_per_epoch
        self.step, self.best, self.prior_wall = 0, math.inf, 0.0
        self.resumed_step = 0
        self.setup = self._setup_text()
        if cfg.resume and self.state_path.exists():
            self._resume()
        self.logger = self._start_log() if d.main else None
        self.train_model: nn.Module = self.model
        if d.world > 1:
            self.train_model = nn.parallel.DistributedDataParallel(
                self.model, device_ids=[device.index] if device.type == "cuda" else None
            )
        self.val_loader = (
            DataLoader(
                val_data,
                batch_size=cfg.batch_size,
                shuffle=False,
                num_workers=cfg.num_workers,
                generator=torch.Generator().manual_seed(cfg.seed),
            )
            if val_data is not None
            else None
        )
        self.hardware = hardware_string(device) + (f", {d.world} processes" if d.world > 1 else "")
        self.history: list[dict[str, float]] = []
        self.last_metrics: dict[str, float] = {}
        self.latest = self.out_dir / self.kind
        self.best_stem = self.out_dir / f"{self.kind}_best"
        self.stopped_early = False
        self.run_steps = 0
        self.running = math.nan

    def _setup_text(self) -> str:
        return json.dumps(resume_setup(self.model_cfg, self.cfg), sort_keys=True)

    def _resume(self) -> None:
        state = torch.load(self.state_path, map_location="cpu", weights_only=True)
        if state["kind"] != self.kind:
            raise ValueError(f"{self.state_path} is a {state['kind']} state, not {self.kind}")
        saved = state.get("setup")
        if saved is not None and saved != self.setup:
            old, new = json.loads(saved), json.loads(self.setup)
            diffs = [
                f"{group}.{k}: saved {old[group].get(k)!r}, now {new[group].get(k)!r}"
                for group in new
                for k in sorted(set(old[group]) | set(new[group]))
                if old[group].get(k) != new[group].get(k)
            ]
            raise GoagError(
                f"{self.state_path} was saved by a run with other settings, so it cannot be resumed:\n  - "
                + "\n  - ".join(diffs)
                + f"\ndelete {self.state_path} (or pass another out_dir) to start afresh, or resume=False"
            )
        self.model.load_state_dict(state["model"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.step, self.best = int(state["step"]), float(state["best"])
        self.resumed_step = self.step
        self.prior_wall = float(state["wall_time_s"])
        _set_rng_state(state["rng"])
        if self.d.rank > 0:
            _seed_all(self.cfg.seed + 1000 * self.d.rank + self.step)
        if self.d.main:
            tqdm.write(
                f"resuming {self.kind} from {self.state_path} at step {self.step} of {self.total_steps}"
            )

    def _start_log(self) -> _Logger:
        """Write the resolved configs next to the outputs and open the metrics log (rank 0)."""
        self.out_dir.mkdir(parents=True, exist_ok=True)
        resolved = {
            "kind": self.kind,
            "model_config": config_to_dict(self.model_cfg),
            "train_config": config_to_dict(self.cfg),
            "git_revision": git_revision(),
            "world_size": self.d.world,
            "device": str(self.device),
        }
        config_text = json.dumps(resolved, indent=2) + "\n"
        atomic_write(
            self.out_dir / f"{self.kind}_train_config.json", lambda f: f.write(config_text), binary=False
        )
        return _Logger(self.out_dir, self.kind, self.cfg)

    def wall(self) -> float:
        """Training wall time including the runs before a resume [s]."""
        return self.prior_wall + time.monotonic() - self.t_start

    def card(self, metrics: dict[str, float]) -> dict[str, Any]:
        """The model card saved with the weights."""
        meta, cfg = self.meta, self.cfg
        return {
            "kind": self.kind,
            "gripper": meta["gripper"],
            "joint_names": list(meta["joint_names"]),
            "link_names": list(meta["link_names"]),
            "num_basis": int(meta["num_basis"]),
            "workspace_hash": meta["workspace_hash"],
            **({"grasp_types": list(meta["grasp_types"])} if "grasp_types" in meta else {}),
            "model_config": config_to_dict(self.model_cfg),
            "train_config": config_to_dict(cfg),
            "data": {
                "recipe": meta.get("data_recipe"),
                "train_size": _size(self.train_data),
                "val_size": _size(self.val_data),
                "samples_seen": self.step * cfg.batch_size * self.d.world,
            },
            "epochs": self.step / self.steps_per_epoch,
            "steps": self.step,
            "wall_time_s": round(self.wall(), 2),
            "hardware": self.hardware,
            "metrics": metrics,
            "best_val_loss": self.best if math.isfinite(self.best) else None,
        }

    def validate(self, epoch_float: float, train_loss: float) -> None:
        """Validate on rank 0, log a row and export the weights when the loss is the best so far."""
        if self.d.main and self.val_loader is not None:
            metrics = self.task.validate(self.model, self.val_loader, self.device)
            self.last_metrics = metrics
            row = {"step": self.step, "epoch": round(epoch_float, 4), "wall_time_s": round(self.wall(), 2)}
            row |= {"train_loss": train_loss, "lr": self.optimizer.param_groups[0]["lr"]}
            row |= {f"val_{k}": v for k, v in metrics.items()}
            self.history.append(row)
            assert self.logger is not None
            self.logger.log(row, self.step)
            summary = ", ".join(f"{k} {v:.4g}" for k, v in metrics.items())
            tqdm.write(f"[{self.kind}] step {self.step} epoch {epoch_float:.2f}: {summary}")
            if metrics.get("loss", math.inf) < self.best:
                self.best = metrics["loss"]
                save_checkpoint(self.best_stem, self.model, self.card(metrics))
        self.d.barrier()

    def save(self) -> None:
        """Write the resumable state and export the latest weights (rank 0)."""
        if self.d.main:
            state = {
                "kind": self.kind,
                "model": self.model.state_dict(),
                "optimizer": self.optimizer.state_dict(),
                "epoch": self.step // self.steps_per_epoch,
                "step": self.step,
                "best": self.best,
                "wall_time_s": self.wall(),
                "rng": _rng_state(),
                "setup": self.setup,
            }
            atomic_write(self.state_path, lambda f: torch.save(state, f))
            save_checkpoint(self.latest, self.model, self.card(self.last_metrics))
        self.d.barrier()

    def out_of_time(self) -> bool:
        """Whether the time budget ran out on any process."""
        if self.cfg.max_minutes is None:
            return False
        elapsed = time.monotonic() - self.t_start
        flag = torch.tensor([float(elapsed > 60.0 * self.cfg.max_minutes)], device=self.device)
        if self.d.world > 1:
            dist.all_reduce(flag, op=dist.ReduceOp.MAX)
        return bool(flag.item())

    def optimiser_step(self, batch: Mapping[str, Tensor]) -> dict:
        """One optimiser step on a batch; returns the task's extra terms for the progress bar."""
        cfg = self.cfg
        for group in self.optimizer.param_groups:
            group["lr"] = cfg.lr * _lr_factor(cfg.lr_schedule, self.step / max(self.total_steps, 1))
        loss, extras = self.task.loss(self.train_model, batch, self.device)
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        if cfg.grad_clip is not None:
            nn.utils.clip_grad_norm_(self.model.parameters(), cfg.grad_clip)
        self.optimizer.step()
        self.step, self.run_steps = self.step + 1, self.run_steps + 1
        value = float(loss.detach())
        self.running = value if math.isnan(self.running) else 0.95 * self.running + 0.05 * value
        return extras

    def epoch(self) -> None:
        """Train to the end of the current epoch (or the time budget), then validate and save."""
        cfg, spe = self.cfg, self.steps_per_epoch
        epoch, in_epoch = divmod(self.step, spe)
        loader = _train_loader(cfg, self.train_data, self.d, epoch, in_epoch, self.device)
        bar = tqdm(
            total=spe,
            initial=in_epoch,
            desc=f"{self.kind} epoch {epoch + 1}/{cfg.epochs}",
            disable=not (cfg.progress and self.d.main),
            leave=False,
            dynamic_ncols=True,
        )
        batches = iter(loader)
        while in_epoch < spe:
            try:
                batch = next(batches)
            except StopIteration:
                break
            extras = self.optimiser_step(batch)
            in_epoch += 1
            bar.update(1)
            if self.d.main and bar.n % 5 == 0:
                bar.set_postfix(
                    {"loss": f"{self.running:.4f}"} | {k: f"{float(v):.3f}" for k, v in extras.items()}
                )
            if cfg.val_every and self.step % cfg.val_every == 0 and in_epoch < spe:
                self.validate(self.step / spe, self.running)
            if cfg.checkpoint_every and self.step % cfg.checkpoint_every == 0 and in_epoch < spe:
                self.save()
            if self.out_of_time():
                self.stopped_early = self.step < self.total_steps
                break
        bar.close()
        if in_epoch < spe and not self.stopped_early:
            if in_epoch == 0:
                raise ValueError("the training data yielded no batch")
            # An iterable dataset ran dry early: count the epoch as done.
            self.step = (epoch + 1) * spe
        self.validate(self.step / spe, self.running)
        self.save()

    def train(self) -> TrainResult:
        """Train until ``epochs`` are done or the time budget runs out."""
        t_loop = time.monotonic()
        self.model.train()
        while self.step < self.total_steps and not self.stopped_early:
            self.epoch()
        elapsed = time.monotonic() - t_loop
        if self.logger is not None:
            self.logger.close()
        self.model.eval()
        return TrainResult(
            model=self.model,
            checkpoint=self.latest,
            best_checkpoint=self.best_stem if (self.out_dir / f"{self.kind}_best.json").exists() else None,
            metrics=self.last_metrics,
            history=self.history,
            steps=self.step,
            epochs_completed=self.step / self.steps_per_epoch,
            wall_time_s=self.wall(),
            samples_per_s=self.run_steps * self.cfg.batch_size * self.d.world / max(elapsed, 1e-9),
            stopped_early=self.stopped_early,
            resumed_step=self.resumed_step,
        )
