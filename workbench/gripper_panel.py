"""The Gripper tab: the gripper, display options of the hand and its joint sliders."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import viser

from .scene_view import SceneView
from .tab import Tab

HANDPRINT_COLOURING = ("link", "grasp type")
"""What the handprint's colours show."""


class GripperPanel:
    """The Gripper tab (built in the current GUI container). Choosing a gripper calls
    ``set_gripper(name)``, which the tab's view provides: a new gripper changes every panel."""

    def __init__(self, tab: Tab, scene: SceneView, set_gripper: Callable[[str], None]) -> None:
        self.tab = tab
        self.scene = scene
        gui, s, options = tab.gui, tab.session, scene.options
        self.gripper_dd = gui.add_dropdown(
            "Gripper", s.resources.gripper_names(), initial_value=s.gripper_name
        )
        self.show_hand = gui.add_checkbox("Show hand", options.show_hand)
        self.hand_opacity = gui.add_slider("Hand opacity", 0.1, 1.0, 0.05, options.hand_opacity)
        self.show_handprint = gui.add_checkbox("Show handprint", options.show_handprint)
        self.colouring = gui.add_dropdown(
            "Colour handprint by",
            HANDPRINT_COLOURING,
            initial_value=HANDPRINT_COLOURING[int(options.handprint_by_type)],
        )
        self.show_basis = gui.add_checkbox("Show workspace basis", options.show_basis)
        tab.button("Open hand", scene.outside_taxonomy(self._open_hand))
        self.joints_folder = gui.add_folder("Joints")
        self.joint_sliders: list[viser.GuiSliderHandle[float]] = []
        self.build_joint_sliders()

        @self.gripper_dd.on_update
        def _(event: viser.GuiEvent) -> None:
            if event.client is not None:
                name = self.gripper_dd.value
                tab.submit(scene.outside_taxonomy(lambda: set_gripper(name)), f"loading {name}")

        scene.bind_option(self.show_hand, "show_hand", scene.style_hand)
        scene.bind_option(self.hand_opacity, "hand_opacity", scene.style_hand, float)
        scene.bind_option(self.show_handprint, "show_handprint", scene.draw_handprint)
        scene.bind_option(
            self.colouring, "handprint_by_type", scene.draw_handprint, lambda v: v == "grasp type"
        )
        scene.bind_option(self.show_basis, "show_basis", scene.draw_basis)

    def build_joint_sliders(self) -> None:
        """One slider per joint of the session's gripper, at its shown value."""
        for slider in self.joint_sliders:
            slider.remove()
        hand = self.tab.session.hand
        lo, hi = hand.limits
        self.joint_sliders = []
        with self.joints_folder:
            for i, name in enumerate(hand.joint_names):
                step = max((hi[i] - lo[i]) / 200.0, 1e-4)
                slider = self.tab.gui.add_slider(
                    name, float(lo[i]), float(hi[i]), float(step), float(hand.q[i])
                )
                slider.on_update(self._on_joint_slider)
                self.joint_sliders.append(slider)

    def show_gripper(self) -> None:
        """The dropdown at the session's gripper (after a refused switch)."""
        self.gripper_dd.value = self.tab.session.gripper_name

    def show_q(self) -> None:
        """The sliders, the links and the handprint at the session's joint values."""
        with self.tab.client.atomic():
            for slider, value in zip(self.joint_sliders, self.tab.session.hand.q, strict=True):
                slider.value = float(value)
            self.scene.pose_links()
            self.scene.draw_handprint()

    def _open_hand(self) -> None:
        self.scene.stop_replay()
        self.tab.session.hand.open_hand()
        self.show_q()
        self.tab.status("hand opened (the gripper's open joint values)")

    def _on_joint_slider(self, event: viser.GuiEvent) -> None:
        if event.client is None:
            return
        self.tab.worker.submit_latest("joints", self._apply_sliders, label="joints")

    def _apply_sliders(self) -> None:
        self.scene.leave_taxonomy_view()
        self.scene.stop_replay()
        self.tab.session.hand.set_q(np.array([s.value for s in self.joint_sliders]))
        self.scene.pose_links()
        self.scene.draw_handprint()
