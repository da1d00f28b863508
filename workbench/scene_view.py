"""Scene drawing of a workbench tab: the object, the hand's links, handprint, basis points, predicted
contact field and contacts, all under the ``/palm`` gizmo, and the camera."""

from __future__ import annotations

import time

import numpy as np
import viser

from . import colors
from .view_base import ViewBase, _palm_warning, _pose


class SceneView(ViewBase):
    """The tab's 3D scene: what is drawn where, and the palm gizmo."""

    def _build_scene(self) -> None:
        self.palm = self.scene.add_transform_controls(
            "/palm", scale=0.08, line_width=3.0, depth_test=False, opacity=0.8
        )
        self.palm.on_update(self._on_palm_drag)
        self.handprint_pc = None
        self.basis_pc = None
        self.field_pc = None
        self.contacts_pc = None
        self.object_handle = None
        self._draw_all()

    def _draw_all(self) -> None:
        with self.client.atomic():
            self._place_palm()
            self._draw_object()
            self._draw_links()
            self._draw_handprint()
            self._draw_basis()
            self._draw_prediction()
            self._show_taxonomy()
            self._show_object_info()
            self._show_planner()

    def _frame_camera(self) -> None:
        """Look at the middle of the object and the palm from a three-quarter view."""
        target = 0.5 * self.session.T_object_palm[:3, 3]
        distance = 1.6 * float(np.linalg.norm(self.session.obj.extent)) + 0.12
        self.client.camera.up_direction = (0.0, 0.0, 1.0)
        self.client.camera.position = tuple(target + distance * np.array([0.6, -0.6, 0.5]))
        self.client.camera.look_at = tuple(target)

    def _face_palm(self) -> None:
        """Look at the hand from its grasping side, where the handprint points face the camera."""
        normal = self.session.T_object_palm[:3, :3] @ self.session.gripper.palm_normal
        points, _ = self.session.handprint_in_world()
        target = np.median(points, axis=0)
        distance = 2.5 * float(np.linalg.norm(points - target, axis=1).max()) + 0.05
        tilt = [0.0, 0.0, 0.15] if abs(normal[2]) < 0.95 else [0.15, 0.0, 0.0]
        view = normal + np.array(tilt)  # a little off the normal, never straight along "up"
        with self.client.atomic():
            self.client.camera.up_direction = (0.0, 0.0, 1.0)
            self.client.camera.position = tuple(target + distance * view / np.linalg.norm(view))
            self.client.camera.look_at = tuple(target)
        self.status("camera on the grasping side of the hand")

    def _place_palm(self) -> None:
        wxyz, position = _pose(self.session.T_object_palm)
        self.palm.wxyz, self.palm.position = wxyz, position
        self._show_palm_clearance()

    def _show_palm_clearance(self) -> float:
        """Say how far the palm is from the object, and warn when it is inside; returns the depth
        inside [m] (0 when clear)."""
        gap = self.session.palm_clearance()
        depth = max(0.0, -gap)
        with self.client.atomic():
            if depth > 0:
                self.palm_md.content = f"⚠️ {_palm_warning(depth)}"
            elif np.isfinite(gap):
                self.palm_md.content = f"Palm {1000 * gap:.1f} mm clear of the object."
            else:
                self.palm_md.content = ""
            self.back_out_button.visible = depth > 0
        return depth

    def _draw_object(self) -> None:
        obj = self.session.obj
        if self.object_handle is not None:
            self.object_handle.remove()
        visible = bool(self.show_object.value)
        if obj.mesh is not None:
            opacity = float(self.object_opacity.value)
            self.object_handle = self.scene.add_mesh_simple(
                "/object",
                np.asarray(obj.mesh.vertices, dtype=np.float32),
                np.asarray(obj.mesh.faces, dtype=np.uint32),
                color=colors.OBJECT,
                opacity=None if opacity >= 1.0 else opacity,
                visible=visible,
            )
        else:
            self.object_handle = self.scene.add_point_cloud(
                "/object", obj.points, colors.OBJECT, point_size=0.003, point_shape="circle", visible=visible
            )

    def _draw_links(self) -> None:
        for handle in self._link_handles:
            handle.remove()
        g = self.session.gripper
        palette = colors.link_colors(len(g.link_names))
        poses = self.session.link_poses()
        self._link_handles = []
        for i, name in enumerate(g.link_names):
            mesh = g.link_meshes[name]
            wxyz, position = _pose(poses[i])
            colour = (0.55 * palette[i] + 0.45 * 235).astype(np.uint8)  # the link colour, paler
            self._link_handles.append(
                self.scene.add_mesh_simple(
                    f"/palm/links/{i}",
                    np.asarray(mesh.vertices, dtype=np.float32),
                    np.asarray(mesh.faces, dtype=np.uint32),
                    color=colour,
                    wxyz=wxyz,
                    position=position,
                )
            )
        self._style_hand()

    def _style_hand(self) -> None:
        opacity = float(self.hand_opacity.value)
        for handle in self._link_handles:
            handle.visible = bool(self.show_hand.value)
            handle.opacity = None if opacity >= 1.0 else opacity

    def _pose_links(self, q: np.ndarray | None = None) -> None:
        poses = self.session.link_poses(q)
        with self.client.atomic():
            for handle, T in zip(self._link_handles, poses, strict=True):
                handle.wxyz, handle.position = _pose(T)

    def _draw_handprint(self) -> None:
        s = self.session
        points, _ = s.handprint()
        if self._taxonomy_view or self.colouring.value == "grasp type":
            rgb = colors.taxonomy_colors(s.type_mask(), s.region_mask(), s.examples, s.selection)
        else:
            rgb = colors.labels_to_colors(s.link_labels, len(s.gripper.link_names))
            rgb[s.selection] = colors.SELECTED
        self.handprint_pc = self.scene.add_point_cloud(
            "/palm/handprint",
            points.astype(np.float32),
            rgb,
            point_size=0.0035,
            point_shape="circle",
            precision="float32",
            visible=bool(self.show_handprint.value),
        )

    def _draw_basis(self) -> None:
        if not self.show_basis.value:
            if self.basis_pc is not None:
                self.basis_pc.visible = False
            return
        basis = self.session.basis()
        self.basis_pc = self.scene.add_point_cloud(
            "/palm/basis", basis.astype(np.float32), colors.BASIS, point_size=0.0015, point_shape="circle"
        )

    def _draw_prediction(self) -> None:
        p = self.session.prediction
        if p is None or not self.show_field.value:
            for handle in (self.field_pc, self.contacts_pc):
                if handle is not None:
                    handle.visible = False
            self._show_prediction()
            return
        basis = self.session.basis()
        keep = p.contact >= float(self.field_threshold.value)
        with self.client.atomic():
            self.field_pc = self.scene.add_point_cloud(
                "/palm/field",
                basis[keep].astype(np.float32),
                colors.field_colors(p.contact[keep]),
                point_size=0.0025,
                point_shape="circle",
            )
            n_links = len(self.session.gripper.link_names)
            self.contacts_pc = self.scene.add_point_cloud(
                "/palm/contacts",
                p.points.astype(np.float32).reshape(-1, 3),
                colors.labels_to_colors(p.links, n_links).reshape(-1, 3),
                point_size=0.005,
                point_shape="diamond",
            )
        self._show_prediction()

    def _on_palm_drag(self, event: viser.TransformControlsEvent) -> None:
        if event.client is None:
            return
        if event.phase == "end":
            self._drag_end = time.perf_counter()
        self.worker.submit_latest("pose", self._apply_palm_pose, label="pose")

    def _apply_palm_pose(self) -> None:
        self._leave_taxonomy_view()
        self.session.set_palm_pose(np.array(self.palm.wxyz), np.array(self.palm.position))
        drag_end = self._drag_end
        if self.live.value or drag_end is not None:
            self._predict_live()
        depth = self._show_palm_clearance()
        if drag_end is not None and self._drag_end == drag_end:
            self._drag_end = None
            self.pose_latencies.append(time.perf_counter() - drag_end)
            self._show_prediction()
            if depth > 0:
                self.status(f"palm moved: {_palm_warning(depth)}", error=True)
            else:
                self.status(f"palm moved ({1000 * self.session.palm_clearance():.1f} mm clear of the object)")
