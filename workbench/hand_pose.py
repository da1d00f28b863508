"""The hand in a tab's scene: the gripper at its shown joint values, placed by the palm pose in
the object frame, and how far the palm is from the object.

Frames: the scene's world frame is the **object frame**; ``T_object_palm`` places the palm (and
everything that lives in the palm frame: links, handprint, basis points, contacts) in it."""

from __future__ import annotations

import numpy as np
import torch

from goag.hand.gripper import Gripper

from .errors import WorkbenchError
from .object_source import ObjectSource

PALM_CLEARANCE = 0.001
"""How far outside the object "Back the palm out" leaves the palm link [m]."""


def _rigid_from(wxyz: np.ndarray, position: np.ndarray) -> np.ndarray:
    import viser.transforms as vtf

    return vtf.SE3.from_rotation_and_translation(vtf.SO3(np.asarray(wxyz)), np.asarray(position)).as_matrix()


class HandPose:
    """A gripper's shown joint values ``q`` and palm pose ``T_object_palm``, as numpy arrays, with
    the gripper's kinematics at them; the object it is measured against is ``objects``'s."""

    def __init__(self, gripper: Gripper, objects: ObjectSource) -> None:
        self.gripper = gripper
        self.objects = objects
        self.q = self.open_q
        """(D,) the shown joint values [rad or m]."""
        self.T_object_palm = np.eye(4)
        """(4, 4) the palm pose in the object frame."""

    @property
    def joint_names(self) -> list[str]:
        return list(self.gripper.joint_names)

    @property
    def limits(self) -> tuple[np.ndarray, np.ndarray]:
        """(D,) lower and upper joint limits."""
        return (
            self.gripper.lower.detach().cpu().numpy().astype(np.float64),
            self.gripper.upper.detach().cpu().numpy().astype(np.float64),
        )

    @property
    def open_q(self) -> np.ndarray:
        """(D,) the gripper's open joint values."""
        return self.gripper.open_q.detach().cpu().numpy().astype(np.float64)

    @property
    def link_labels(self) -> np.ndarray:
        """(N,) link label of each handprint point."""
        return self.gripper.handprint.link_index.cpu().numpy()

    def set_q(self, q: np.ndarray) -> None:
        """Set the shown joint values (clipped to the limits)."""
        q = np.asarray(q, dtype=np.float64).reshape(-1)
        if q.shape != (self.gripper.num_joints,):
            raise WorkbenchError(f"expected {self.gripper.num_joints} joint values, got {q.shape[0]}")
        lo, hi = self.limits
        self.q = np.clip(q, lo, hi)

    def open_hand(self) -> None:
        self.set_q(self.open_q)

    def set_palm_pose(self, wxyz: np.ndarray, position: np.ndarray) -> None:
        """The palm pose from a gizmo: orientation ``wxyz`` and position [m] in the object frame."""
        self.T_object_palm = _rigid_from(wxyz, position)

    # The hand at some joint values ----------------------------------------------------------------

    def link_poses(self, q: np.ndarray | None = None) -> np.ndarray:
        """(L, 4, 4) T_palm_link at ``q`` (default: the shown joint values)."""
        q = self.q if q is None else q
        with torch.no_grad():
            poses = self.gripper.link_poses(torch.as_tensor(q, dtype=torch.float32)[None])
        return poses[0].cpu().numpy().astype(np.float64)

    def handprint(self, q: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Handprint at ``q`` (default: the shown joint values) in the palm frame: points (N, 3),
        normals (N, 3)."""
        q = self.q if q is None else q
        with torch.no_grad():
            pts, nrm = self.gripper.handprint_at(torch.as_tensor(q, dtype=torch.float32)[None])
        return pts[0].cpu().numpy(), nrm[0].cpu().numpy()

    def handprint_in_world(self, q: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Handprint at ``q`` in the object (world) frame: points (N, 3), normals (N, 3)."""
        pts, nrm = self.handprint(q)
        R, t = self.T_object_palm[:3, :3], self.T_object_palm[:3, 3]
        return pts @ R.T + t, nrm @ R.T

    def hand_surface_in_world(self, q: np.ndarray | None = None) -> np.ndarray:
        """(S, 3) surface samples of every link at ``q`` (default: the shown joint values) in the
        object (world) frame."""
        q = self.q if q is None else q
        with torch.no_grad():
            pts, _ = self.gripper.surface_at(torch.as_tensor(q, dtype=torch.float32)[None])
        R, t = self.T_object_palm[:3, :3], self.T_object_palm[:3, 3]
        return pts[0].cpu().numpy().astype(np.float64) @ R.T + t

    # The palm and the object --------------------------------------------------------------------

    def _palm_points(self) -> np.ndarray:
        """(P, 3) the palm link's surface and handprint samples in the palm frame (none when the
        palm link carries no geometry)."""
        g = self.gripper
        if g.palm_link not in g.link_names:
            return np.zeros((0, 3))
        palm = g.link_index(g.palm_link)
        q = torch.as_tensor(self.q, dtype=torch.float32)[None]
        with torch.no_grad():
            parts = [
                posed(q)[0][0][template.link_index == palm]
                for posed, template in ((g.surface_at, g.surface), (g.handprint_at, g.handprint))
            ]
        return torch.cat(parts).cpu().numpy().astype(np.float64)

    def palm_clearance(self, T_object_palm: np.ndarray | None = None) -> float:
        """The object's least signed distance over the palm link's surface and handprint samples at
        the palm pose [m]: negative when the palm is inside the object (inf without palm geometry).

        The optimiser moves the fingers only, so a palm inside the object stays there: the
        penetration energy is flat in the joints and the hand does not close."""
        points = self._palm_points()
        if not len(points):
            return float("inf")
        T = self.T_object_palm if T_object_palm is None else T_object_palm
        x = torch.as_tensor(points @ T[:3, :3].T + T[:3, 3], dtype=torch.float32)
        with torch.no_grad():
            return float(self.objects.obj.signed_distance(x).min())

    def palm_penetration(self) -> float:
        """How deep the palm link is inside the object [m] (0 when it is clear)."""
        return max(0.0, -self.palm_clearance())

    def back_palm_out(self, clearance: float = PALM_CLEARANCE) -> float:
        """Move the palm back along its normal until the palm link is ``clearance`` outside the
        object; returns the distance moved [m] (0 when it was clear already)."""
        T = self.T_object_palm.copy()
        back = -(T[:3, :3] @ self.gripper.palm_normal)
        moved = 0.0
        for _ in range(100):
            gap = self.palm_clearance(T)
            if gap >= clearance:
                break
            # The signed distance grows by at most the distance moved: never overshoots by more
            # than the tolerance, and converges in a few steps.
            step = clearance - gap + 1e-5
            T[:3, 3] += step * back
            moved += step
        else:
            raise WorkbenchError("the palm could not be backed out of the object along its normal")
        if moved > 0:
            self.T_object_palm = T
        return moved
