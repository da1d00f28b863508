"""One command from URDF to planner: workspace, data and both networks for one gripper.

:func:`train_gripper` builds whatever is missing (the workspace basis, the training and
validation data caches) and trains the CVAE and the links mapper with defaults sized for a laptop
CPU, then writes the weights and their model cards into ``grippers/<name>/weights/``. Validation
uses joint configurations drawn from another seed, so they are never seen in training.

The data and the runs live in the gripper's work folder (:func:`work_dir`, under the cache root):

    <work>/data/{train,val}/       data caches (goag.learn.data.build_cache)
    <work>/runs/{cvae,links_mapper}/   resumable runs (goag.learn.train), each with inputs.json

Both are keyed by everything that shapes them: a data cache by its manifest (the gripper's
geometry hash, the taxonomy's regions, the workspace and the data recipe), a run by that data and
its model and training settings. Data or a run made from the same inputs is reused or resumed;
one made from other inputs is deleted and made afresh. Each case is said in one line.
"""

from __future__ import annotations

import dataclasses
import json
import math
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path

from ..files import atomic_write
from ..hand.gripper import Gripper
from ..hand.taxonomy import Taxonomy
from ..hand.workspace import Workspace
from ..models.checkpoint import WEIGHTS_DIR, basis_meta
from ..models.cvae import CVAEConfig
from ..models.links_mapper import LinksMapperConfig
from ..paths import training_dir
from .data import CachedDataset, DataConfig, SampleGenerator, build_cache, changed_inputs, supertype_fields
from .train import TrainConfig, TrainResult, resume_setup, train_cvae, train_links_mapper


@dataclass(frozen=True)
class TrainingRecipe:
    """Everything ``goag train --gripper <name>`` does; the defaults fit a 2-core laptop CPU."""

    gripper: str = "allegro"
    """Registered gripper name (``grippers/<name>/``) or a gripper folder."""
    train_configs: int | None = None
    """Joint configurations in the training data (× grasp types × sets per type samples); None: the
    gripper's ``train_configs`` (gripper.toml; 1500 unless it says otherwise, 3000 for the Shadow
    hand). More configurations with fewer contact sets each transfer better to objects
    (docs/results/prior_factors.md, "More hand shapes, fewer contact sets")."""
    val_configs: int = 12
    """Held-out configurations (another seed) for validation."""
    data: DataConfig = field(default_factory=lambda: DataConfig(sets_per_type=10))
    """How samples are generated (10 contact sets per configuration and type: 1500 × 6 × 10 =
    90 000 samples)."""
    work_dir: Path | None = None
    """Where the data caches (``data/{train,val}``) and the training runs (``runs/{cvae,links_mapper}``)
    go; None: the gripper's folder under the cache root (:func:`goag.paths.training_dir`)."""
    cvae: CVAEConfig = field(default_factory=lambda: CVAEConfig(free_bits=0.5))
    """CVAE sizes and loss weights (``num_basis`` is set from the workspace). Free bits 0.5: with
    the paper's plain KL term the posterior collapses within these few epochs
    (docs/results/journal.md, "free bits")."""
    links_mapper: LinksMapperConfig = field(
        default_factory=lambda: LinksMapperConfig(point_features=1, num_points=128)
    )
    """Links-mapper sizes."""
    cvae_epochs: int = 5
    """Epochs over the training data for the CVAE."""
    cvae_lr: float = 2e-3
    """Peak learning rate of the CVAE (cosine decay)."""
    cvae_minutes: float = 40.0
    """Safety cap on the CVAE's training time [min] (a slower machine stops early and says so)."""
    links_mapper_steps: int = 2500
    """Optimiser steps of the links mapper (over several epochs when more than one pass over the
    training data)."""
    links_mapper_batch_size: int = 32
    """Batch size of the links mapper (about 5 ms of CPU per sample and step)."""
    links_mapper_minutes: float = 25.0
    """Safety cap on the links mapper's training time [min]. Set well above what the steps take on
    a 2-core CPU (about 5 min), so that the step count, not the machine, decides the result."""
    batch_size: int = 128
    """Batch size of the CVAE."""
    seed: int = 0
    """Seed of data generation and training."""
    install: bool = True
    """Copy the trained weights into ``grippers/<name>/weights/``."""
    skip_cvae: bool = False
    """Keep an existing CVAE and train only the links mapper."""
    skip_links_mapper: bool = False
    """Keep an existing links mapper and train only the CVAE (the links mapper reads contact fields
    only, so a change to the conditioning field does not call for a new one)."""
    progress: bool = True
    """Show progress bars and a summary per stage (what is reused, resumed or made afresh is
    always said)."""


def work_dir(gripper: Gripper, work: Path | None = None) -> Path:
    """The folder of ``gripper``'s training data and runs: ``work``, else
    :func:`goag.paths.training_dir` of the gripper's folder."""
    return Path(work) if work is not None else training_dir(gripper.folder)


def train_configs(recipe_value: int | None, gripper: Gripper) -> int:
    """The number of training configurations: the one asked for, else the gripper's own default."""
    return gripper.config.train_configs if recipe_value is None else recipe_value


def _data_recipe(recipe: TrainingRecipe, configs: int) -> dict:
    """How the training data was made, for the model card (``samples_per_config`` set once known)."""
    return {
        "train_configs": configs,
        "val_configs": recipe.val_configs,
        "samples_per_config": None,
        "data_config": json.loads(json.dumps(dataclasses.asdict(recipe.data), default=str)),
        "seed": recipe.seed,
    }


def _note(line: str) -> None:
    print(f"[goag train] {line}")


def _as_json(value: dict) -> dict:
    """``value`` as it reads back from JSON (tuples as lists, paths as text)."""
    return json.loads(json.dumps(value, default=str))


def _changed_run_inputs(old: dict, new: dict, label: str) -> str:
    """Which inputs of a run differ, in words."""
    parts = []
    for split in ("train", "val"):
        changed = changed_inputs(old.get("data", {}).get(split, {}), new["data"][split])
        if changed and changed not in parts:
            parts.append(changed)
    if old.get("model_config") != new["model_config"]:
        parts.append(f"the {label} settings")
    old_train, new_train = old.get("train_config", {}), new["train_config"]
    keys = sorted(k for k in set(old_train) | set(new_train) if old_train.get(k) != new_train.get(k))
    if keys:
        parts.append(f"the training settings ({', '.join(keys)})")
    return " and ".join(parts) or "the record"


def _start_run(run_dir: Path, inputs: dict, label: str) -> None:
    """Make ``run_dir`` a run of ``inputs``: a run of other inputs (or of unrecorded ones) is
    deleted, saying which changed, so that training starts afresh; a run of the same inputs is
    left for the trainer to resume."""
    record = run_dir / "inputs.json"
    if record.is_file():
        old = json.loads(record.read_text())
        if old == inputs:
            return
        _note(
            f"{label}: {_changed_run_inputs(old, inputs, label)} changed since the run in {run_dir}; training afresh"
        )
        shutil.rmtree(run_dir)
    elif run_dir.exists():
        _note(f"{label}: {run_dir} has no record of its inputs; training afresh")
        shutil.rmtree(run_dir)
    run_dir.mkdir(parents=True)
    atomic_write(record, lambda f: f.write(json.dumps(inputs, indent=2)), binary=False)


def _steps_text(result: TrainResult) -> str:
    if not result.resumed_step:
        return f"{result.steps} steps"
    return f"{result.steps} steps (resumed at step {result.resumed_step})"


def train_gripper(recipe: TrainingRecipe) -> dict[str, Path]:
    """Build what is missing and train both networks; returns the installed checkpoint stems."""
    start = time.time()
    gripper = Gripper.from_name(recipe.gripper)
    say = print if recipe.progress else (lambda *a, **k: None)
    say(f"[goag train] {gripper}")
    work = work_dir(gripper, recipe.work_dir)
    say(f"[goag train] data and runs in {work}")
    workspace = Workspace.for_gripper(gripper, progress=recipe.progress)
    say(f"[goag train] workspace: {workspace.num_points} basis points (hash {workspace.hash})")
    taxonomy = Taxonomy.for_gripper(gripper)
    generator = SampleGenerator(gripper, taxonomy, workspace.points, recipe.data)
    configs = train_configs(recipe.train_configs, gripper)
    meta = {**basis_meta(gripper, workspace), "data_recipe": _data_recipe(recipe, configs)}
    meta["data_recipe"]["samples_per_config"] = generator.samples_per_config
    meta["data_recipe"]["taxonomy_hash"] = generator.taxonomy_hash
    meta["grasp_types"] = list(generator.type_names)
    cache_meta = {"workspace_hash": workspace.hash}
    t0 = time.time()
    common = {"meta": cache_meta, "progress": recipe.progress, "replace_stale": True, "say": _note}
    train_dir = build_cache(generator, work / "data" / "train", configs, seed=recipe.seed, **common)
    val_dir = build_cache(
        generator, work / "data" / "val", recipe.val_configs, seed=recipe.seed + 7919, **common
    )
    data_s = time.time() - t0
    # Each sample of the CVAE takes the field of a type that covers its own, so that it must read
    # the type it is given (`supertype_fields`); the links mapper reads no fields. Validation keeps
    # each sample's own field.
    train_data = CachedDataset(train_dir, field_types=supertype_fields(generator))
    val_data = CachedDataset(val_dir)
    say(
        f"[goag train] data: {len(train_data)} training samples ({configs} configurations), "
        f"{len(val_data)} validation samples, {data_s:.0f} s"
    )
    meta["data_recipe"]["train_samples"] = len(train_data)
    meta["data_recipe"]["val_samples"] = len(val_data)
    data_inputs = {"train": train_data.manifest, "val": val_data.manifest}
    out: dict[str, Path] = {}
    weights = gripper.folder / WEIGHTS_DIR
    steps_per_epoch = max(1, len(train_data) // recipe.batch_size)
    if not recipe.skip_cvae:
        cvae_cfg = dataclasses.replace(
            recipe.cvae, num_basis=workspace.num_points, num_types=len(generator.type_names)
        )
        train_cfg = TrainConfig(
            epochs=recipe.cvae_epochs,
            batch_size=recipe.batch_size,
            lr=recipe.cvae_lr,
            seed=recipe.seed,
            out_dir=work / "runs" / "cvae",
            max_minutes=recipe.cvae_minutes,
            val_every=max(50, steps_per_epoch // 4),
            checkpoint_every=max(50, steps_per_epoch // 4),
            val_batches=10,
            progress=recipe.progress,
        )
        cvae_inputs = _as_json({"data": data_inputs, **resume_setup(cvae_cfg, train_cfg)})
        _start_run(train_cfg.out_dir, cvae_inputs, "CVAE")
        keys = ("field", "contact", "grasp_type")
        result = train_cvae(cvae_cfg, train_cfg, train_data.only(*keys), val_data.only(*keys), meta)
        out["cvae"] = _install(result.checkpoint, weights, "cvae", recipe.install)
        say(
            f"[goag train] CVAE: {_steps_text(result)}, {result.wall_time_s / 60:.1f} min, metrics {result.metrics}"
        )
    if recipe.skip_links_mapper:
        say(f"[goag train] done in {(time.time() - start) / 60:.1f} min; links mapper kept")
        return out
    lm_epochs, lm_steps = epochs_for_steps(
        recipe.links_mapper_steps, len(train_data), recipe.links_mapper_batch_size
    )
    lm_cfg = TrainConfig(
        epochs=lm_epochs,
        steps_per_epoch=lm_steps,
        batch_size=recipe.links_mapper_batch_size,
        seed=recipe.seed,
        out_dir=work / "runs" / "links_mapper",
        max_minutes=recipe.links_mapper_minutes,
        val_every=500,
        checkpoint_every=500,
        val_batches=40,
        progress=recipe.progress,
    )
    lm_inputs = _as_json({"data": data_inputs, **resume_setup(recipe.links_mapper, lm_cfg)})
    _start_run(lm_cfg.out_dir, lm_inputs, "links mapper")
    result = train_links_mapper(
        recipe.links_mapper,
        lm_cfg,
        train_data.only("contact", "labels"),
        val_data.only("contact", "labels"),
        meta,
        workspace.points,
    )
    out["links_mapper"] = _install(result.checkpoint, weights, "links_mapper", recipe.install)
    say(f"[goag train] links mapper: {_steps_text(result)}, metrics {result.metrics}")
    say(f"[goag train] done in {(time.time() - start) / 60:.1f} min; weights in {weights}")
    return out


def epochs_for_steps(steps: int, samples: int, batch_size: int) -> tuple[int, int]:
    """(epochs, steps per epoch) for a run of about ``steps`` optimiser steps over ``samples``
    samples: an epoch is at most one pass over the data (the trainer caps it there), so a longer
    run takes several epochs of equal length, ``epochs × steps per epoch`` ≥ ``steps`` and less
    than ``steps + epochs``."""
    per_pass = max(samples // batch_size, 1)
    epochs = max(math.ceil(steps / per_pass), 1)
    return epochs, math.ceil(steps / epochs)


def _install(checkpoint: Path | None, weights: Path, kind: str, install: bool) -> Path:
    if checkpoint is None:
        raise RuntimeError(f"training of the {kind} produced no checkpoint")
    stem = Path(str(checkpoint).removesuffix(".safetensors").removesuffix(".json"))
    if not install:
        return stem
    weights.mkdir(parents=True, exist_ok=True)
    for suffix in (".safetensors", ".json"):
        tmp = weights / f".{kind}{suffix}.tmp"
        shutil.copyfile(stem.with_suffix(suffix), tmp)
        tmp.replace(weights / f"{kind}{suffix}")
    return weights / kind
