"""The Taxonomy tab: browse and edit the grasp types' regions by picking handprint points."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import viser

from goag.hand.taxonomy import TaxonomyError

from . import colors
from .picking import CameraView, pick_on_ray, select_in_rect
from .scene_view import SceneView
from .state import WorkbenchError
from .tab import Tab, message_of
from .taxonomy_editor import TaxonomyEditor

PICK_MODES = ("off", "click", "rectangle")
"""How handprint points are picked for taxonomy edits."""


class TaxonomyPanel:
    """The Taxonomy tab (built in the current GUI container): its controls act on the session's
    :class:`~workbench.taxonomy_editor.TaxonomyEditor` and show the scene's Taxonomy view."""

    def __init__(self, tab: Tab, scene: SceneView) -> None:
        self.tab = tab
        self.scene = scene
        gui, s = tab.gui, tab.session
        editor = s.editor
        self.type_dd = gui.add_dropdown(
            "Grasp type", editor.taxonomy.grasp_type_names, initial_value=editor.grasp_type
        )
        self.region_dd = gui.add_dropdown(
            "Region", editor.taxonomy.region_names(editor.grasp_type), initial_value=editor.region
        )
        self.taxonomy_md = gui.add_markdown("")
        tab.button("Resample examples", self._resample_examples)
        with gui.add_folder("Edit regions"):
            self.pick_mode = gui.add_dropdown("Pick points", PICK_MODES, initial_value="off")
            self.selection_md = gui.add_markdown("0 points selected")
            tab.button("Face the palm", self._face_palm, busy=False)
            tab.button("Add selection to region", self._edit(lambda e: e.add_selection_to_region()))
            tab.button("Remove selection from region", self._edit(lambda e: e.remove_selection_from_region()))
            tab.button("Clear selection", self._clear_selection)
            self.new_region_text = gui.add_text("New region name", "")
            tab.button(
                "Add selection as new region",
                self._edit(lambda e: e.add_selection_to_region(self.new_region_text.value.strip())),
            )
            tab.button("Delete region", self._edit(lambda e: e.delete_region()))
            self.link_dd = gui.add_dropdown(
                "Link", s.gripper.link_names, initial_value=s.gripper.link_names[0]
            )
            tab.button("Add link to region", self._edit(lambda e: e.add_link_to_region(self.link_dd.value)))
            tab.button(
                "Remove link from region", self._edit(lambda e: e.remove_link_from_region(self.link_dd.value))
            )
        with gui.add_folder("Grasp types"):
            self.type_name_text = gui.add_text("Type name", "")
            tab.button("New grasp type", self._edit(lambda e: e.new_type(self.type_name_text.value)))
            tab.button("Rename grasp type", self._edit(lambda e: e.rename_type(self.type_name_text.value)))
            tab.button("Delete grasp type", self._edit(lambda e: e.delete_type()))
        tab.button("Undo", self._edit(lambda e: e.undo(), "undone"))
        tab.button("Save taxonomy", self._save_taxonomy, color="green")
        tab.button("Reload taxonomy", self._edit(lambda e: e.reload(), "reloaded from file"))
        self.overwrite_button = tab.button(
            "Overwrite taxonomy file", lambda: self._save_taxonomy(overwrite=True), color="red", visible=False
        )

        @self.type_dd.on_update
        def _(event: viser.GuiEvent) -> None:
            if event.client is not None:
                name = self.type_dd.value
                tab.submit(lambda: self._select_type(name), "grasp type", busy=False)

        @self.region_dd.on_update
        def _(event: viser.GuiEvent) -> None:
            if event.client is not None:
                name = self.region_dd.value
                tab.submit(lambda: self._select_region(name), "region", busy=False)

        @self.pick_mode.on_update
        def _(event: viser.GuiEvent) -> None:
            self._set_pick_mode(self.pick_mode.value)

    @property
    def _editor(self) -> TaxonomyEditor:
        return self.tab.session.editor

    def show_taxonomy(self) -> None:
        """The controls and the readout at the session's taxonomy."""
        s = self.tab.session
        e = s.editor
        with self.tab.client.atomic():
            self.type_dd.options = e.taxonomy.grasp_type_names
            self.type_dd.value = e.grasp_type
            self.region_dd.options = e.taxonomy.region_names(e.grasp_type)
            self.region_dd.value = e.region
            self.link_dd.options = s.gripper.link_names
            if self.link_dd.value not in s.gripper.link_names:
                self.link_dd.value = s.gripper.link_names[0]
            description = e.taxonomy.grasp_types[e.grasp_type].description
            counts = ", ".join(
                f"{r} {int(e.taxonomy.region_mask(e.grasp_type, r).sum())}"
                for r in e.taxonomy.region_names(e.grasp_type)
            )
            dirty = " · **unsaved edits**" if e.dirty else ""
            changed = e.changed_on_disk
            warning = (
                "\n\n⚠️ **The file changed on disk since this tab read it**: Reload taxonomy takes "
                "that version; Overwrite taxonomy file writes this tab's over it."
                if changed
                else ""
            )
            self.taxonomy_md.content = (
                f"{description}\n\nRegions (handprint points): {counts}; "
                f"{int(e.type_mask().sum())} of {len(e.selection)} admissible{dirty}\n\n"
                f"Undo steps: {len(e.history)} · file: `{e.path}`{warning}"
            )
            self.overwrite_button.visible = changed
            self.selection_md.content = f"{int(e.selection.sum())} points selected"

    def _select_type(self, name: str) -> None:
        self._editor.select_type(name)
        self.scene.enter_taxonomy_view()
        self.show_taxonomy()
        self.scene.draw_handprint()
        self.tab.status(f"grasp type **{name}**: admissible points black, the rest blue")

    def _select_region(self, name: str) -> None:
        self._editor.select_region(name)
        self.scene.enter_taxonomy_view()
        self.show_taxonomy()
        self.scene.draw_handprint()
        self.tab.status(f"region **{name}** of **{self._editor.grasp_type}** in {colors.REGION_NAME}")

    def _resample_examples(self) -> None:
        examples = self._editor.resample_examples(self.tab.session.hand.q)
        self.scene.enter_taxonomy_view()
        self.scene.draw_handprint()
        self.tab.status(f"{len(examples)} example contact points of **{self._editor.grasp_type}**")

    def _face_palm(self) -> None:
        """Look at the open hand from its grasping side, where the handprint points face the
        camera (the Taxonomy view: the object is hidden meanwhile)."""
        self.scene.enter_taxonomy_view()
        self.scene.frame_camera(force=True)
        self.tab.status("camera on the grasping side of the open hand")

    def _edit(self, action: Callable[[TaxonomyEditor], None], done: str = "") -> Callable[[], None]:
        """A job running a taxonomy edit; a refused edit shows its reason and changes nothing."""

        def job() -> None:
            try:
                action(self._editor)
            except (TaxonomyError, WorkbenchError) as exc:
                self.tab.status(f"**edit refused:** {message_of(exc)}", error=True)
                return
            self.scene.enter_taxonomy_view()
            self.show_taxonomy()
            self.scene.draw_handprint()
            self.tab.status(done or f"taxonomy edited ({len(self._editor.history)} undo steps)")

        return job

    def _clear_selection(self) -> None:
        self._editor.clear_selection()
        self.show_taxonomy()
        self.scene.draw_handprint()
        self.tab.status("selection cleared")

    def _save_taxonomy(self, overwrite: bool = False) -> None:
        try:
            path = self._editor.save(overwrite)
        finally:
            self.show_taxonomy()
        verb = "overwritten" if overwrite else "saved"
        self.tab.status(f"taxonomy {verb}: `{path}` (previous version in `{path.name}.bak`)")

    def _set_pick_mode(self, mode: str) -> None:
        scene = self.scene.scene
        scene.remove_click_callback("all")
        scene.remove_rect_select_callback("all")
        # The palm gizmo is drawn over the handprint: a pick there would move the palm instead.
        self.scene.palm.visible = mode == "off"
        if mode == "click":
            scene.on_click()(self._on_click)
        elif mode == "rectangle":
            scene.on_rect_select()(self._on_rect)
        if mode != "off":

            def job() -> None:
                self.scene.enter_taxonomy_view()
                self.scene.draw_handprint()

            self.tab.worker.submit_latest("draw_handprint", job, label="redraw")
            how = (
                "click a point to toggle it"
                if mode == "click"
                else "drag a rectangle to add the points facing you (Pick points: off to orbit again)"
            )
            self.tab.status(f"picking handprint points: {how}")
        else:
            self.tab.status("picking off: dragging orbits the camera")

    def _on_click(self, event: viser.SceneClickEvent) -> None:
        origin, direction = np.array(event.ray_origin), np.array(event.ray_direction)

        def job() -> None:
            points, normals = self.tab.session.hand.handprint_in_world(self.scene.shown_q())
            hit = pick_on_ray(points, origin, direction, radius=0.004, normals=normals)
            if hit is None:
                hit = pick_on_ray(points, origin, direction, radius=0.004)
            if hit is not None:
                self._editor.select_points([hit], "toggle")
                self.show_taxonomy()
                self.scene.draw_handprint()

        self.tab.submit(job, "pick", busy=False)

    def _on_rect(self, event: viser.SceneRectSelectEvent) -> None:
        cam = self.tab.client.camera
        camera = CameraView(np.array(cam.wxyz), np.array(cam.position), float(cam.fov), float(cam.aspect))

        def job() -> None:
            points, normals = self.tab.session.hand.handprint_in_world(self.scene.shown_q())
            picked = select_in_rect(points, camera, event.screen_min, event.screen_max, normals=normals)
            self._editor.select_points(picked, "add")
            self.show_taxonomy()
            self.scene.draw_handprint()
            self.tab.status(f"{len(picked)} points added to the selection")

        self.tab.submit(job, "pick", busy=False)
