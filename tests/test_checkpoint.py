"""Weights + model card on disk: round trips, atomic writes, and refusing a foreign gripper."""

from __future__ import annotations

import json
import sys

import pytest
import torch

from goag.models import CVAE, CVAEConfig, LinksMapper, LinksMapperConfig
from goag.models.checkpoint import (
    CheckpointMismatchError,
    check_card,
    config_from_dict,
    config_to_dict,
    load_checkpoint,
    load_cvae,
    load_links_mapper,
    save_checkpoint,
)


@pytest.fixture(autouse=True)
def one_thread():
    """Tiny tensors: several threads only contend on a shared two-core machine."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


META = {
    "gripper": "toy",
    "joint_names": ["j0", "j1"],
    "link_names": ["palm", "f0", "f1"],
    "num_basis": 64,
    "workspace_hash": "abcdef0123456789abcdef",
}
TINY_CVAE = CVAEConfig(num_basis=64, latent_dim=8, hidden_dim=32)
TINY_MAPPER = LinksMapperConfig(
    num_links=3, sa1_points=8, sa1_mlp=(16,), sa2_points=4, sa2_mlp=(16,), fp2_mlp=(16,), fp1_mlp=(16,)
)


def card(kind: str, config) -> dict:
    return {"kind": kind, **META, "model_config": config_to_dict(config), "metrics": {"loss": 0.5}}


def trained_a_little(model: torch.nn.Module) -> torch.nn.Module:
    """Non-trivial BatchNorm statistics, then eval mode."""
    with torch.no_grad():
        if isinstance(model, CVAE):
            model(torch.rand(8, 64), torch.rand(8, 64))
        else:
            model(torch.rand(4, 32, 3) * 0.1)
    return model.eval()


@pytest.mark.parametrize("dtype", ["float32", "float16"])
def test_cvae_round_trip(tmp_path, dtype):
    model = trained_a_little(CVAE(TINY_CVAE))
    stem = save_checkpoint(tmp_path / "cvae", model, card("cvae", TINY_CVAE), weights_dtype=dtype)
    assert stem == tmp_path / "cvae"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cvae.json", "cvae.safetensors"]  # no temporaries
    loaded, loaded_card = load_cvae(tmp_path / "cvae.safetensors", expected=META)
    assert loaded_card["weights_dtype"] == dtype
    assert all(v.dtype == torch.float32 for v in loaded.state_dict().values() if v.is_floating_point())
    field, z = torch.rand(3, 64), torch.randn(3, 8)
    with torch.no_grad():
        ours, theirs = model.decode(field, z), loaded.decode(field, z)
    if dtype == "float32":
        assert torch.equal(ours, theirs)
    else:
        assert torch.allclose(ours, theirs, atol=5e-3)


def test_links_mapper_round_trip_rebuilds_tuple_config(tmp_path):
    model = trained_a_little(LinksMapper(TINY_MAPPER))
    save_checkpoint(tmp_path / "lm", model, card("links_mapper", TINY_MAPPER), weights_dtype="float32")
    loaded, _ = load_links_mapper(tmp_path / "lm")
    assert loaded.config == TINY_MAPPER
    points = torch.rand(2, 32, 3) * 0.1
    with torch.no_grad():
        assert torch.equal(model(points), loaded(points))


def test_card_records_provenance(tmp_path):
    save_checkpoint(tmp_path / "cvae", CVAE(TINY_CVAE), card("cvae", TINY_CVAE))
    written = json.loads((tmp_path / "cvae.json").read_text())
    assert written["command"] == sys.argv
    assert written["gripper"] == "toy" and written["workspace_hash"] == META["workspace_hash"]
    assert written["metrics"] == {"loss": 0.5}
    assert isinstance(written["git_revision"], str) and written["git_revision"]
    assert "torch" in written["hardware"] and written["torch_version"] == torch.__version__
    assert written["num_parameters"] == sum(p.numel() for p in CVAE(TINY_CVAE).parameters())
    assert config_from_dict(CVAEConfig, written["model_config"]) == TINY_CVAE


def test_default_cvae_checkpoint_is_under_25_mb(tmp_path):
    save_checkpoint(tmp_path / "cvae", CVAE(), card("cvae", CVAEConfig()))
    assert (tmp_path / "cvae.safetensors").stat().st_size < 25e6


def test_mismatch_error_lists_every_mismatch(tmp_path):
    save_checkpoint(tmp_path / "cvae", CVAE(TINY_CVAE), card("cvae", TINY_CVAE))
    expected = {
        "gripper": "X",
        "joint_names": ["j0", "j2"],
        "link_names": ["palm", "f1", "f0"],
        "num_basis": 8192,
        "workspace_hash": "fedcba9876543210",
    }
    with pytest.raises(CheckpointMismatchError) as info:
        load_checkpoint(tmp_path / "cvae", expected)
    error = info.value
    assert isinstance(error, ValueError)
    assert len(error.mismatches) == 5
    message = str(error)
    assert "gripper differs: checkpoint 'toy', expected 'X'" in message
    assert "joint names differ" in message and "'j2'" in message and "'j1'" in message
    assert "link names differ: same names, different order" in message
    assert "number of basis points differs: checkpoint 64, workspace 8192" in message
    assert "workspace hash differs: checkpoint abcdef012345…, gripper fedcba987654…" in message
    assert "the workspace was rebuilt; retrain with `goag train --gripper X`" in message


def test_matching_subset_of_expected_passes_and_unknown_keys_are_rejected():
    c = card("cvae", TINY_CVAE)
    assert check_card(c, {"gripper": "toy", "num_basis": 64}) == []
    with pytest.raises(ValueError, match="unknown expected keys"):
        check_card(c, {"hand": "toy"})


def test_wrong_kind_missing_file_and_unknown_config_field(tmp_path):
    save_checkpoint(tmp_path / "lm", LinksMapper(TINY_MAPPER), card("links_mapper", TINY_MAPPER))
    with pytest.raises(ValueError, match="not a 'cvae'"):
        load_cvae(tmp_path / "lm")
    with pytest.raises(FileNotFoundError, match="nothing.safetensors"):
        load_checkpoint(tmp_path / "nothing")
    with pytest.raises(ValueError, match="no fields"):
        config_from_dict(CVAEConfig, {"num_basis": 64, "width": 3})
