"""The Object tab: the object to grasp (demo or upload) and the palm pose."""

from __future__ import annotations

import viser

from .state import WorkbenchError
from .view_base import ViewBase, _message, _palm_warning

UPLOADED = "uploaded: "
"""Prefix of the object dropdown's entry for the tab's uploaded object."""


class ObjectPanel(ViewBase):
    """The Object tab."""

    def _object_choices(self) -> list[str]:
        """The object dropdown: the demo objects, the object given at start if it is none of them,
        and the tab's uploaded object (``uploaded: <file>``)."""
        s = self.session
        choices = list(s.resources.demo_objects())
        if s.start_label not in choices:
            choices.append(s.start_label)
        if s.uploaded is not None:
            choices.append(UPLOADED + s.uploaded.label)
        return choices

    def _object_choice(self) -> str:
        """The dropdown entry of the object shown."""
        s = self.session
        return UPLOADED + s.object_label if s.showing_upload else s.object_label

    def _show_object_choice(self) -> None:
        with self.client.atomic():
            self.object_dd.options = self._object_choices()
            self.object_dd.value = self._object_choice()

    def _build_object_tab(self) -> None:
        gui = self.gui
        self.object_dd = gui.add_dropdown(
            "Object", self._object_choices(), initial_value=self._object_choice()
        )
        self.upload = gui.add_upload_button(
            f"Upload mesh or point cloud (≤ {self.config.max_upload_mb:.0f} MB)", icon=viser.Icon.UPLOAD
        )
        self.object_md = gui.add_markdown("")
        self.show_object = gui.add_checkbox("Show object", True)
        self.object_opacity = gui.add_slider("Object opacity", 0.1, 1.0, 0.05, 1.0)
        self._button("Sample palm pose", self._sample_pose)
        self.palm_md = gui.add_markdown("")
        self.back_out_button = self._button("Back the palm out", self._back_palm_out, visible=False)

        @self.object_dd.on_update
        def _(event: viser.GuiEvent) -> None:
            if event.client is not None:
                name = self.object_dd.value
                self.submit(self._outside_taxonomy(lambda: self._load_object(name)), f"loading {name}")

        @self.upload.on_upload
        def _(event: viser.GuiEvent) -> None:
            uploaded = self.upload.value
            self.submit(
                self._outside_taxonomy(lambda: self._upload(uploaded.name, uploaded.content)),
                f"loading {uploaded.name}",
            )

        self._redraw_on(self.show_object, self._draw_object)
        self._redraw_on(self.object_opacity, self._draw_object)

    def _show_object_info(self) -> None:
        obj = self.session.obj
        kind = (
            f"mesh, {len(obj.mesh.faces)} faces"
            if obj.mesh is not None
            else f"point cloud, {len(obj.points)} points"
        )
        ext = " × ".join(f"{100 * e:.1f}" for e in obj.extent)
        self.object_md.content = f"**{self.session.object_label}** ({kind}), {ext} cm"

    def _load_object(self, name: str) -> None:
        s = self.session
        try:
            if s.uploaded is not None and name == UPLOADED + s.uploaded.label:
                s.load_uploaded_again()
            else:
                s.load_demo_object(name)
        except WorkbenchError:
            self._show_object_choice()
            raise
        self._after_object()
        self.status(f"object **{s.object_label}** loaded; the hand is open")

    def _upload(self, filename: str, content: bytes) -> None:
        try:
            notes = self.session.load_uploaded_object(filename, content)
        except WorkbenchError as exc:
            self.status(f"**upload refused:** {_message(exc)}", error=True)
            return
        self._after_object()
        extra = ("\n\n" + "\n\n".join(f"note: {n}" for n in notes)) if notes else ""
        self.status(f"uploaded object **{self.session.object_label}** loaded; the hand is open{extra}")

    def _after_object(self) -> None:
        self._clear_results()
        with self.client.atomic():
            self._show_object_choice()
            self._draw_object()
            self._place_palm()
            self._show_object_info()
        self._after_q()
        self._frame_camera()
        if self.session.has_planner:
            self.status("first prediction for this object (building its field)…")
        self._predict_live()
        self._frame_camera()

    def _sample_pose(self) -> None:
        self._stop_replay()
        self.session.sample_palm_pose()
        self._clear_results()
        self._place_palm()
        self._predict_live()
        self._frame_camera()
        depth = self.session.palm_penetration()
        self.status(
            f"palm pose {self.session.pose_seed} sampled on the dilated hull of **{self.session.object_label}**"
            + (f"; {_palm_warning(depth)}" if depth > 0 else ""),
            error=depth > 0,
        )

    def _back_palm_out(self) -> None:
        depth = self.session.palm_penetration()
        self._stop_replay()
        moved = self.session.back_palm_out()
        if moved > 0:
            self._clear_results()
        self._place_palm()
        self._predict_live()
        self._frame_camera()
        if moved > 0:
            self.status(
                f"palm backed out {1000 * moved:.1f} mm along its normal (it was {1000 * depth:.1f} mm "
                f"inside the object; now {1000 * self.session.palm_clearance():.1f} mm clear)"
            )
        else:
            self.status("the palm is clear of the object already")
