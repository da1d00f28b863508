"""Evaluation metrics of the paper ("Evaluation Metrics"): success rate, efficiency, diversity.

All functions accept numpy arrays, torch tensors or sequences and return Python floats. Empty input
gives NaN (no exception, no warning): a metric over no grasps is undefined, and NaN keeps a results
table honest where 0 would read as a measurement.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, NamedTuple, Union

import numpy as np
from jaxtyping import Bool, Float
from scipy.spatial.transform import Rotation

if TYPE_CHECKING:
    import torch

    ArrayLike = Union[np.ndarray, torch.Tensor]
else:
    ArrayLike = np.ndarray

__all__ = ["Diversity", "diversity", "mcnemar_exact", "seconds_per_grasp", "success_rate"]


class Diversity(NamedTuple):
    """Spread of a set of grasps (paper: standard deviation of T, R and Q)."""

    T_m: float
    """Palm position [m]: std of each coordinate of T, averaged over x, y, z."""
    R_rad: float
    """Palm orientation [rad]: std of each component of the rotation vector of R, averaged over the 3."""
    Q_rad: float
    """Joint values [rad] (prismatic joints in [m]): std of each joint, averaged over the D joints."""


def _as_numpy(x: ArrayLike | Sequence[float] | Sequence[bool], name: str) -> np.ndarray:
    if hasattr(x, "detach"):
        x = x.detach().cpu().numpy()  # type: ignore[union-attr]
    arr = np.asarray(x)
    if arr.dtype == object:
        raise ValueError(f"{name} is not a numeric array")
    return arr


def _finite(x: np.ndarray, name: str) -> np.ndarray:
    x = x.astype(np.float64)
    if not np.all(np.isfinite(x)):
        raise ValueError(f"{name} contains NaN or inf")
    return x


def success_rate(flags: Bool[ArrayLike, " B"] | Sequence[bool]) -> float:
    """Share of grasps that pass, in [0, 1].

    Args:
        flags: (B,) success flag of each grasp (bool, or 0/1).

    Returns:
        ``sum(flags) / B``; NaN when B = 0.
    """
    f = _as_numpy(flags, "flags")
    if f.ndim != 1:
        raise ValueError(f"flags must have shape (B,), got {f.shape}")
    if f.size == 0:
        return math.nan
    if f.dtype != np.bool_:
        f = _finite(f, "flags")
        if not np.all((f == 0) | (f == 1)):
            raise ValueError("flags must be booleans or 0/1")
    return float(np.mean(f.astype(np.float64)))


def seconds_per_grasp(total_wall_s: float, num_grasps: int) -> float:
    """Efficiency: wall time per grasp [s] (paper: time for 100 grasps / 100, simulation excluded).

    Args:
        total_wall_s: wall time [s] to produce ``num_grasps`` grasps (inference + force closure +
            optimisation).
        num_grasps: number of grasps produced.

    Returns:
        ``total_wall_s / num_grasps``; NaN when ``num_grasps == 0``.
    """
    if not (math.isfinite(total_wall_s) and total_wall_s >= 0.0):
        raise ValueError(f"total_wall_s must be finite and >= 0, got {total_wall_s}")
    if num_grasps < 0:
        raise ValueError(f"num_grasps must be >= 0, got {num_grasps}")
    if num_grasps == 0:
        return math.nan
    return float(total_wall_s) / num_grasps


def mcnemar_exact(only_a: int, only_b: int) -> float:
    """Exact two-sided McNemar test of a paired comparison of two methods on the same grasps.

    Only the discordant pairs count: ``only_a`` grasps succeeded with method A and failed with B,
    ``only_b`` the other way round. Under the hypothesis that both methods succeed equally often,
    each discordant pair goes either way with probability 1/2, so the p-value is the two-sided
    binomial test of ``only_a`` successes in ``only_a + only_b`` trials at 1/2 (as
    ``scipy.stats.binomtest(only_a, only_a + only_b).pvalue``)::

        p = min(1, 2 * sum_{i <= min(only_a, only_b)} C(n, i) / 2**n),   n = only_a + only_b

    Args:
        only_a: pairs where only A succeeded (>= 0).
        only_b: pairs where only B succeeded (>= 0).

    Returns:
        The p-value in [0, 1] (it underflows to 0 only beyond about 1000 one-sided pairs); 1.0
        when there is no discordant pair.
    """
    if only_a < 0 or only_b < 0:
        raise ValueError(f"counts must be >= 0, got {only_a} and {only_b}")
    n = only_a + only_b
    if n == 0:
        return 1.0
    tail = sum(math.comb(n, i) for i in range(min(only_a, only_b) + 1))
    return min(1.0, 2 * tail / 2**n)


def _mean_std(x: np.ndarray, ddof: int) -> float:
    """Mean over columns of the per-column std of (B, C) ``x``; NaN when B <= ddof."""
    if x.shape[0] <= ddof or x.shape[1] == 0:
        return math.nan
    return float(np.mean(np.std(x, axis=0, ddof=ddof)))


def diversity(
    palm_poses: Float[ArrayLike, "B 4 4"] | tuple[Float[ArrayLike, "B 3 3"], Float[ArrayLike, "B 3"]],
    q: Float[ArrayLike, "B D"],
    ddof: int = 0,
) -> Diversity:
    """Diversity of a set of grasps, usually the successful ones (paper: std of T, R and Q).

    With ``T_b`` the palm positions, ``r_b = log(R_b)`` the rotation vectors (axis times angle in
    [0, pi], ``scipy Rotation.as_rotvec``) and ``q_b`` the joint values::

        T_m   = mean_{c in xyz}   std_b T_b[c]
        R_rad = mean_{c in xyz}   std_b r_b[c]
        Q_rad = mean_{d < D}      std_b q_b[d]

    The paper does not say how a set of rotations gets one standard deviation; the rotation vector is
    our choice. It is measured in the frame the poses are expressed in (the object frame) and, like any
    chart, wraps at angle pi (two poses near a half-turn about the same axis can be far apart in it).

    Args:
        palm_poses: (B, 4, 4) palm poses ``T_object_palm`` [m], or a pair ``(R (B, 3, 3), T (B, 3))``.
        q: (B, D) joint values [rad] of the same grasps.
        ddof: delta degrees of freedom of the std: 0 (default, population std as ``numpy.std``) or 1
            (sample std as ``torch.std``).

    Returns:
        :class:`Diversity`; every field NaN when B = 0 (or B <= ddof).
    """
    if isinstance(palm_poses, tuple):
        if len(palm_poses) != 2:
            raise ValueError("palm_poses must be (B, 4, 4) or a pair (R (B, 3, 3), T (B, 3))")
        rot = _finite(_as_numpy(palm_poses[0], "R"), "R")
        pos = _finite(_as_numpy(palm_poses[1], "T"), "T")
    else:
        poses = _finite(_as_numpy(palm_poses, "palm_poses"), "palm_poses")
        if poses.ndim != 3 or poses.shape[1:] != (4, 4):
            raise ValueError(f"palm_poses must have shape (B, 4, 4), got {poses.shape}")
        rot, pos = poses[:, :3, :3], poses[:, :3, 3]
    if rot.ndim != 3 or rot.shape[1:] != (3, 3):
        raise ValueError(f"R must have shape (B, 3, 3), got {rot.shape}")
    num = rot.shape[0]
    if pos.shape != (num, 3):
        raise ValueError(f"T must have shape ({num}, 3), got {pos.shape}")
    qv = _finite(_as_numpy(q, "q"), "q")
    if qv.ndim != 2 or qv.shape[0] != num:
        raise ValueError(f"q must have shape ({num}, D), got {qv.shape}")
    if ddof not in (0, 1):
        raise ValueError(f"ddof must be 0 or 1, got {ddof}")
    if num <= ddof:
        return Diversity(math.nan, math.nan, math.nan)
    rotvec = Rotation.from_matrix(rot).as_rotvec()
    return Diversity(_mean_std(pos, ddof), _mean_std(rotvec, ddof), _mean_std(qv, ddof))
