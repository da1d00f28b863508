"""Mesh signed-distance grids (goag.plan.sdf): interpolation gradients and the on-disk cache."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
import trimesh

from goag.plan.sdf import SdfGridConfig, mesh_sdf_grid


def test_grid_interpolation_passes_gradcheck() -> None:
    grid = mesh_sdf_grid(trimesh.creation.box(extents=[0.06, 0.04, 0.08]))
    x = torch.tensor(
        [[0.011, -0.013, 0.017], [0.029, 0.004, -0.031]], dtype=torch.float64, requires_grad=True
    )
    assert torch.autograd.gradcheck(grid, (x,), eps=1e-7, atol=1e-5, fast_mode=True)


def test_sdf_cache_is_written_reused_and_rebuilt_when_corrupt(tmp_path: Path) -> None:
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=0.05)
    medium = SdfGridConfig(resolution=32)
    first = mesh_sdf_grid(sphere, medium, cache_dir=tmp_path)
    files = list(tmp_path.glob("sdf_*.npz"))
    assert len(files) == 1 and not list(tmp_path.glob(".sdf_*"))
    second = mesh_sdf_grid(sphere, medium, cache_dir=tmp_path)
    np.testing.assert_array_equal(first.values, second.values)
    coarse = mesh_sdf_grid(sphere, SdfGridConfig(resolution=16), cache_dir=tmp_path)
    assert coarse.values.shape == (16, 16, 16)
    assert len(list(tmp_path.glob("sdf_*.npz"))) == 2
    files[0].write_bytes(b"not an npz")
    third = mesh_sdf_grid(sphere, medium, cache_dir=tmp_path)
    np.testing.assert_array_equal(first.values, third.values)
    with np.load(files[0], allow_pickle=False) as data:
        assert data["values"].shape == (32, 32, 32)
