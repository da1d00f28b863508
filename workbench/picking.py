"""Picking handprint points in the 3D view: by a click ray or by a screen rectangle.

Frames: points, normals and rays are in the world frame of the scene (the object frame). The
camera follows viser's convention, OpenCV-like: ``P_world = R @ p_camera + t`` with ``R`` from the
camera's ``wxyz`` and ``t`` its position, +z forward, +x right, +y down; screen coordinates are in
[0, 1] with (0, 0) the upper-left corner.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import viser.transforms as vtf


@dataclass(frozen=True)
class CameraView:
    """What a client's camera sees (copied from ``client.camera``)."""

    wxyz: np.ndarray
    """(4,) orientation of the camera in the world."""
    position: np.ndarray
    """(3,) camera position in the world [m]."""
    fov: float
    """Vertical field of view [rad]."""
    aspect: float
    """Canvas width / height."""


def pick_on_ray(
    points: np.ndarray,
    origin: np.ndarray,
    direction: np.ndarray,
    radius: float,
    normals: np.ndarray | None = None,
) -> int | None:
    """Index of the point a click ray hits, or None.

    Among the points (P, 3) within ``radius`` [m] of the ray (in front of its origin) — and, with
    ``normals`` (P, 3), facing the ray — the nearest to the origin along the ray; None if no point
    is that close.
    """
    points = np.asarray(points, dtype=np.float64)
    origin = np.asarray(origin, dtype=np.float64)
    direction = np.asarray(direction, dtype=np.float64)
    direction = direction / np.linalg.norm(direction)
    rel = points - origin
    along = rel @ direction
    off = np.linalg.norm(rel - along[:, None] * direction, axis=1)
    ok = (along > 0) & (off <= radius)
    if normals is not None:
        ok &= np.asarray(normals, dtype=np.float64) @ direction < 0
    if not ok.any():
        return None
    candidates = np.flatnonzero(ok)
    return int(candidates[np.argmin(along[candidates])])


def project_to_screen(points: np.ndarray, camera: CameraView) -> tuple[np.ndarray, np.ndarray]:
    """World points (P, 3) → screen coordinates (P, 2) in [0, 1] and their depth (P,) [m]
    (negative behind the camera)."""
    T_world_camera = vtf.SE3.from_rotation_and_translation(vtf.SO3(np.asarray(camera.wxyz)), camera.position)
    p = T_world_camera.inverse().apply(np.asarray(points, dtype=np.float64))
    depth = p[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        xy = p[:, :2] / depth[:, None]
    xy = xy / np.tan(camera.fov / 2.0)
    xy[:, 0] /= camera.aspect
    return (1.0 + xy) / 2.0, depth


def select_in_rect(
    points: np.ndarray,
    camera: CameraView,
    screen_min: tuple[float, float],
    screen_max: tuple[float, float],
    normals: np.ndarray | None = None,
) -> np.ndarray:
    """Indices of the points (P, 3) in front of the camera whose projection falls in the screen
    rectangle; with ``normals`` (P, 3), only the points that face the camera (so a box drawn over
    the hand's front does not also grab its back)."""
    uv, depth = project_to_screen(points, camera)
    lo, hi = np.minimum(screen_min, screen_max), np.maximum(screen_min, screen_max)
    inside = (depth > 0) & np.all((uv >= lo) & (uv <= hi), axis=1)
    if normals is not None:
        to_camera = np.asarray(camera.position, dtype=np.float64) - np.asarray(points, dtype=np.float64)
        inside &= np.einsum("ij,ij->i", np.asarray(normals, dtype=np.float64), to_camera) > 0
    return np.flatnonzero(inside)
