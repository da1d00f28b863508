"""Evaluation metrics on hand-made inputs with known values."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from goag.eval.metrics import Diversity, diversity, mcnemar_exact, seconds_per_grasp, success_rate


def _poses(rot: np.ndarray, pos: np.ndarray) -> np.ndarray:
    poses = np.tile(np.eye(4), (len(pos), 1, 1))
    poses[:, :3, :3] = rot
    poses[:, :3, 3] = pos
    return poses


def test_success_rate() -> None:
    assert success_rate([True, False, True, True]) == 0.75
    assert success_rate(np.array([1, 0, 0, 0])) == 0.25
    assert success_rate(torch.tensor([True, True])) == 1.0
    assert math.isnan(success_rate([]))
    with pytest.raises(ValueError, match="0/1"):
        success_rate([0.5, 1.0])
    with pytest.raises(ValueError, match="shape"):
        success_rate(np.ones((2, 2), dtype=bool))


def test_seconds_per_grasp() -> None:
    assert seconds_per_grasp(18.0, 100) == pytest.approx(0.18)
    assert math.isnan(seconds_per_grasp(3.0, 0))
    with pytest.raises(ValueError):
        seconds_per_grasp(-1.0, 10)
    with pytest.raises(ValueError):
        seconds_per_grasp(1.0, -1)


def test_diversity_known_values() -> None:
    """T: x in {0, 0.02}, y = z = 0 -> per-axis std (0.01, 0, 0), mean 0.01/3.
    R: rotations about z by 0 and 0.6 rad -> rotvec z in {0, 0.6}: std (0, 0, 0.3), mean 0.1.
    Q: joint 0 in {0, 1}, joint 1 in {2, 2} -> std (0.5, 0), mean 0.25."""
    rot = Rotation.from_rotvec([[0, 0, 0], [0, 0, 0.6]]).as_matrix()
    pos = np.array([[0.0, 0, 0], [0.02, 0, 0]])
    q = np.array([[0.0, 2.0], [1.0, 2.0]])
    expected = Diversity(0.01 / 3, 0.1, 0.25)
    for result in (diversity(_poses(rot, pos), q), diversity((rot, pos), q)):
        assert isinstance(result, Diversity)
        np.testing.assert_allclose(result, expected, atol=1e-12)
    torch_result = diversity((torch.as_tensor(rot), torch.as_tensor(pos)), torch.as_tensor(q))
    np.testing.assert_allclose(torch_result, expected, atol=1e-12)
    # ddof = 1 (sample std) multiplies every field by sqrt(B / (B - 1)) = sqrt(2).
    np.testing.assert_allclose(
        diversity((rot, pos), q, ddof=1), np.array(expected) * math.sqrt(2), atol=1e-12
    )


def test_diversity_identical_grasps_is_zero() -> None:
    poses = _poses(Rotation.from_rotvec([0.3, -0.2, 1.0]).as_matrix()[None].repeat(5, 0), np.ones((5, 3)))
    np.testing.assert_allclose(diversity(poses, np.full((5, 4), 0.7)), 0.0, atol=1e-12)


def test_diversity_empty_is_nan() -> None:
    result = diversity(np.zeros((0, 4, 4)), np.zeros((0, 16)))
    assert all(math.isnan(v) for v in result)
    assert all(
        math.isnan(v) for v in diversity(_poses(np.eye(3)[None], np.zeros((1, 3))), np.zeros((1, 2)), ddof=1)
    )


def test_diversity_bad_inputs() -> None:
    with pytest.raises(ValueError, match="palm_poses"):
        diversity(np.zeros((3, 3, 3)), np.zeros((3, 2)))
    with pytest.raises(ValueError, match="q"):
        diversity(_poses(np.eye(3)[None].repeat(2, 0), np.zeros((2, 3))), np.zeros((3, 2)))
    with pytest.raises(ValueError, match="NaN"):
        diversity(_poses(np.eye(3)[None].repeat(2, 0), np.full((2, 3), np.nan)), np.zeros((2, 2)))
    with pytest.raises(ValueError, match="T"):
        diversity((np.eye(3)[None].repeat(2, 0), np.zeros((3, 3))), np.zeros((2, 2)))


def test_mcnemar_exact_is_the_two_sided_binomial_test() -> None:
    from scipy.stats import binomtest

    for only_a, only_b in [(0, 1), (1, 0), (4, 3), (8, 0), (3, 17), (25, 25), (120, 80)]:
        expected = binomtest(only_a, only_a + only_b).pvalue
        assert mcnemar_exact(only_a, only_b) == pytest.approx(expected, rel=1e-12)
    assert mcnemar_exact(8, 0) == pytest.approx(2 * 0.5**8)
    assert mcnemar_exact(0, 0) == 1.0 and mcnemar_exact(5, 5) == 1.0
    assert mcnemar_exact(3, 9) == mcnemar_exact(9, 3)
    with pytest.raises(ValueError, match=">= 0"):
        mcnemar_exact(-1, 2)
