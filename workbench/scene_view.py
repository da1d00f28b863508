"""Scene drawing of a workbench tab: the object, the hand's links, handprint, basis points, predicted
contact field and contacts, all under the ``/palm`` gizmo (the contacts drawn in front of the
scene, see :func:`~workbench.framing.in_front`), the physics replay, and the camera."""

from __future__ import annotations

import threading
import time

import numpy as np
import viser
import viser.transforms as vtf

from . import colors
from .framing import FOV, CameraPose, Viewport, fit_view, grasp_view_direction, in_front
from .view_base import ViewBase, _palm_warning, _pose

PALM_OPACITY = 0.3
"""Opacity of the palm link once a grasp is shown (it would hide the fingers that close on the
object)."""

HAND_REACH = 0.12
"""How far a hand reaches beyond the object [m], for the sphere the contacts are drawn in front of."""

DEFAULT_CANVAS = (1120, 720)
"""Canvas size [px] assumed until the browser reported its own."""


def contact_marker_size(extent: np.ndarray) -> float:
    """Size of a contact marker [m] for an object of bounding-box ``extent`` (3,) [m]: 2.5 % of its
    diagonal, between 2.5 and 6 mm."""
    return float(np.clip(0.025 * np.linalg.norm(extent), 0.0025, 0.006))


class SceneView(ViewBase):
    """The tab's 3D scene: what is drawn where, the palm gizmo and the camera."""

    def _build_scene(self) -> None:
        self.palm = self.scene.add_transform_controls(
            "/palm", scale=0.08, line_width=3.0, depth_test=False, opacity=0.8
        )
        self.palm.on_update(self._on_palm_drag)
        self.handprint_pc = None
        self.basis_pc = None
        self.field_pc = None
        self.contacts_pc = None
        self.force_arrow = None
        self.object_handle = None
        self.replaying = False
        """Whether the scene shows a sample of the physics replay instead of the grasp."""
        self.framed_pose: CameraPose | None = None
        """Where the camera was last put by the framing."""
        self._contacts_world: np.ndarray | None = None
        self._contact_colours: np.ndarray | None = None
        self._overlay_lock = threading.Lock()
        self.client.camera.on_update(lambda _: self._place_contacts())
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

    def _shown_q(self) -> np.ndarray:
        """The joint values the hand is drawn at: the open hand while the user works in the
        Taxonomy tab (the regions lie on the inside of the fingers), else the session's."""
        return self.session.open_q if self._taxonomy_view else self.session.q

    # Camera -------------------------------------------------------------------------------------

    def _viewport(self) -> Viewport:
        """The canvas at the framing's field of view."""
        camera = self.client.camera
        try:
            width, height = camera.image_width, camera.image_height
        except AssertionError:  # the browser has not reported its camera yet
            width, height = DEFAULT_CANVAS
        if width <= 0 or height <= 0:
            width, height = DEFAULT_CANVAS
        return Viewport(width, height, FOV)

    def _frame_camera(self, force: bool = False) -> None:
        """Frame the hand, the object and the contacts from the hand's grasping side, clear of the
        control panel (unless the user keeps the camera: *Frame the view* off). In the Taxonomy
        view, the open hand alone, facing its palm."""
        if not (force or self.auto_frame.value):
            return
        s = self.session
        q = self._shown_q()
        hand, normals = s.handprint_in_world(q)
        surface = s.hand_surface_in_world(q)
        normal = s.T_object_palm[:3, :3] @ s.gripper.palm_normal
        if self._taxonomy_view:
            tilt = [0.0, 0.0, 0.15] if abs(normal[2]) < 0.95 else [0.15, 0.0, 0.0]
            direction = normal + np.array(tilt)  # a little off the normal, never along "up"
            points = np.concatenate([surface, hand])
        else:
            direction = grasp_view_direction(normal, hand, normals, s.obj.points)
            points = [surface, hand, s.obj.points]
            if s.prediction is not None and self.show_field.value:
                T = s.T_object_palm
                points.append(s.prediction.points.reshape(-1, 3) @ T[:3, :3].T + T[:3, 3])
            points = np.concatenate(points)
        pose = fit_view(points, direction, self._viewport())
        self.framed_pose = pose
        with self.client.atomic():
            self.client.camera.fov = FOV
            self.client.camera.up_direction = (0.0, 0.0, 1.0)
            self.client.camera.position = tuple(pose.position)
            self.client.camera.look_at = tuple(pose.look_at)

    def _face_palm(self) -> None:
        """Look at the open hand from its grasping side, where the handprint points face the
        camera (the Taxonomy view: the object is hidden meanwhile)."""
        self._enter_taxonomy_view()
        self._frame_camera(force=True)
        self.status("camera on the grasping side of the open hand")

    # Palm ---------------------------------------------------------------------------------------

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

    # Object and hand ----------------------------------------------------------------------------

    def _draw_object(self) -> None:
        obj = self.session.obj
        if self.object_handle is not None:
            self.object_handle.remove()
        visible = bool(self.show_object.value) and not self._taxonomy_view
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
        poses = self.session.link_poses(self._shown_q())
        self._link_handles = []
        for i, name in enumerate(g.link_names):
            mesh = g.visual_meshes[name]  # the hand as it looks; the planner's solids are link_meshes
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
        """Visibility and opacity of the links; the palm translucent once a grasp is shown."""
        opacity = float(self.hand_opacity.value)
        g = self.session.gripper
        palm = g.link_index(g.palm_link) if g.palm_link in g.link_names else -1
        grasp = self.session.optimisation is not None and not self._taxonomy_view
        for i, handle in enumerate(self._link_handles):
            alpha = min(opacity, PALM_OPACITY) if grasp and i == palm else opacity
            handle.visible = bool(self.show_hand.value)
            handle.opacity = None if alpha >= 1.0 else alpha

    def _pose_links(self, q: np.ndarray | None = None) -> None:
        poses = self.session.link_poses(self._shown_q() if q is None else q)
        with self.client.atomic():
            for handle, T in zip(self._link_handles, poses, strict=True):
                handle.wxyz, handle.position = _pose(T)

    def _draw_handprint(self) -> None:
        s = self.session
        points, _ = s.handprint(self._shown_q())
        if self._taxonomy_view or self.colouring.value == "grasp type":
            rgb = colors.taxonomy_colors(s.type_mask(), s.region_mask(), s.examples, s.selection)
        else:
            rgb = colors.labels_to_colors(s.link_labels, len(s.gripper.link_names))
            rgb[s.selection] = colors.SELECTED
        self.handprint_pc = self.scene.add_point_cloud(
            "/palm/handprint",
            points.astype(np.float32),
            rgb,
            point_size=0.0025,
            point_shape="circle",
            precision="float32",
            visible=bool(self.show_handprint.value) and not self.replaying,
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

    # Prediction ---------------------------------------------------------------------------------

    def _draw_prediction(self) -> None:
        """The contact field ĉ on the basis points and the selected contacts (hidden in the Taxonomy
        view and during a replay)."""
        p = self.session.prediction
        if p is None or not self.show_field.value or self._taxonomy_view or self.replaying:
            if self.field_pc is not None:
                self.field_pc.visible = False
            with self._overlay_lock:
                self._contacts_world = None
            self._place_contacts()
            self._show_prediction()
            return
        s = self.session
        basis = s.basis()
        keep = p.contact >= float(self.field_threshold.value)
        T = s.T_object_palm
        with self.client.atomic():
            self.field_pc = self.scene.add_point_cloud(
                "/palm/field",
                basis[keep].astype(np.float32),
                colors.field_colors(p.contact[keep]),
                point_size=0.0025,
                point_shape="circle",
            )
            with self._overlay_lock:
                self._contacts_world = p.points.reshape(-1, 3).astype(np.float64) @ T[:3, :3].T + T[:3, 3]
                self._contact_colours = colors.labels_to_colors(p.links, len(s.gripper.link_names))
            self._place_contacts()
        self._show_prediction()

    def _place_contacts(self) -> None:
        """Draw the contacts where they show on the screen, in front of the hand and the object
        (again after every camera move: see :func:`~workbench.framing.in_front`)."""
        with self._overlay_lock:
            points, rgb = self._contacts_world, self._contact_colours
            if self._closed:
                return
            if points is None or rgb is None or not len(points):
                if self.contacts_pc is not None:
                    self.contacts_pc.visible = False
                return
            try:
                camera = np.array(self.client.camera.position)
            except AssertionError:  # no camera reported yet: draw them where they are
                camera = None
            s = self.session
            size = contact_marker_size(np.asarray(s.obj.extent))
            if camera is not None:
                scene = np.concatenate([s.obj.points, points])
                centre = 0.5 * (scene.min(axis=0) + scene.max(axis=0))
                radius = 0.5 * float(np.linalg.norm(scene.max(axis=0) - scene.min(axis=0))) + HAND_REACH
                points, factor = in_front(points, camera, centre, radius)
                size *= factor
            self.contacts_pc = self.scene.add_point_cloud(
                "/contacts",
                points.astype(np.float32),
                rgb,
                point_size=size,
                point_shape="diamond",
                point_shading="flat",
                precision="float32",
            )

    # Physics replay -----------------------------------------------------------------------------

    def _show_replay_sample(self, index: int) -> None:
        """The object and the hand at sample ``index`` of the last physics test, with the push on
        the object drawn as an arrow."""
        run = self.session.optimisation.physics if self.session.optimisation else None
        if run is None:
            return
        t = run.trajectory
        index = int(np.clip(index, 0, len(t.time) - 1))
        if not self.replaying:
            self.replaying = True
            with self.client.atomic():
                if self.handprint_pc is not None:
                    self.handprint_pc.visible = False
                self._draw_prediction()
        q = self.session.replay_q(index)
        position, wxyz = t.object_position[index], t.object_wxyz[index]
        k = int(t.phase[index])
        with self.client.atomic():
            if self.object_handle is not None:
                self.object_handle.wxyz, self.object_handle.position = tuple(wxyz), tuple(position)
            self._pose_links(q)
            mesh = self.session.obj.mesh
            if k >= 0 and mesh is not None:
                R = vtf.SO3(np.asarray(wxyz)).as_matrix()
                start = position + R @ np.asarray(mesh.center_mass)
                length = 0.6 * float(np.max(self.session.obj.extent))
                tip = start + length * np.asarray(run.protocol.directions[k])
                self.force_arrow = self.scene.add_arrows(
                    "/push",
                    np.array([[start, tip]], dtype=np.float32),
                    colors.FORCE,
                    shaft_radius=0.002,
                    head_radius=0.005,
                    head_length=0.012,
                )
            elif self.force_arrow is not None:
                self.force_arrow.visible = False

    def _end_replay_view(self) -> None:
        """Back to the grasp as planned: the object at rest, the hand at its joint values."""
        if not self.replaying:
            return
        self.replaying = False
        with self.client.atomic():
            if self.object_handle is not None:
                self.object_handle.wxyz, self.object_handle.position = (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
            if self.force_arrow is not None:
                self.force_arrow.visible = False
            self._pose_links()
            if self.handprint_pc is not None:
                self.handprint_pc.visible = bool(self.show_handprint.value)
            self._draw_prediction()

    # Palm gizmo ---------------------------------------------------------------------------------

    def _on_palm_drag(self, event: viser.TransformControlsEvent) -> None:
        if event.client is None:
            return
        if event.phase == "end":
            self._drag_end = time.perf_counter()
        self.worker.submit_latest("pose", self._apply_palm_pose, label="pose")

    def _apply_palm_pose(self) -> None:
        self._leave_taxonomy_view()
        self._stop_replay()
        self.session.set_palm_pose(np.array(self.palm.wxyz), np.array(self.palm.position))
        self._clear_results()
        drag_end = self._drag_end
        if self.live.value or drag_end is not None:
            self._predict_live()
        depth = self._show_palm_clearance()
        if drag_end is not None and self._drag_end == drag_end:
            self._drag_end = None
            self.pose_latencies.append(time.perf_counter() - drag_end)
            self._show_prediction()
            self._frame_camera()
            if depth > 0:
                self.status(f"palm moved: {_palm_warning(depth)}", error=True)
            else:
                self.status(f"palm moved ({1000 * self.session.palm_clearance():.1f} mm clear of the object)")
