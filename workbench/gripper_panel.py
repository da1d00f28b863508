"""The Gripper tab: the gripper, display options of the hand and its joint sliders."""

from __future__ import annotations

import numpy as np
import viser

from .view_base import ViewBase

HANDPRINT_COLOURING = ("link", "grasp type")
"""What the handprint's colours show."""


class GripperPanel(ViewBase):
    """The Gripper tab."""

    def _build_gripper_tab(self) -> None:
        gui, s = self.gui, self.session
        self.gripper_dd = gui.add_dropdown(
            "Gripper", s.resources.gripper_names(), initial_value=s.gripper_name
        )
        self.show_hand = gui.add_checkbox("Show hand", True)
        self.hand_opacity = gui.add_slider("Hand opacity", 0.1, 1.0, 0.05, 1.0)
        self.show_handprint = gui.add_checkbox("Show handprint", True)
        self.colouring = gui.add_dropdown("Colour handprint by", HANDPRINT_COLOURING, initial_value="link")
        self.show_basis = gui.add_checkbox("Show workspace basis", False)
        self._button("Open hand", self._open_hand)
        self.joints_folder = gui.add_folder("Joints")
        self._build_joint_sliders()

        @self.gripper_dd.on_update
        def _(event: viser.GuiEvent) -> None:
            if event.client is not None:
                name = self.gripper_dd.value
                self.submit(self._outside_taxonomy(lambda: self._set_gripper(name)), f"loading {name}")

        self._redraw_on(self.show_hand, self._style_hand)
        self._redraw_on(self.hand_opacity, self._style_hand)
        self._redraw_on(self.show_handprint, self._draw_handprint)
        self._redraw_on(self.colouring, self._draw_handprint)
        self._redraw_on(self.show_basis, self._draw_basis)

    def _build_joint_sliders(self) -> None:
        for slider in self._joint_sliders:
            slider.remove()
        lo, hi = self.session.limits
        self._joint_sliders = []
        with self.joints_folder:
            for i, name in enumerate(self.session.joint_names):
                step = max((hi[i] - lo[i]) / 200.0, 1e-4)
                slider = self.gui.add_slider(
                    name, float(lo[i]), float(hi[i]), float(step), float(self.session.q[i])
                )
                slider.on_update(self._on_joint_slider)
                self._joint_sliders.append(slider)

    def _set_gripper(self, name: str) -> None:
        self.status(f"loading gripper {name}…")
        self._stop_replay()
        try:
            self.session.set_gripper(name)
        except Exception:
            self.gripper_dd.value = self.session.gripper_name
            raise
        self._clear_results()
        with self.client.atomic():
            self._build_joint_sliders()
            self._draw_all()
        self._predict_live()
        self._frame_camera()
        self.status(
            f"gripper **{name}**: {len(self.session.joint_names)} joints, "
            f"{len(self.session.gripper.link_names)} links"
        )

    def _open_hand(self) -> None:
        self._stop_replay()
        self.session.open_hand()
        self._after_q()
        self.status("hand opened (the gripper's open joint values)")

    def _on_joint_slider(self, event: viser.GuiEvent) -> None:
        if event.client is None:
            return
        self.worker.submit_latest("joints", self._apply_sliders, label="joints")

    def _apply_sliders(self) -> None:
        self._leave_taxonomy_view()
        self._stop_replay()
        self.session.set_q(np.array([s.value for s in self._joint_sliders]))
        self._pose_links()
        self._draw_handprint()

    def _after_q(self) -> None:
        with self.client.atomic():
            for slider, value in zip(self._joint_sliders, self.session.q, strict=True):
                slider.value = float(value)
            self._pose_links()
            self._draw_handprint()
