"""Training loops on tiny synthetic contract batches: outputs, validation, resume, torchrun."""

from __future__ import annotations

import csv
import dataclasses
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
import torch
from torch.utils.data import Dataset, IterableDataset

from goag.errors import GoagError
from goag.hand.gripper import Gripper
from goag.hand.taxonomy import Taxonomy
from goag.hand.topology import default_taxonomy
from goag.learn.data import DataConfig
from goag.learn.recipe import TrainingRecipe, train_gripper
from goag.learn.train import TrainConfig, train_cvae, train_links_mapper
from goag.models import CVAEConfig, LinksMapperConfig

M = 64
META = {
    "gripper": "toy",
    "joint_names": ["j0", "j1"],
    "link_names": ["f0", "f1", "f2", "f3"],
    "num_basis": M,
    "workspace_hash": "0123456789abcdef",
    "data_recipe": {"generator": "synthetic blobs"},
}
BASIS = torch.rand(M, 3, generator=torch.Generator().manual_seed(0)) * 0.2 - 0.1
TINY_CVAE = CVAEConfig(num_basis=M, latent_dim=8, hidden_dim=32)
TINY_MAPPER = LinksMapperConfig(
    sa1_points=8,
    sa1_radius=0.05,
    sa1_samples=8,
    sa1_mlp=(16,),
    sa2_points=4,
    sa2_radius=0.1,
    sa2_samples=8,
    sa2_mlp=(16,),
    fp2_mlp=(16,),
    fp1_mlp=(16,),
    dropout=0.0,
    num_points=16,
)


@pytest.fixture(autouse=True)
def one_thread():
    """Tiny tensors: several threads only contend on a shared two-core machine."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def blob(index: int) -> dict[str, torch.Tensor]:
    """A contract sample: distance field to a random centre, contact field around it, link labels."""
    g = torch.Generator().manual_seed(1000 + index)
    centre = torch.rand(3, generator=g) * 0.2 - 0.1
    d = (BASIS - centre).norm(dim=-1)
    contact = torch.exp(-((d / 0.06) ** 2))
    quadrant = (BASIS[:, 0] > 0).long() * 2 + (BASIS[:, 1] > 0).long()
    labels = torch.where(contact > 0.1, quadrant, torch.full_like(quadrant, -1))
    return {
        "field": d / 0.1,
        "contact": contact,
        "labels": labels,
        "q": torch.zeros(2),
        "grasp_type": torch.tensor(0),
    }


class Blobs(Dataset):
    def __init__(self, n: int, offset: int = 0) -> None:
        self.n, self.offset = n, offset

    def __len__(self) -> int:
        return self.n

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        return blob(self.offset + i)


class StreamOfBlobs(IterableDataset):
    def __iter__(self):
        i = 0
        while True:
            yield blob(i)
            i += 1


def config(out_dir: Path, **overrides) -> TrainConfig:
    values = {
        "epochs": 2,
        "batch_size": 4,
        "lr": 3e-3,
        "device": "cpu",
        "val_every": 0,
        "checkpoint_every": 0,
        "diversity_samples": 4,
        "out_dir": out_dir,
        "progress": False,
        "tensorboard": False,
    }
    return TrainConfig(**(values | overrides))


def csv_rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_train_cvae_writes_weights_card_log_and_validates(tmp_path):
    result = train_cvae(TINY_CVAE, config(tmp_path, val_every=2), Blobs(16), Blobs(8, offset=100), META)
    assert result.steps == 8 and result.epochs_completed == 2.0 and not result.stopped_early
    for name in (
        "cvae.safetensors",
        "cvae.json",
        "cvae_best.json",
        "cvae_state.pt",
        "cvae_train_config.json",
    ):
        assert (tmp_path / name).exists(), name
    rows = csv_rows(tmp_path / "cvae_metrics.csv")
    assert [int(r["step"]) for r in rows] == [2, 4, 6, 8]  # every 2 steps; epoch ends coincide
    for key in ("val_loss", "val_recon", "val_kl", "val_iou", "val_div_std", "val_div_pairwise_iou"):
        assert key in rows[0]
    assert 0.0 <= result.metrics["div_pairwise_iou"] <= 1.0
    card = json.loads((tmp_path / "cvae.json").read_text())
    assert card["kind"] == "cvae" and card["gripper"] == "toy" and card["steps"] == 8
    assert card["data"] == {
        "recipe": META["data_recipe"],
        "train_size": 16,
        "val_size": 8,
        "samples_seen": 32,
    }
    assert card["metrics"] == result.metrics and card["epochs"] == 2.0
    assert result.best_checkpoint == tmp_path / "cvae_best"


def test_resume_continues_from_the_saved_step_exactly(tmp_path):
    data, val = Blobs(16), Blobs(4, offset=100)
    straight = train_cvae(TINY_CVAE, config(tmp_path / "straight"), data, val, META)
    # max_minutes=0 stops after the first step (mid-epoch), saving the state.
    first = train_cvae(TINY_CVAE, config(tmp_path / "cut", max_minutes=0.0), data, val, META)
    assert first.stopped_early and first.steps == 1
    second = train_cvae(TINY_CVAE, config(tmp_path / "cut"), data, val, META)
    assert second.steps == 8 and not second.stopped_early
    assert [row["step"] for row in second.history] == [4, 8]
    assert [int(r["step"]) for r in csv_rows(tmp_path / "cut" / "cvae_metrics.csv")] == [1, 4, 8]
    for a, b in zip(straight.model.state_dict().values(), second.model.state_dict().values(), strict=True):
        assert torch.equal(a, b)


def test_resume_with_other_settings_is_refused_with_the_differences(tmp_path):
    data = Blobs(16)
    train_cvae(TINY_CVAE, config(tmp_path, max_minutes=0.0), data, None, META)
    with pytest.raises(GoagError, match=r"(?s)cannot be resumed.*train_config.lr: saved 0.003, now 0.02"):
        train_cvae(TINY_CVAE, config(tmp_path, lr=2e-2), data, None, META)
    # The time budget is not part of what must match.
    assert train_cvae(TINY_CVAE, config(tmp_path, max_minutes=5.0), data, None, META).steps == 8


def test_train_links_mapper_on_an_iterable_dataset(tmp_path):
    cfg = config(tmp_path, steps_per_epoch=3, lr=1e-2, tensorboard=True)  # optional: CSV only without it
    result = train_links_mapper(TINY_MAPPER, cfg, StreamOfBlobs(), Blobs(8, offset=100), META, BASIS)
    assert result.steps == 6
    assert result.model.config.num_links == 4
    assert 0.0 <= result.metrics["accuracy"] <= 1.0 and result.metrics["valid_points"] > 0
    card = json.loads((tmp_path / "links_mapper.json").read_text())
    assert card["link_names"] == META["link_names"] and card["model_config"]["num_links"] == 4
    assert card["data"]["train_size"] is None


def test_bad_inputs_are_explained(tmp_path):
    cfg = config(tmp_path)
    with pytest.raises(KeyError, match="workspace_hash"):
        train_cvae(TINY_CVAE, cfg, Blobs(4), None, {k: v for k, v in META.items() if k != "workspace_hash"})
    with pytest.raises(ValueError, match="num_basis is 8192"):
        train_cvae(CVAEConfig(), cfg, Blobs(4), None, META)
    with pytest.raises(ValueError, match="steps_per_epoch"):
        train_cvae(TINY_CVAE, cfg, StreamOfBlobs(), None, META)
    with pytest.raises(ValueError, match="gripper has 4 links"):
        train_links_mapper(LinksMapperConfig(num_links=3), cfg, Blobs(4), None, META, BASIS)


TORCHRUN_SCRIPT = """
import sys
import torch
sys.path.insert(0, {tests!r})
from test_train import TINY_CVAE, META, Blobs, config
from goag.learn.train import train_cvae

torch.set_num_threads(1)
result = train_cvae(TINY_CVAE, config({out!r}, epochs=2), Blobs(16), Blobs(4, offset=100), META)
assert result.steps == 4, result.steps  # 16 samples / (2 processes x batch 4) = 2 steps per epoch
"""


@pytest.mark.slow
def test_torchrun_two_processes_on_gloo(tmp_path):
    script = tmp_path / "run.py"
    out = tmp_path / "out"
    script.write_text(textwrap.dedent(TORCHRUN_SCRIPT.format(tests=str(Path(__file__).parent), out=str(out))))
    env = os.environ | {"OMP_NUM_THREADS": "1", "CUDA_VISIBLE_DEVICES": ""}
    command = [
        sys.executable,
        "-m",
        "torch.distributed.run",
        "--standalone",
        "--nproc_per_node=2",
        str(script),
    ]
    done = subprocess.run(command, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    rows = csv_rows(out / "cvae_metrics.csv")
    assert [int(r["step"]) for r in rows] == [2, 4]  # only rank 0 logs
    card = json.loads((out / "cvae.json").read_text())
    assert "2 processes" in card["hardware"] and card["data"]["samples_seen"] == 32


@pytest.mark.parametrize(
    ("steps", "samples", "batch", "expected"),
    [(2500, 90_000, 32, (1, 2500)), (9000, 90_000, 32, (4, 2250)), (10, 5, 32, (10, 1)), (7, 64, 32, (4, 2))],
)
def test_links_mapper_runs_longer_than_one_pass_take_several_epochs(steps, samples, batch, expected):
    from goag.learn.recipe import epochs_for_steps

    epochs, per_epoch = epochs_for_steps(steps, samples, batch)
    assert (epochs, per_epoch) == expected
    assert per_epoch <= max(samples // batch, 1) and steps <= epochs * per_epoch < steps + epochs


# ---------------------------------------------------------------- goag train (the recipe)


def _tiny_recipe(folder: Path) -> TrainingRecipe:
    """`goag train` on the tiny hand in seconds: 2 + 1 configurations × 6 types × 2 contact sets."""
    return TrainingRecipe(
        gripper=str(folder),
        train_configs=2,
        val_configs=1,
        data=DataConfig(sets_per_type=2, seeds_per_region=1),
        cvae=CVAEConfig(latent_dim=4, hidden_dim=16, free_bits=0.5),
        links_mapper=dataclasses.replace(TINY_MAPPER, point_features=1),
        cvae_epochs=1,
        batch_size=8,
        links_mapper_steps=2,
        links_mapper_batch_size=4,
        progress=False,
    )


def test_retraining_follows_a_taxonomy_edit_and_resumes_otherwise(
    tiny_hand_folder: Path,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    from goag import paths

    with open(tiny_hand_folder / "gripper.toml", "a") as f:
        f.write("workspace_points = 128\nworkspace_configs = 20\n")
    gripper = Gripper.load(tiny_hand_folder)
    default_taxonomy(gripper).save(tiny_hand_folder / "taxonomy.json")
    monkeypatch.setattr(paths, "CACHE_DIR", tmp_path / "cache")
    here = tmp_path / "cwd"
    here.mkdir()
    monkeypatch.chdir(here)
    recipe = _tiny_recipe(tiny_hand_folder)
    work = paths.training_dir(tiny_hand_folder)
    weights = tiny_hand_folder / "weights"

    def train() -> tuple[list[str], bytes, bytes, np.ndarray]:
        capsys.readouterr()
        train_gripper(recipe)
        lines = capsys.readouterr().out.splitlines()
        contact = np.load(work / "data" / "train" / "shard_00000.npz")["contact"]
        cvae, lm = ((weights / f"{k}.safetensors").read_bytes() for k in ("cvae", "links_mapper"))
        return lines, cvae, lm, contact

    _, cvae, lm, contact = train()
    assert work.parent == tmp_path / "cache" / "train" and work.name.startswith("tiny_hand-")
    assert not list(here.iterdir()), "nothing is written into the current folder"
    # The same inputs: the data is reused, both finished runs are resumed, the weights stay.
    lines, cvae_again, lm_again, contact_again = train()
    assert sum("reusing its" in line for line in lines) == 2, lines
    assert any(
        f"resuming cvae from {work / 'runs' / 'cvae'}" in line and "at step 3 of 3" in line for line in lines
    )
    assert any("resuming links_mapper" in line for line in lines), lines
    assert (cvae_again, lm_again) == (cvae, lm) and np.array_equal(contact_again, contact)
    # One region fewer in one grasp type: new data, new models, each said in one line.
    taxonomy = Taxonomy.for_gripper(gripper).without_region("f34", "index")
    taxonomy.save(tiny_hand_folder / "taxonomy.json")
    lines, cvae_new, lm_new, contact_new = train()
    said = [line for line in lines if "changed since" in line]
    assert said == [
        f"[goag train] data {work / 'data' / 'train'}: the taxonomy changed since it was made; generating it afresh",
        f"[goag train] data {work / 'data' / 'val'}: the taxonomy changed since it was made; generating it afresh",
        f"[goag train] CVAE: the taxonomy changed since the run in {work / 'runs' / 'cvae'}; training afresh",
        f"[goag train] links mapper: the taxonomy changed since the run in {work / 'runs' / 'links_mapper'}; "
        "training afresh",
    ], lines
    assert not any("resuming" in line for line in lines)
    assert not np.array_equal(contact_new, contact)
    assert cvae_new != cvae and lm_new != lm
    manifest = json.loads((work / "data" / "train" / "manifest.json").read_text())
    card = json.loads((weights / "cvae.json").read_text())
    assert card["data"]["recipe"]["taxonomy_hash"] == manifest["taxonomy_hash"]
    # A recipe change alone keeps the data and retrains the network it concerns.
    recipe = dataclasses.replace(recipe, cvae_lr=1e-3)
    lines, *_ = train()
    assert sum("reusing its" in line for line in lines) == 2
    assert [line for line in lines if "changed since" in line] == [
        f"[goag train] CVAE: the training settings (lr) changed since the run in {work / 'runs' / 'cvae'}; "
        "training afresh"
    ]
    assert any("resuming links_mapper" in line for line in lines)
