"""Workspace basis: determinism, caching and staleness (its farthest point sampling: test_models)."""

import numpy as np
import pytest
import torch

from goag.hand.gripper import Gripper
from goag.hand.workspace import Workspace


def test_workspace_is_deterministic_and_covers_the_handprint(tiny_hand_folder):
    g = Gripper.load(tiny_hand_folder)
    a = Workspace.build(g, num_points=128, num_configs=40, progress=False)
    b = Workspace.build(g, num_points=128, num_configs=40, progress=False)
    assert torch.equal(a.points, b.points)
    assert a.hash == b.hash
    points, _ = g.handprint_at(g.sample_q(20, torch.Generator().manual_seed(3)))
    lo, hi = points.reshape(-1, 3).min(0).values, points.reshape(-1, 3).max(0).values
    assert (a.points.min(0).values >= lo - 0.05).all() and (a.points.max(0).values <= hi + 0.05).all()


def test_workspace_cache_is_rebuilt_when_the_gripper_changes(tiny_hand_folder):
    g = Gripper.load(tiny_hand_folder)
    first = Workspace.for_gripper(g, num_points=64, num_configs=20, progress=False)
    path = Workspace.cache_path(g, 64)
    assert path.is_file()
    with np.load(path) as data:
        assert str(data["gripper_hash"]) == g.geometry_hash
    again = Workspace.for_gripper(g, num_points=64, num_configs=20, progress=False)
    assert torch.equal(first.points, again.points)
    # Change the handprint threshold: the geometry hash changes and the cache is stale.
    config = tiny_hand_folder / "gripper.toml"
    config.write_text(config.read_text().replace("handprint_threshold = 0.2", "handprint_threshold = 0.3"))
    g2 = Gripper.load(tiny_hand_folder)
    assert g2.geometry_hash != g.geometry_hash
    rebuilt = Workspace.for_gripper(g2, num_points=64, num_configs=20, progress=False)
    with np.load(path) as data:
        assert str(data["gripper_hash"]) == g2.geometry_hash
    assert rebuilt.points.shape == (64, 3)


@pytest.mark.parametrize("name", ["allegro", "barrett", "shadow"])
def test_shipped_workspace_is_current_for_its_gripper(name: str) -> None:
    # A stale key would make Workspace.for_gripper rebuild (and overwrite) the shipped basis, and
    # the shipped checkpoints would then refuse to load. Read the key without building anything.
    gripper = Gripper.from_name(name)
    with np.load(Workspace.cache_path(gripper)) as data:
        stored = str(data["gripper_hash"])
    assert stored == gripper.geometry_hash, (
        f"grippers/{name}/workspace_8192.npz is keyed {stored}, the gripper hashes to {gripper.geometry_hash}: "
        "the URDF, its mesh files, the geometry settings or the hash itself changed"
    )
