"""Palm poses around an object: sampled on its dilated convex hull, built from an approach, or imposed.

Frames. The **object frame** is the frame of the `GraspObject` (its points, mesh and SDF). The **palm
frame** is the gripper's canonical frame (the frame the networks and the handprint live in). A palm
pose is ``T_object_palm`` (4, 4): it maps palm-frame coordinates to object-frame coordinates, so its
rotation columns are the palm axes seen from the object and its translation is the palm origin in the
object frame [m]. The object is brought into the palm frame with ``T_palm_object = T_object_palm^-1``.

``palm_normal`` (3,) is the direction, in the palm frame, in which the palm faces (the gripper's
`palm_normal`). A pose "approaches along" ``a`` (object frame) when ``R @ palm_normal == a``. The roll
is the rotation about ``a`` (right-hand rule) applied after the smallest rotation that takes
``palm_normal`` onto ``a``; roll 0 is that smallest rotation. The palm origin is placed at the sampled
point itself, or, given the gripper's ``palm_center``, that palm-frame point is (`on_palm_center`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import torch
import trimesh
from pytorch_kinematics.transforms import axis_and_angle_to_matrix_33

from ..errors import GoagError
from .objects import GraspObject

DEFAULT_HULL_DILATION = 1.0
"""The pose-sampling hull: the object's raw convex hull, as the authors' release samples it (the
paper states 110 %). With ``palm_center`` at the finger roots, the raw hull puts the object where the
fingers close; on the demo objects it raised strict success for GOAG and random contacts alike, on
the Allegro and Barrett hands and under both physics protocols (docs/results/prior_factors.md)."""


class PalmPoseError(GoagError):
    """A palm pose (or a batch of them) is not a valid rigid transform; the message says why."""


def sample_palm_poses(
    obj: GraspObject,
    n: int,
    *,
    palm_normal: np.ndarray | torch.Tensor,
    dilation: float = DEFAULT_HULL_DILATION,
    seed: int = 0,
    roll: float | np.ndarray | torch.Tensor | None = None,
    palm_center: Sequence[float] | None = None,
) -> torch.Tensor:
    """Palm poses T_object_palm (n, 4, 4) float32 around ``obj``, as in the paper's pose sampling.

    Positions are uniform by area on the object's convex hull scaled by ``dilation`` about the hull's
    centroid (its centre of volume; the vertex mean for a flat hull). The palm faces against the hull's
    outward face normal there (``R @ palm_normal == -n_hull``). The roll about that axis is uniform in
    [0, 2 pi) unless ``roll`` [rad] is given (a scalar or (n,)). Deterministic for a ``seed``.

    Args:
        obj: the object, in its own frame.
        n: number of poses (>= 0).
        palm_normal: (3,) palm-facing direction in the palm frame (need not be unit).
        dilation: hull scale factor about its centroid (> 0; 1.0 in the release, 1.1 in the paper).
        seed: seed of the positions and rolls.
        roll: fixed roll angle(s) [rad]; None draws them uniformly.
        palm_center: (3,) the palm-frame point [m] put on the hull (the gripper's ``palm_center``,
            `on_palm_center`); None: the palm origin.
    """
    if n < 0:
        raise ValueError(f"n must be >= 0, got {n}")
    if not math.isfinite(dilation) or dilation <= 0:
        raise ValueError(f"dilation must be a positive number, got {dilation}")
    hull = obj.convex_hull
    vertices = np.asarray(hull.vertices, dtype=np.float64)
    diagonal = float(np.linalg.norm(np.ptp(vertices, axis=0)))
    with np.errstate(divide="ignore", invalid="ignore"):  # trimesh divides by a flat hull's zero volume
        flat = hull.volume <= 1e-6 * diagonal**3
    centroid = vertices.mean(axis=0) if flat else np.asarray(hull.center_mass, dtype=np.float64)
    dilated = trimesh.Trimesh(centroid + dilation * (vertices - centroid), hull.faces, process=False)
    areas = dilated.area_faces
    if not np.isfinite(areas.sum()) or areas.sum() <= 0:
        raise ValueError(f"{obj.name}: the convex hull has no area; cannot sample palm poses")

    rng = np.random.default_rng(seed)
    face = rng.choice(len(areas), size=n, p=areas / areas.sum())
    u, v = rng.random(n), rng.random(n)
    flip = u + v > 1
    u[flip], v[flip] = 1 - u[flip], 1 - v[flip]
    triangles = dilated.triangles[face]
    positions = triangles[:, 0] + u[:, None] * (triangles[:, 1] - triangles[:, 0])
    positions += v[:, None] * (triangles[:, 2] - triangles[:, 0])
    approach = -dilated.face_normals[face]
    rolls = rng.uniform(0.0, 2 * math.pi, n) if roll is None else _broadcast_roll(roll, n)
    poses = palm_pose_from(
        torch.from_numpy(positions),
        torch.from_numpy(approach),
        torch.from_numpy(rolls),
        palm_normal=palm_normal,
    ).to(torch.float32)
    return poses if palm_center is None else on_palm_center(poses, palm_center)


def on_palm_center(T_object_palm: torch.Tensor, palm_center: Sequence[float]) -> torch.Tensor:
    """Palm poses (..., 4, 4) that put the palm-frame point ``palm_center`` (3,) [m] where the poses
    ``T_object_palm`` put the palm origin: ``T_object_palm @ [I | −palm_center]``, rotations unchanged
    (the planner's and the workbench's pose sampling)."""
    offset = torch.eye(4, dtype=T_object_palm.dtype)
    offset[:3, 3] = -torch.tensor(palm_center, dtype=T_object_palm.dtype)
    return T_object_palm @ offset.to(T_object_palm.device)


def palm_pose_from(
    position: np.ndarray | torch.Tensor,
    approach: np.ndarray | torch.Tensor,
    roll: float | np.ndarray | torch.Tensor = 0.0,
    *,
    palm_normal: np.ndarray | torch.Tensor,
) -> torch.Tensor:
    """The palm pose T_object_palm (..., 4, 4) with its origin at ``position`` facing along ``approach``.

    Args:
        position: (..., 3) palm origin in the object frame [m].
        approach: (..., 3) direction the palm faces, in the object frame (need not be unit).
        roll: (...) or scalar rotation about ``approach`` [rad], after the smallest rotation taking
            ``palm_normal`` onto ``approach``.
        palm_normal: (3,) palm-facing direction in the palm frame.

    Returns float64 if ``position`` is float64, else float32; differentiable in its tensor inputs.
    """
    position = torch.as_tensor(position)
    dtype = torch.float64 if position.dtype == torch.float64 else torch.float32
    position = position.to(dtype)
    approach = torch.as_tensor(approach, dtype=dtype, device=position.device)
    roll = torch.as_tensor(roll, dtype=dtype, device=position.device)
    palm = torch.as_tensor(palm_normal, dtype=dtype, device=position.device)
    if position.shape[-1:] != (3,) or approach.shape[-1:] != (3,) or palm.shape != (3,):
        raise ValueError(
            f"expected position (..., 3), approach (..., 3), palm_normal (3,); got {tuple(position.shape)}, "
            f"{tuple(approach.shape)}, {tuple(palm.shape)}"
        )
    approach_norm = torch.linalg.vector_norm(approach, dim=-1, keepdim=True)
    if bool((approach_norm < 1e-9).any()) or float(torch.linalg.vector_norm(palm)) < 1e-9:
        raise ValueError("approach and palm_normal must be non-zero vectors")
    # numpy's rule, as torch.broadcast_shapes (whose first call imports sympy, about 0.8 s)
    batch = tuple(
        np.broadcast_shapes(tuple(position.shape[:-1]), tuple(approach.shape[:-1]), tuple(roll.shape))
    )
    a = (approach / approach_norm).expand(*batch, 3)
    p = (palm / torch.linalg.vector_norm(palm)).expand(*batch, 3)
    rotation = axis_and_angle_to_matrix_33(a, roll.expand(batch)) @ _align(p, a)
    pose = torch.zeros(*batch, 4, 4, dtype=dtype, device=position.device)
    pose[..., :3, :3] = rotation
    pose[..., :3, 3] = position.expand(*batch, 3)
    pose[..., 3, 3] = 1.0
    return pose


def validate_palm_poses(T: np.ndarray | torch.Tensor, *, atol: float = 1e-4) -> torch.Tensor:
    """User-imposed palm poses T_object_palm, checked: (4, 4) or (n, 4, 4) -> (n, 4, 4) float32.

    Checks the shape, that every entry is finite, that the last row is [0, 0, 0, 1] and that each
    rotation is orthonormal (``|R^T R - I| <= atol``) with determinant +1; raises `PalmPoseError` naming
    the first offending pose otherwise.
    """
    poses = torch.as_tensor(T).detach()
    if poses.ndim == 2:
        poses = poses[None]
    if poses.ndim != 3 or poses.shape[1:] != (4, 4):
        raise PalmPoseError(
            f"palm poses must have shape (4, 4) or (n, 4, 4), got {tuple(torch.as_tensor(T).shape)}"
        )
    if not (poses.is_floating_point() or poses.dtype in (torch.int32, torch.int64)):
        raise PalmPoseError(f"palm poses must be real numbers, got dtype {poses.dtype}")
    poses = poses.to(torch.float64)
    _first_bad(~torch.isfinite(poses).flatten(1).all(dim=1), "has NaN or infinite entries")
    bottom = torch.tensor([0.0, 0.0, 0.0, 1.0], dtype=torch.float64, device=poses.device)
    _first_bad((poses[:, 3] - bottom).abs().amax(dim=1) > atol, "last row is not [0, 0, 0, 1]")
    rotation = poses[:, :3, :3]
    identity = torch.eye(3, dtype=torch.float64, device=poses.device)
    error = (rotation.transpose(1, 2) @ rotation - identity).abs().flatten(1).amax(dim=1)
    _first_bad(error > atol, f"rotation is not orthonormal (|R^T R - I| > {atol})")
    _first_bad(torch.linalg.det(rotation) < 0, "rotation has determinant -1 (a reflection)")
    return poses.to(torch.float32)


def _first_bad(bad: torch.Tensor, what: str) -> None:
    if bool(bad.any()):
        index = int(torch.nonzero(bad)[0])
        raise PalmPoseError(f"palm pose {index} {what} ({int(bad.sum())} of {len(bad)} poses affected)")


def _broadcast_roll(roll: float | np.ndarray | torch.Tensor, n: int) -> np.ndarray:
    values = np.asarray(roll.detach().cpu() if isinstance(roll, torch.Tensor) else roll, dtype=np.float64)
    if values.ndim == 0:
        return np.full(n, float(values))
    if values.shape != (n,):
        raise ValueError(f"roll must be a scalar or have shape ({n},), got {values.shape}")
    return values


def _align(source: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Smallest rotations (..., 3, 3) taking unit vectors ``source`` onto unit vectors ``target``.

    Opposite vectors turn by pi about an axis perpendicular to ``source`` (the cross product with the
    coordinate axis least aligned with it).
    """
    cross = torch.linalg.cross(source, target)
    sin = torch.linalg.vector_norm(cross, dim=-1)
    cos = (source * target).sum(-1)
    helper = torch.zeros_like(source)
    helper.scatter_(-1, source.abs().argmin(dim=-1, keepdim=True), 1.0)
    perpendicular = torch.linalg.cross(source, helper)
    perpendicular = perpendicular / torch.linalg.vector_norm(perpendicular, dim=-1, keepdim=True)
    degenerate = (sin < 1e-9)[..., None]
    axis = torch.where(degenerate, perpendicular, cross / sin.clamp(min=1e-12)[..., None])
    return axis_and_angle_to_matrix_33(axis, torch.atan2(sin, cos))
