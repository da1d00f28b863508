"""The Object tab: the object to grasp (demo or upload) and the palm pose, set by a sampled pose
or by dragging the palm gizmo."""

from __future__ import annotations

import time

import numpy as np
import viser

from .gripper_panel import GripperPanel
from .planning_panel import PlanningPanel
from .scene_view import SceneView
from .state import WorkbenchError
from .tab import Tab, message_of, palm_warning

UPLOADED = "uploaded: "
"""Prefix of the object dropdown's entry for the tab's uploaded object."""


class ObjectPanel:
    """The Object tab (built in the current GUI container) and the palm gizmo's drags. A new
    object or palm pose clears the grasp's readouts (``planning``) and opens the hand
    (``gripper``)."""

    def __init__(self, tab: Tab, scene: SceneView, gripper: GripperPanel, planning: PlanningPanel) -> None:
        self.tab = tab
        self.scene = scene
        self.gripper = gripper
        self.planning = planning
        self.pose_latencies: list[float] = []
        """Seconds from the end of each palm drag to the updated contact field being sent."""
        self._drag_end: float | None = None
        gui, options = tab.gui, scene.options
        self.object_dd = gui.add_dropdown(
            "Object", self._object_choices(), initial_value=self._object_choice()
        )
        self.upload = gui.add_upload_button(
            f"Upload mesh or point cloud (≤ {tab.config.max_upload_mb:.0f} MB)", icon=viser.Icon.UPLOAD
        )
        tab.disable_while_busy(self.upload)
        self.object_md = gui.add_markdown("")
        self.show_object = gui.add_checkbox("Show object", options.show_object)
        self.object_opacity = gui.add_slider("Object opacity", 0.1, 1.0, 0.05, options.object_opacity)
        tab.button("Sample palm pose", scene.outside_taxonomy(self._sample_pose))
        self.palm_md = gui.add_markdown("")
        self.back_out_button = tab.button(
            "Back the palm out", scene.outside_taxonomy(self._back_palm_out), visible=False
        )
        scene.on_palm_placed(self.show_palm_clearance)
        scene.palm.on_update(self._on_palm_drag)

        @self.object_dd.on_update
        def _(event: viser.GuiEvent) -> None:
            if event.client is not None:
                name = self.object_dd.value
                tab.submit(scene.outside_taxonomy(lambda: self.load_object(name)), f"loading {name}")

        @self.upload.on_upload
        def _(event: viser.GuiEvent) -> None:
            uploaded = self.upload.value
            tab.submit(
                scene.outside_taxonomy(lambda: self._upload(uploaded.name, uploaded.content)),
                f"loading {uploaded.name}",
            )

        scene.bind_option(self.show_object, "show_object", scene.draw_object)
        scene.bind_option(self.object_opacity, "object_opacity", scene.draw_object, float)

    def _object_choices(self) -> list[str]:
        """The object dropdown: the demo objects, the object given at start if it is none of them,
        and the tab's uploaded object (``uploaded: <file>``)."""
        objects = self.tab.session.objects
        choices = objects.choices()
        if objects.uploaded is not None:
            choices.append(UPLOADED + objects.uploaded.label)
        return choices

    def _object_choice(self) -> str:
        """The dropdown entry of the object shown."""
        objects = self.tab.session.objects
        return UPLOADED + objects.label if objects.showing_upload else objects.label

    def _show_object_choice(self) -> None:
        with self.tab.client.atomic():
            self.object_dd.options = self._object_choices()
            self.object_dd.value = self._object_choice()

    def show_object_info(self) -> None:
        """The object's name, kind and size."""
        objects = self.tab.session.objects
        obj = objects.obj
        kind = (
            f"mesh, {len(obj.mesh.faces)} faces"
            if obj.mesh is not None
            else f"point cloud, {len(obj.points)} points"
        )
        ext = " × ".join(f"{100 * e:.1f}" for e in obj.extent)
        self.object_md.content = f"**{objects.label}** ({kind}), {ext} cm"

    def show_palm_clearance(self) -> float:
        """Say how far the palm is from the object, and warn when it is inside; returns the depth
        inside [m] (0 when clear)."""
        gap = self.tab.session.hand.palm_clearance()
        depth = max(0.0, -gap)
        with self.tab.client.atomic():
            if depth > 0:
                self.palm_md.content = f"⚠️ {palm_warning(depth)}"
            elif np.isfinite(gap):
                self.palm_md.content = f"Palm {1000 * gap:.1f} mm clear of the object."
            else:
                self.palm_md.content = ""
            self.back_out_button.visible = depth > 0
        return depth

    def load_object(self, name: str) -> None:
        """Show the object of dropdown entry ``name`` (a demo object or ``uploaded: <file>``)."""
        s = self.tab.session
        uploaded = s.objects.uploaded
        try:
            if uploaded is not None and name == UPLOADED + uploaded.label:
                s.load_uploaded_again()
            else:
                s.load_demo_object(name)
        except WorkbenchError:
            self._show_object_choice()
            raise
        self._after_object()
        self.tab.status(f"object **{s.objects.label}** loaded; the hand is open")

    def _upload(self, filename: str, content: bytes) -> None:
        try:
            notes = self.tab.session.load_uploaded_object(filename, content)
        except WorkbenchError as exc:
            self.tab.status(f"**upload refused:** {message_of(exc)}", error=True)
            return
        self._after_object()
        extra = ("\n\n" + "\n\n".join(f"note: {n}" for n in notes)) if notes else ""
        self.tab.status(
            f"uploaded object **{self.tab.session.objects.label}** loaded; the hand is open{extra}"
        )

    def _after_object(self) -> None:
        self.planning.clear_results()
        with self.tab.client.atomic():
            self._show_object_choice()
            self.scene.draw_object()
            self.scene.place_palm()
            self.show_object_info()
        self.gripper.show_q()
        self.scene.frame_camera()
        if self.tab.session.planning.has_planner:
            self.tab.status("first prediction for this object (building its field)…")
        self.planning.predict_live()
        self.scene.frame_camera()

    def _sample_pose(self) -> None:
        s = self.tab.session
        self.scene.stop_replay()
        s.sample_palm_pose()
        self.planning.clear_results()
        self.scene.place_palm()
        self.planning.predict_live()
        self.scene.frame_camera()
        depth = s.hand.palm_penetration()
        self.tab.status(
            f"palm pose {s.pose_seed} sampled on the dilated hull of **{s.objects.label}**"
            + (f"; {palm_warning(depth)}" if depth > 0 else ""),
            error=depth > 0,
        )

    def _back_palm_out(self) -> None:
        s = self.tab.session
        depth = s.hand.palm_penetration()
        self.scene.stop_replay()
        moved = s.back_palm_out()
        if moved > 0:
            self.planning.clear_results()
        self.scene.place_palm()
        self.planning.predict_live()
        self.scene.frame_camera()
        if moved > 0:
            self.tab.status(
                f"palm backed out {1000 * moved:.1f} mm along its normal (it was {1000 * depth:.1f} mm "
                f"inside the object; now {1000 * s.hand.palm_clearance():.1f} mm clear)"
            )
        else:
            self.tab.status("the palm is clear of the object already")

    # Palm gizmo ---------------------------------------------------------------------------------

    def _on_palm_drag(self, event: viser.TransformControlsEvent) -> None:
        if event.client is None:
            return
        if event.phase == "end":
            self._drag_end = time.perf_counter()
        self.tab.worker.submit_latest("pose", self._apply_palm_pose, label="pose")

    def _apply_palm_pose(self) -> None:
        s = self.tab.session
        self.scene.leave_taxonomy_view()
        self.scene.stop_replay()
        s.set_palm_pose(np.array(self.scene.palm.wxyz), np.array(self.scene.palm.position))
        self.planning.clear_results()
        drag_end = self._drag_end
        if self.planning.live.value or drag_end is not None:
            self.planning.predict_live()
        depth = self.show_palm_clearance()
        if drag_end is not None and self._drag_end == drag_end:
            self._drag_end = None
            self.pose_latencies.append(time.perf_counter() - drag_end)
            self.planning.show_prediction(self.pose_latencies[-1])
            self.scene.frame_camera()
            if depth > 0:
                self.tab.status(f"palm moved: {palm_warning(depth)}", error=True)
            else:
                self.tab.status(f"palm moved ({1000 * s.hand.palm_clearance():.1f} mm clear of the object)")
