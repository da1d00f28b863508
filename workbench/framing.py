"""Where the camera goes: a view of the hand and the object from the hand's grasping side, fitted
into the part of the canvas that the control panel leaves free.

Frames: every point and direction is in the scene's world frame (the object frame); the camera
follows viser's convention (see ``picking.py``). Screen sizes are in CSS pixels of the canvas.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

PANEL_PX = 400
"""CSS pixels covered on the right by viser's floating control panel at ``control_width``
"large" (24 em of 16 px, plus its margin)."""

FOV = np.radians(30.0)
"""Vertical field of view the framing sets [rad]: narrower than viser's 75°, so that a framed
hand is seen from farther away, with less perspective."""

UP = np.array([0.0, 0.0, 1.0])
"""The scene's up direction (``set_up_direction("+z")``)."""


@dataclass(frozen=True)
class Viewport:
    """The canvas a camera draws into, as the browser reports it: in pixels of its drawing
    buffer, which are CSS pixels times the device pixel ratio (viser lowers that ratio to 75 %
    while frames are slow)."""

    width: int
    """Canvas width [px]."""
    height: int
    """Canvas height [px]."""
    fov: float
    """Vertical field of view [rad]."""
    panel: int = PANEL_PX
    """CSS pixels on the right covered by the control panel (nothing is framed under it)."""
    margin: int = 32
    """CSS pixels kept free around the framed points."""

    @property
    def pixel_ratio(self) -> float:
        """Drawing-buffer pixels per CSS pixel, guessed (the browser does not report it): 2 on a
        canvas wider than 1600 pixels (a high-density screen), else 1. A wrong guess errs towards
        more room for the panel, except for a wide canvas on a screen of ratio above 2."""
        return 2.0 if self.width > 1600 else 1.0

    def free_bounds(self) -> tuple[float, float, float, float]:
        """(left, right, bottom, top) of the free part of the canvas as tangents of the angle from
        the optical axis (x right, y up)."""
        tan_y = float(np.tan(self.fov / 2.0))
        tan_x = tan_y * self.width / self.height
        panel = min(self.panel * self.pixel_ratio, self.width / 2)  # narrow: viser docks it below
        margin = self.margin * self.pixel_ratio
        x_left = -1.0 + 2.0 * margin / self.width
        x_right = 1.0 - 2.0 * (panel + margin) / self.width
        y = 1.0 - 2.0 * margin / self.height
        return x_left * tan_x, x_right * tan_x, -y * tan_y, y * tan_y


@dataclass(frozen=True)
class CameraPose:
    """A camera placement for viser's ``client.camera``."""

    position: np.ndarray
    """(3,) camera position [m]."""
    look_at: np.ndarray
    """(3,) the point it looks at and orbits about [m]."""


def camera_axes(direction: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(right, up, forward) of a camera looking along ``-direction`` (``direction`` points from
    the scene to the camera) with the scene's up direction kept up."""
    forward = -np.asarray(direction, dtype=np.float64)
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, UP)
    if np.linalg.norm(right) < 1e-6:  # looking straight down or up: any right will do
        right = np.cross(forward, [1.0, 0.0, 0.0])
    right /= np.linalg.norm(right)
    return right, np.cross(right, forward), forward


def fit_view(points: np.ndarray, direction: np.ndarray, viewport: Viewport) -> CameraPose:
    """The nearest camera looking along ``-direction`` that sees every point (P, 3) inside the
    free part of the canvas (a pinhole camera: each side of the free region is a plane through
    the camera, and the nearest camera touches the points with both planes of one axis)."""
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    right, up, forward = camera_axes(direction)
    pr, pu, pf = points @ right, points @ up, points @ forward
    left, rightmost, bottom, top = viewport.free_bounds()

    def axis(p: np.ndarray, lo: float, hi: float) -> tuple[float, float, float]:
        # Camera coordinates c (along the axis) and cf (along forward) with
        # lo <= (p - c) / (pf - cf) <= hi for every point: c - lo cf <= A and c - hi cf >= B.
        A, B = float(np.min(p - lo * pf)), float(np.max(p - hi * pf))
        return (A - B) / (hi - lo), A, B

    fx, Ax, Bx = axis(pr, left, rightmost)
    fy, Ay, By = axis(pu, bottom, top)
    cf = min(fx, fy, float(pf.min()) - 0.02)
    cr = 0.5 * ((Bx + rightmost * cf) + (Ax + left * cf))
    cu = 0.5 * ((By + top * cf) + (Ay + bottom * cf))
    position = cr * right + cu * up + cf * forward
    depth = float(np.median(pf)) - cf
    return CameraPose(position, position + depth * forward)


def _visible_share(
    direction: np.ndarray, points: np.ndarray, normals: np.ndarray, occluders: np.ndarray, cell: float
) -> float:
    """Share of ``points`` (P, 3) that face a distant camera along ``direction`` and that no
    ``occluders`` point (Q, 3) hides (a z-buffer of ``cell``-sized squares, orthographic: the
    camera is a few scene sizes away)."""
    right, up, _ = camera_axes(direction)
    facing = normals @ direction > 0.0
    if not len(occluders):
        return float(facing.mean())
    grid = np.concatenate([occluders, points]) @ np.stack([right, up], axis=1)
    origin = grid.min(axis=0)
    cells = np.floor((grid - origin) / cell).astype(np.int64)
    width = int(cells[:, 0].max()) + 1
    flat = cells[:, 0] + width * cells[:, 1]
    occ_flat, pt_flat = flat[: len(occluders)], flat[len(occluders) :]
    nearest = np.full(int(flat.max()) + 1, -np.inf)
    np.maximum.at(nearest, occ_flat, occluders @ direction)
    hidden = nearest[pt_flat] > points @ direction + cell
    return float((facing & ~hidden).mean())


def grasp_view_direction(
    palm_normal: np.ndarray,
    hand_points: np.ndarray,
    hand_normals: np.ndarray,
    object_points: np.ndarray,
    elevations: tuple[float, ...] = (0.35, 0.7),
    turns: int = 12,
) -> np.ndarray:
    """Unit direction from the scene to the camera: from the grasping side of the hand (the side
    its ``palm_normal`` points to), the one of a ring of views around the normal from which the
    most hand points (P, 3) face the camera unhidden by the object's points (Q, 3); a view from
    below the object costs a little, so that of two similar views the one from above wins.

    ``elevations`` [rad] are the angles between the view and the palm plane that are tried."""
    n = np.asarray(palm_normal, dtype=np.float64)
    n /= np.linalg.norm(n)
    e1 = np.cross(n, UP if abs(n @ UP) < 0.9 else np.array([1.0, 0.0, 0.0]))
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(n, e1)
    span = np.ptp(np.concatenate([hand_points, object_points]), axis=0).max()
    best, best_score = n, -np.inf
    for elevation in elevations:
        for k in range(turns):
            phi = 2.0 * np.pi * k / turns
            v = np.sin(elevation) * n + np.cos(elevation) * (np.cos(phi) * e1 + np.sin(phi) * e2)
            if abs(v @ UP) > 0.9:  # the orbit controls keep +z up: no view along it
                continue
            score = _visible_share(v, hand_points, hand_normals, object_points, span / 40.0)
            score -= 0.3 * max(0.0, -float(v @ UP))
            if score > best_score + 1e-9:
                best, best_score = v, score
    return best / np.linalg.norm(best)


def in_front(
    points: np.ndarray, camera: np.ndarray, centre: np.ndarray, radius: float, near: float = 0.05
) -> tuple[np.ndarray, float]:
    """``points`` (P, 3) slid along their lines of sight towards the ``camera`` (3,) until they are
    in front of the sphere (``centre``, ``radius`` [m]) that holds the scene, and the factor by
    which that shrinks their distance to the camera (the mean over the points).

    A point keeps its place on the screen, so markers drawn there read as drawn on top of the
    scene: viser's point clouds are always depth tested. Their size [m] times the factor keeps
    their size on the screen."""
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    camera = np.asarray(camera, dtype=np.float64)
    if not len(points):
        return points, 1.0
    rays = points - camera
    distance = np.linalg.norm(rays, axis=1)
    front = max(float(np.linalg.norm(np.asarray(centre) - camera)) - radius, near)
    factor = np.minimum(front / np.maximum(distance, 1e-9), 1.0)
    return camera + factor[:, None] * rays, float(factor.mean())
