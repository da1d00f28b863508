"""Scene drawing of a workbench tab: the object, the hand's links, handprint, basis points, predicted
contact field and contacts, all under the ``/palm`` gizmo (the contacts drawn in front of the
scene, see :func:`~workbench.framing.in_front`), the physics replay, and the camera."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, TypeVar

import numpy as np
import viser
import viser.transforms as vtf

from . import colors
from .framing import FOV, CameraPose, Viewport, fit_view, grasp_view_direction, in_front
from .tab import Tab, pose_of

PALM_OPACITY = 0.3
"""Opacity of the palm link once a grasp is shown (it would hide the fingers that close on the
object)."""

HAND_REACH = 0.12
"""How far a hand reaches beyond the object [m], for the sphere the contacts are drawn in front of."""

DEFAULT_CANVAS = (1120, 720)
"""Canvas size [px] assumed until the browser reported its own."""

REPLAY_RATE = 25.0
"""Redraws per second of a playing replay."""

_Result = TypeVar("_Result")


def contact_marker_size(extent: np.ndarray) -> float:
    """Size of a contact marker [m] for an object of bounding-box ``extent`` (3,) [m]: 2.5 % of its
    diagonal, between 2.5 and 6 mm."""
    return float(np.clip(0.025 * np.linalg.norm(extent), 0.0025, 0.006))


@dataclass
class SceneOptions:
    """What the scene shows, as the panels' display controls set it (their initial values)."""

    show_hand: bool = True
    hand_opacity: float = 1.0
    show_handprint: bool = True
    handprint_by_type: bool = False
    """Colour the handprint by the Taxonomy tab's grasp type's regions (else by link, or by the
    planned grasp type's regions once one is chosen in the Predict tab)."""
    show_basis: bool = False
    show_object: bool = True
    object_opacity: float = 1.0
    show_field: bool = True
    """Show the predicted contact field ĉ and the selected contacts."""
    field_threshold: float = 0.5
    """Show ĉ on the basis points above this value."""
    auto_frame: bool = True
    """Frame the hand and the object after every action."""


class SceneView:
    """The tab's 3D scene: what is drawn where, the palm gizmo, the camera, the Taxonomy view (the
    open hand alone) and the replay of a physics test."""

    def __init__(self, tab: Tab) -> None:
        self.tab = tab
        self.client = tab.client
        self.scene = tab.client.scene
        self.options = SceneOptions()
        self.palm = self.scene.add_transform_controls(
            "/palm", scale=0.08, line_width=3.0, depth_test=False, opacity=0.8
        )
        """The palm gizmo at ``T_object_palm``: the parent of everything in the palm frame."""
        self.link_handles: list[viser.MeshHandle] = []
        self.handprint_pc: viser.PointCloudHandle | None = None
        self.basis_pc: viser.PointCloudHandle | None = None
        self.field_pc: viser.PointCloudHandle | None = None
        self.contacts_pc: viser.PointCloudHandle | None = None
        self.force_arrow: viser.ArrowsHandle | None = None
        self.object_handle: viser.MeshHandle | viser.PointCloudHandle | None = None
        self.taxonomy_view = False
        """Whether the scene shows the Taxonomy view: the open hand alone, coloured by grasp type."""
        self.replaying = False
        """Whether the scene shows a sample of the physics replay instead of the grasp."""
        self.framed_pose: CameraPose | None = None
        """Where the camera was last put by the framing."""
        self.contacts_world: np.ndarray | None = None
        """(K, 3) the contacts drawn, in the world frame (None: none drawn)."""
        self._contact_colours: np.ndarray | None = None
        self._overlay_lock = threading.Lock()
        self.replay_lock = threading.Lock()
        """Held while a replay sample is drawn (the replay runs on its own thread)."""
        self._replay_stop = threading.Event()
        self._replay_thread: threading.Thread | None = None
        self._palm_listeners: list[Callable[[], object]] = []
        self._replay_stop_listeners: list[Callable[[], None]] = []
        self.client.camera.on_update(lambda _: self.place_contacts())

    def on_palm_placed(self, listener: Callable[[], object]) -> None:
        """Call ``listener`` after every :meth:`place_palm` (a readout of the palm pose)."""
        self._palm_listeners.append(listener)

    def on_replay_stopped(self, listener: Callable[[], None]) -> None:
        """Call ``listener`` after every :meth:`stop_replay` (the replay's controls)."""
        self._replay_stop_listeners.append(listener)

    def bind_option(
        self,
        handle: viser.GuiInputHandle[Any],
        option: str,
        draw: Callable[[], None],
        value: Callable[[Any], Any] = lambda v: v,
    ) -> None:
        """A display control: every change of ``handle`` sets ``options.<option>`` to
        ``value(handle.value)`` at once, and one the user made redraws with ``draw`` (a coalescing
        job, outside the Taxonomy view: the hand's normal colouring comes back)."""
        assert hasattr(self.options, option), option
        job = self.outside_taxonomy(draw)

        @handle.on_update
        def _(event: viser.GuiEvent) -> None:
            setattr(self.options, option, value(handle.value))
            if event.client is not None:
                self.tab.worker.submit_latest(draw.__name__, job, label="redraw")

    def draw_all(self) -> None:
        with self.client.atomic():
            self.place_palm()
            self.draw_object()
            self.draw_links()
            self.draw_handprint()
            self.draw_basis()
            self.draw_prediction()

    def shown_q(self) -> np.ndarray:
        """The joint values the hand is drawn at: the open hand in the Taxonomy view (the regions
        lie on the inside of the fingers), else the session's."""
        hand = self.tab.session.hand
        return hand.open_q if self.taxonomy_view else hand.q

    # Taxonomy view ------------------------------------------------------------------------------

    def enter_taxonomy_view(self) -> None:
        """While the user works in the Taxonomy tab: the open hand alone, its handprint coloured by
        the shown grasp type (the "Colour handprint by" option is left as the user set it), the
        object, the contact field and the contacts hidden, the camera on the palm."""
        if self.taxonomy_view:
            return
        self.stop_replay()
        self.taxonomy_view = True
        self.redraw()

    def leave_taxonomy_view(self) -> None:
        """Back to the grasp once the user acts outside the Taxonomy tab (viser reports no tab
        switch, so the first action elsewhere is when the tab was left)."""
        if self.taxonomy_view:
            self.taxonomy_view = False
            self.redraw()

    def outside_taxonomy(self, fn: Callable[[], _Result]) -> Callable[[], _Result]:
        """``fn`` as a job of a control outside the Taxonomy tab: it first ends the taxonomy view."""

        def job() -> _Result:
            self.leave_taxonomy_view()
            return fn()

        job.__name__ = getattr(fn, "__name__", "job")
        return job

    def redraw(self) -> None:
        """Draw the scene again for the current view (Taxonomy or grasp)."""
        with self.client.atomic():
            self.draw_object()
            self.pose_links()
            self.style_hand()
            self.draw_handprint()
            self.draw_prediction()
        self.frame_camera()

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

    def frame_camera(self, force: bool = False) -> None:
        """Frame the hand, the object and the contacts from the hand's grasping side, clear of the
        control panel (unless the user keeps the camera: *Frame the view* off). In the Taxonomy
        view, the open hand alone, facing its palm."""
        if not (force or self.options.auto_frame):
            return
        s = self.tab.session
        hand = s.hand
        q = self.shown_q()
        points_hand, normals = hand.handprint_in_world(q)
        surface = hand.hand_surface_in_world(q)
        normal = hand.T_object_palm[:3, :3] @ s.gripper.palm_normal
        if self.taxonomy_view:
            tilt = [0.0, 0.0, 0.15] if abs(normal[2]) < 0.95 else [0.15, 0.0, 0.0]
            direction = normal + np.array(tilt)  # a little off the normal, never along "up"
            points = np.concatenate([surface, points_hand])
        else:
            direction = grasp_view_direction(normal, points_hand, normals, s.obj.points)
            parts = [surface, points_hand, s.obj.points]
            prediction = s.planning.prediction
            if prediction is not None and self.options.show_field:
                T = hand.T_object_palm
                parts.append(prediction.points.reshape(-1, 3) @ T[:3, :3].T + T[:3, 3])
            points = np.concatenate(parts)
        pose = fit_view(points, direction, self._viewport())
        self.framed_pose = pose
        with self.client.atomic():
            self.client.camera.fov = FOV
            self.client.camera.up_direction = (0.0, 0.0, 1.0)
            self.client.camera.position = tuple(pose.position)
            self.client.camera.look_at = tuple(pose.look_at)

    # Palm ---------------------------------------------------------------------------------------

    def place_palm(self) -> None:
        """Put the gizmo (and all in the palm frame) at the session's palm pose."""
        wxyz, position = pose_of(self.tab.session.hand.T_object_palm)
        self.palm.wxyz, self.palm.position = wxyz, position
        for listener in self._palm_listeners:
            listener()

    # Object and hand ----------------------------------------------------------------------------

    def draw_object(self) -> None:
        obj = self.tab.session.obj
        if self.object_handle is not None:
            self.object_handle.remove()
        visible = self.options.show_object and not self.taxonomy_view
        if obj.mesh is not None:
            opacity = self.options.object_opacity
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

    def draw_links(self) -> None:
        for handle in self.link_handles:
            handle.remove()
        s = self.tab.session
        g = s.gripper
        palette = colors.link_colors(len(g.link_names))
        poses = s.hand.link_poses(self.shown_q())
        self.link_handles = []
        for i, name in enumerate(g.link_names):
            mesh = g.visual_meshes[name]  # the hand as it looks; the planner's solids are link_meshes
            wxyz, position = pose_of(poses[i])
            colour = (0.55 * palette[i] + 0.45 * 235).astype(np.uint8)  # the link colour, paler
            self.link_handles.append(
                self.scene.add_mesh_simple(
                    f"/palm/links/{i}",
                    np.asarray(mesh.vertices, dtype=np.float32),
                    np.asarray(mesh.faces, dtype=np.uint32),
                    color=colour,
                    wxyz=wxyz,
                    position=position,
                )
            )
        self.style_hand()

    def style_hand(self) -> None:
        """Visibility and opacity of the links; the palm translucent once a grasp is shown."""
        opacity = self.options.hand_opacity
        s = self.tab.session
        g = s.gripper
        palm = g.link_index(g.palm_link) if g.palm_link in g.link_names else -1
        grasp = s.planning.optimisation is not None and not self.taxonomy_view
        for i, handle in enumerate(self.link_handles):
            alpha = min(opacity, PALM_OPACITY) if grasp and i == palm else opacity
            handle.visible = self.options.show_hand
            handle.opacity = None if alpha >= 1.0 else alpha

    def pose_links(self, q: np.ndarray | None = None) -> None:
        """Pose the links at ``q`` (default: the joint values shown)."""
        poses = self.tab.session.hand.link_poses(self.shown_q() if q is None else q)
        with self.client.atomic():
            for handle, T in zip(self.link_handles, poses, strict=True):
                handle.wxyz, handle.position = pose_of(T)

    def draw_handprint(self) -> None:
        """The handprint points, coloured by what the user looks at: in the Taxonomy view (or
        with "Colour handprint by: grasp type") the Taxonomy tab's type and region being edited;
        else, once a grasp type is planned, that type's admissible regions, as the Taxonomy view
        colours them (the contacts it gets should lie there); else each point's link."""
        s = self.tab.session
        editor = s.editor
        points, _ = s.hand.handprint(self.shown_q())
        planned = s.planning.type_mask()
        if self.taxonomy_view or self.options.handprint_by_type:
            rgb = colors.taxonomy_colors(
                editor.type_mask(), editor.region_mask(), editor.examples, editor.selection
            )
        elif planned is not None:
            rgb = colors.taxonomy_colors(planned, selected=editor.selection)
        else:
            rgb = colors.labels_to_colors(s.hand.link_labels, len(s.gripper.link_names))
            rgb[editor.selection] = colors.SELECTED
        self.handprint_pc = self.scene.add_point_cloud(
            "/palm/handprint",
            points.astype(np.float32),
            rgb,
            point_size=0.0025,
            point_shape="circle",
            precision="float32",
            visible=self.options.show_handprint and not self.replaying,
        )

    def draw_basis(self) -> None:
        if not self.options.show_basis:
            if self.basis_pc is not None:
                self.basis_pc.visible = False
            return
        basis = self.tab.session.basis()
        self.basis_pc = self.scene.add_point_cloud(
            "/palm/basis", basis.astype(np.float32), colors.BASIS, point_size=0.0015, point_shape="circle"
        )

    # Prediction ---------------------------------------------------------------------------------

    def draw_prediction(self) -> None:
        """The contact field ĉ on the basis points and the selected contacts (hidden in the Taxonomy
        view and during a replay)."""
        s = self.tab.session
        p = s.planning.prediction
        if p is None or not self.options.show_field or self.taxonomy_view or self.replaying:
            if self.field_pc is not None:
                self.field_pc.visible = False
            with self._overlay_lock:
                self.contacts_world = None
            self.place_contacts()
            return
        basis = s.basis()
        keep = p.contact >= self.options.field_threshold
        T = s.hand.T_object_palm
        with self.client.atomic():
            self.field_pc = self.scene.add_point_cloud(
                "/palm/field",
                basis[keep].astype(np.float32),
                colors.field_colors(p.contact[keep]),
                point_size=0.0025,
                point_shape="circle",
            )
            with self._overlay_lock:
                self.contacts_world = p.points.reshape(-1, 3).astype(np.float64) @ T[:3, :3].T + T[:3, 3]
                self._contact_colours = colors.labels_to_colors(p.links, len(s.gripper.link_names))
            self.place_contacts()

    def place_contacts(self) -> None:
        """Draw the contacts where they show on the screen, in front of the hand and the object
        (again after every camera move: see :func:`~workbench.framing.in_front`)."""
        with self._overlay_lock:
            points, rgb = self.contacts_world, self._contact_colours
            if self.tab.closed:
                return
            if points is None or rgb is None or not len(points):
                if self.contacts_pc is not None:
                    self.contacts_pc.visible = False
                return
            try:
                camera = np.array(self.client.camera.position)
            except AssertionError:  # no camera reported yet: draw them where they are
                camera = None
            obj = self.tab.session.obj
            size = contact_marker_size(np.asarray(obj.extent))
            if camera is not None:
                scene = np.concatenate([obj.points, points])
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

    def show_replay_sample(self, index: int) -> None:
        """The object and the hand at sample ``index`` of the last physics test, with the push on
        the object drawn as an arrow."""
        s = self.tab.session
        opt = s.planning.optimisation
        run = opt.physics if opt is not None else None
        if run is None:
            return
        t = run.trajectory
        index = int(np.clip(index, 0, len(t.time) - 1))
        if not self.replaying:
            self.replaying = True
            with self.client.atomic():
                if self.handprint_pc is not None:
                    self.handprint_pc.visible = False
                self.draw_prediction()
        q = s.planning.replay_q(index)
        position, wxyz = t.object_position[index], t.object_wxyz[index]
        k = int(t.phase[index])
        with self.client.atomic():
            if self.object_handle is not None:
                self.object_handle.wxyz, self.object_handle.position = tuple(wxyz), tuple(position)
            self.pose_links(q)
            mesh = s.obj.mesh
            if k >= 0 and mesh is not None:
                R = vtf.SO3(np.asarray(wxyz)).as_matrix()
                start = position + R @ np.asarray(mesh.center_mass)
                length = 0.6 * float(np.max(s.obj.extent))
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

    def end_replay_view(self) -> None:
        """Back to the grasp as planned: the object at rest, the hand at its joint values."""
        if not self.replaying:
            return
        self.replaying = False
        with self.client.atomic():
            if self.object_handle is not None:
                self.object_handle.wxyz, self.object_handle.position = (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
            if self.force_arrow is not None:
                self.force_arrow.visible = False
            self.pose_links()
            if self.handprint_pc is not None:
                self.handprint_pc.visible = self.options.show_handprint
            self.draw_prediction()

    @property
    def replay_playing(self) -> bool:
        """Whether a replay is playing now."""
        thread = self._replay_thread
        return thread is not None and thread.is_alive()

    def play_replay(
        self,
        start: float,
        end: float,
        speed: float,
        show: Callable[[float], None],
        done: Callable[[], None],
    ) -> None:
        """Play the replay from ``start`` to ``end`` [s of simulated time] at ``speed`` on its own
        thread: ``show(t)`` draws the sample at ``t``, ``done()`` runs when it stops (unless the
        tab is closed)."""
        self._replay_stop.clear()
        stop = self._replay_stop

        def play() -> None:
            began = time.monotonic()
            while not stop.is_set():
                now = min(start + speed * (time.monotonic() - began), end)
                show(now)
                if now >= end:
                    break
                stop.wait(1.0 / REPLAY_RATE)
            if not self.tab.closed:
                done()

        self._replay_thread = threading.Thread(target=play, name="goag-replay", daemon=True)
        self._replay_thread.start()

    def pause_replay(self) -> None:
        """Stop the playing replay where it is."""
        self._replay_stop.set()
        thread = self._replay_thread
        if thread is not None and thread is not threading.current_thread():
            thread.join(timeout=5.0)
        self._replay_thread = None

    def stop_replay(self) -> None:
        """End the replay: the scene shows the grasp again."""
        self.pause_replay()
        if self.tab.closed:  # the tab is gone: nothing to draw
            return
        with self.replay_lock:
            self.end_replay_view()
        for listener in self._replay_stop_listeners:
            listener()
