"""``goag data``: generate an offline training-data cache (sharded, resumable)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import tyro

from ..hand.gripper import Gripper
from ..hand.taxonomy import Taxonomy
from ..hand.workspace import Workspace
from ..learn.data import DataConfig, SampleGenerator, build_cache
from ..learn.recipe import TrainingRecipe, train_configs, work_dir


@dataclass(frozen=True)
class DataCommand:
    """Generate an offline training-data cache (sharded, resumable)."""

    gripper: str = "allegro"
    """Registered gripper name."""
    out: Path | None = None
    """Output folder; default: the training data of ``goag train`` (``data/train`` in the
    gripper's work folder under the cache root), replaced when made from other inputs. A folder
    given here that holds data from other inputs is refused."""
    num_configs: int | None = None
    """Joint configurations (each gives grasp types × sets-per-type samples); default: what
    ``goag train`` uses (the gripper's ``train_configs``)."""
    data: DataConfig = field(default_factory=lambda: TrainingRecipe().data)
    """How samples are generated; default: what ``goag train`` uses."""
    seed: int = 0
    """Seed (use another one for validation data)."""


def run_data_command(cmd: DataCommand) -> None:
    """Generate the cache that ``cmd`` describes and say how many samples it holds."""
    g = Gripper.from_name(cmd.gripper)
    ws = Workspace.for_gripper(g)
    gen = SampleGenerator(g, Taxonomy.for_gripper(g), ws.points, cmd.data)
    configs = train_configs(cmd.num_configs, g)
    out = cmd.out if cmd.out is not None else work_dir(g) / "data" / "train"
    meta = {"workspace_hash": ws.hash}
    build_cache(gen, out, configs, seed=cmd.seed, meta=meta, replace_stale=cmd.out is None)
    print(f"wrote {configs * gen.samples_per_config} samples to {out}")


def run(args: list[str]) -> None:
    """``goag data`` with the arguments after ``data``."""
    run_data_command(tyro.cli(DataCommand, args=args, prog="goag data"))
