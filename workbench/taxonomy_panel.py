"""The Taxonomy tab: browse and edit the grasp types' regions by picking handprint points."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import viser

from goag.hand.taxonomy import TaxonomyError

from . import colors
from .picking import CameraView, pick_on_ray, select_in_rect
from .state import WorkbenchError
from .view_base import ViewBase, _message

PICK_MODES = ("off", "click", "rectangle")
"""How handprint points are picked for taxonomy edits."""


class TaxonomyPanel(ViewBase):
    """The Taxonomy tab."""

    def _build_taxonomy_tab(self) -> None:
        gui, s = self.gui, self.session
        self.type_dd = gui.add_dropdown("Grasp type", s.taxonomy.grasp_type_names, initial_value=s.grasp_type)
        self.region_dd = gui.add_dropdown(
            "Region", s.taxonomy.region_names(s.grasp_type), initial_value=s.region
        )
        self.taxonomy_md = gui.add_markdown("")
        self._button("Resample examples", self._resample_examples)
        with gui.add_folder("Edit regions"):
            self.pick_mode = gui.add_dropdown("Pick points", PICK_MODES, initial_value="off")
            self.selection_md = gui.add_markdown("0 points selected")
            self._button("Face the palm", self._face_palm, busy=False)
            self._button("Add selection to region", lambda: self._edit(self.session.add_selection_to_region))
            self._button(
                "Remove selection from region", lambda: self._edit(self.session.remove_selection_from_region)
            )
            self._button("Clear selection", self._clear_selection)
            self.new_region_text = gui.add_text("New region name", "")
            self._button(
                "Add selection as new region",
                lambda: self._edit(
                    lambda: self.session.add_selection_to_region(self.new_region_text.value.strip())
                ),
            )
            self._button("Delete region", lambda: self._edit(self.session.delete_region))
            self.link_dd = gui.add_dropdown(
                "Link", s.gripper.link_names, initial_value=s.gripper.link_names[0]
            )
            self._button(
                "Add link to region",
                lambda: self._edit(lambda: self.session.add_link_to_region(self.link_dd.value)),
            )
            self._button(
                "Remove link from region",
                lambda: self._edit(lambda: self.session.remove_link_from_region(self.link_dd.value)),
            )
        with gui.add_folder("Grasp types"):
            self.type_name_text = gui.add_text("Type name", "")
            self._button(
                "New grasp type", lambda: self._edit(lambda: self.session.new_type(self.type_name_text.value))
            )
            self._button(
                "Rename grasp type",
                lambda: self._edit(lambda: self.session.rename_type(self.type_name_text.value)),
            )
            self._button("Delete grasp type", lambda: self._edit(self.session.delete_type))
        self._button("Undo", lambda: self._edit(self.session.undo, "undone"))
        self._button("Save taxonomy", self._save_taxonomy, color="green")
        self._button(
            "Reload taxonomy", lambda: self._edit(self.session.reload_taxonomy, "reloaded from file")
        )
        self.overwrite_button = self._button(
            "Overwrite taxonomy file", lambda: self._save_taxonomy(overwrite=True), color="red", visible=False
        )

        @self.type_dd.on_update
        def _(event: viser.GuiEvent) -> None:
            if event.client is not None:
                name = self.type_dd.value
                self.submit(lambda: self._select_type(name), "grasp type", busy=False)

        @self.region_dd.on_update
        def _(event: viser.GuiEvent) -> None:
            if event.client is not None:
                name = self.region_dd.value
                self.submit(lambda: self._select_region(name), "region", busy=False)

        @self.pick_mode.on_update
        def _(event: viser.GuiEvent) -> None:
            self._set_pick_mode(self.pick_mode.value)

    def _show_taxonomy(self) -> None:
        s = self.session
        with self.client.atomic():
            self.type_dd.options = s.taxonomy.grasp_type_names
            self.type_dd.value = s.grasp_type
            self.region_dd.options = s.taxonomy.region_names(s.grasp_type)
            self.region_dd.value = s.region
            self.link_dd.options = s.gripper.link_names
            if self.link_dd.value not in s.gripper.link_names:
                self.link_dd.value = s.gripper.link_names[0]
            description = s.taxonomy.grasp_types[s.grasp_type].description
            counts = ", ".join(
                f"{r} {int(s.taxonomy.region_mask(s.grasp_type, r).sum())}"
                for r in s.taxonomy.region_names(s.grasp_type)
            )
            dirty = " · **unsaved edits**" if s.taxonomy_dirty else ""
            changed = s.taxonomy_changed_on_disk
            warning = (
                "\n\n⚠️ **The file changed on disk since this tab read it**: Reload taxonomy takes "
                "that version; Overwrite taxonomy file writes this tab's over it."
                if changed
                else ""
            )
            self.taxonomy_md.content = (
                f"{description}\n\nRegions (handprint points): {counts}; "
                f"{int(s.type_mask().sum())} of {len(s.selection)} admissible{dirty}\n\n"
                f"Undo steps: {len(s.history)} · file: `{s.taxonomy_path}`{warning}"
            )
            self.overwrite_button.visible = changed
            self.selection_md.content = f"{int(s.selection.sum())} points selected"

    def _select_type(self, name: str) -> None:
        self.session.select_type(name)
        self._enter_taxonomy_view()
        self._show_taxonomy()
        self._draw_handprint()
        self.status(f"grasp type **{name}**: admissible points black, the rest blue")

    def _select_region(self, name: str) -> None:
        self.session.select_region(name)
        self._enter_taxonomy_view()
        self._show_taxonomy()
        self._draw_handprint()
        self.status(f"region **{name}** of **{self.session.grasp_type}** in {colors.REGION_NAME}")

    def _resample_examples(self) -> None:
        examples = self.session.resample_examples()
        self._enter_taxonomy_view()
        self._draw_handprint()
        self.status(f"{len(examples)} example contact points of **{self.session.grasp_type}**")

    def _edit(self, action: Callable[[], None], done: str = "") -> None:
        """Run a taxonomy edit; a refused edit shows its reason and changes nothing."""
        try:
            action()
        except (TaxonomyError, WorkbenchError) as exc:
            self.status(f"**edit refused:** {_message(exc)}", error=True)
            return
        self._enter_taxonomy_view()
        self._show_taxonomy()
        self._draw_handprint()
        self.status(done or f"taxonomy edited ({len(self.session.history)} undo steps)")

    def _clear_selection(self) -> None:
        self.session.clear_selection()
        self._show_taxonomy()
        self._draw_handprint()
        self.status("selection cleared")

    def _save_taxonomy(self, overwrite: bool = False) -> None:
        try:
            path = self.session.save_taxonomy(overwrite)
        finally:
            self._show_taxonomy()
        verb = "overwritten" if overwrite else "saved"
        self.status(f"taxonomy {verb}: `{path}` (previous version in `{path.name}.bak`)")

    def _set_pick_mode(self, mode: str) -> None:
        self.scene.remove_click_callback("all")
        self.scene.remove_rect_select_callback("all")
        # The palm gizmo is drawn over the handprint: a pick there would move the palm instead.
        self.palm.visible = mode == "off"
        if mode == "click":
            self.scene.on_click()(self._on_click)
        elif mode == "rectangle":
            self.scene.on_rect_select()(self._on_rect)
        if mode != "off":

            def job() -> None:
                self._enter_taxonomy_view()
                self._draw_handprint()

            self.worker.submit_latest("_draw_handprint", job, label="redraw")
            how = (
                "click a point to toggle it"
                if mode == "click"
                else "drag a rectangle to add the points facing you (Pick points: off to orbit again)"
            )
            self.status(f"picking handprint points: {how}")
        else:
            self.status("picking off: dragging orbits the camera")

    def _on_click(self, event: viser.SceneClickEvent) -> None:
        origin, direction = np.array(event.ray_origin), np.array(event.ray_direction)

        def job() -> None:
            points, normals = self.session.handprint_in_world(self._shown_q())
            hit = pick_on_ray(points, origin, direction, radius=0.004, normals=normals)
            if hit is None:
                hit = pick_on_ray(points, origin, direction, radius=0.004)
            if hit is not None:
                self.session.select_points([hit], "toggle")
                self._show_taxonomy()
                self._draw_handprint()

        self.submit(job, "pick", busy=False)

    def _on_rect(self, event: viser.SceneRectSelectEvent) -> None:
        cam = self.client.camera
        camera = CameraView(np.array(cam.wxyz), np.array(cam.position), float(cam.fov), float(cam.aspect))

        def job() -> None:
            points, normals = self.session.handprint_in_world(self._shown_q())
            picked = select_in_rect(points, camera, event.screen_min, event.screen_max, normals=normals)
            self.session.select_points(picked, "add")
            self._show_taxonomy()
            self._draw_handprint()
            self.status(f"{len(picked)} points added to the selection")

        self.submit(job, "pick", busy=False)
