"""The goag workbench: a viser app over goag's public API.

:class:`Workbench` runs one viser server; every browser tab that connects gets its own
:class:`ClientView`, which owns a :class:`~workbench.state.Session` (what the tab looks at and
edits), a :class:`~workbench.worker.SessionWorker` (where the heavy work runs, one job at a time)
and the tab's own GUI and scene handles (``client.gui`` / ``client.scene``), so that tabs never
see each other's state. Callbacks only read the GUI and queue jobs; jobs update the session and
then redraw. Buttons are disabled while a busy job is queued or running.

Scene: the world frame is the object frame. ``/palm`` is a transform gizmo at ``T_object_palm``;
everything in the palm frame (links, handprint, basis points, contact field, contacts) lives
under it, so a drag moves them in the browser at once, and the server recomputes the contact
field for the new pose.
"""

from __future__ import annotations

import ctypes
import gc
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import viser
import viser.transforms as vtf
import viser.uplot

from goag.hand.gripper import GRIPPERS_ROOT
from goag.hand.taxonomy import TaxonomyError

from . import colors
from .picking import CameraView, pick_on_ray, select_in_rect
from .state import (
    DEFAULT_PROTOCOL,
    DEMO_OBJECTS,
    ENERGY_TERMS,
    WEIGHTED_TERMS,
    Optimisation,
    PlannerLoader,
    Resources,
    Session,
    WorkbenchError,
    pretrained_planner_loader,
)
from .worker import SessionWorker

UPLOADED = "uploaded: "
"""Prefix of the object dropdown's entry for the tab's uploaded object."""
PICK_MODES = ("off", "click", "rectangle")
"""How handprint points are picked for taxonomy edits."""
HANDPRINT_COLOURING = ("link", "grasp type")
"""What the handprint's colours show."""
_ENERGY_COLOURS = ("#222222", "#d62728", "#1f77b4", "#ff7f0e", "#2ca02c")
_PLOT_LABELS = ("E", "λd·dist", "λp·pen", "λs·spen", "λj·joints")
_TERM_NAMES = {
    "dist": "E_dist, contact distance [m²]",
    "pen": "E_pen, penetration [m]",
    "spen": "E_spen, self-penetration [m²]",
    "joints": "E_j, joint limits",
}


@dataclass(frozen=True)
class WorkbenchConfig:
    """Options of the workbench (``launch_workbench.py`` exposes them on the command line)."""

    gripper: str = "allegro"
    """Gripper shown when a tab opens (a name under ``grippers_root``)."""
    object: str = "mug"
    """Object shown when a tab opens: a demo object name or a mesh / point-cloud path."""
    host: str = "127.0.0.1"
    """Interface to serve on (``0.0.0.0`` exposes the workbench to the network)."""
    port: int = 8080
    """Port to serve on."""
    grippers_root: Path = GRIPPERS_ROOT
    """Folder of gripper folders; taxonomy edits are saved into it."""
    objects_list: Path = DEMO_OBJECTS
    """Object-set file listing the demo objects."""
    max_upload_mb: float = 20.0
    """Largest accepted upload [MB]."""
    max_upload_faces: int = 500_000
    """Most triangles an uploaded mesh may have (preparing an object costs about 17 µs a face
    here: 5.6 s at 330 000 faces)."""
    live_interval: float = 0.05
    """Least time between two live redraws of the optimisation [s]."""
    plot_interval: float = 0.25
    """Least time between two redraws of the energy plot during an optimisation [s]."""
    seed: int = 0
    """Seed of each tab's latent and palm-pose samples."""
    planner: tuple[str, ...] = ()
    """Planner settings changed from the defaults, as ``goag plan --planner`` takes them
    (``field=value``, e.g. ``tau=0.7``)."""


def _give_memory_back() -> None:
    """Collect a closed tab's objects and hand the freed heap back to the system: glibc keeps
    freed pages otherwise (measured with four tabs on five objects: 687 MiB after they closed,
    425 MiB after the trim, 408 MiB before the first tab)."""
    gc.collect()
    try:
        ctypes.CDLL(None).malloc_trim(0)
    except (OSError, AttributeError):  # not glibc: nothing to trim
        pass


def _pose(T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(4, 4) → (wxyz, position) for viser."""
    return vtf.SO3.from_matrix(T[:3, :3]).wxyz, T[:3, 3].copy()


def _message(exc: BaseException) -> str:
    return str(exc).strip() or type(exc).__name__


def _palm_warning(depth: float) -> str:
    return (
        f"the palm is {1000 * depth:.1f} mm inside the object: the optimiser moves only the fingers, "
        "so the hand cannot close from here. **Back the palm out** (Object tab) moves it back along "
        "its normal until it is clear"
    )


def energy_table(result: Optimisation) -> str:
    """The final energy as a Markdown table: each term, its weight and the weighted term, the
    weighted terms summing to E."""
    rows = [
        f"| {_TERM_NAMES[k]} | {result.energies[k]:.4g} | × {result.weights[k]:g} | {result.weighted[k]:.4g} |"
        for k in WEIGHTED_TERMS
    ]
    return "\n".join(
        [
            "| term | value | weight | weighted |",
            "| :-- | --: | --: | --: |",
            *rows,
            f"| **E** (sum of the weighted terms) | | | **{result.energies['total']:.4g}** |",
        ]
    )


class Workbench:
    """The viser server and one :class:`ClientView` per connected tab."""

    def __init__(
        self, config: WorkbenchConfig = WorkbenchConfig(), planner_loader: PlannerLoader | None = None
    ):
        self.config = config
        self.resources = Resources(
            config.grippers_root,
            config.objects_list,
            planner_loader or pretrained_planner_loader(config.planner),
        )
        # Fail early (before serving) on a bad gripper or object name.
        self.resources.gripper(config.gripper)
        self.resources.demo_object(config.object)
        self.views: dict[int, ClientView] = {}
        self._lock = threading.Lock()
        self.server = viser.ViserServer(
            host=config.host, port=config.port, label="goag workbench", verbose=False
        )
        self.server.gui.configure_theme(control_width="large", show_share_button=False)
        self.server.scene.set_up_direction("+z")
        self.server.on_client_connect(self._connect)
        self.server.on_client_disconnect(self._disconnect)

    @property
    def url(self) -> str:
        return f"http://{self.config.host}:{self.server.get_port()}"

    def _connect(self, client: viser.ClientHandle) -> None:
        view = ClientView(client, self.resources, self.config)
        with self._lock:
            self.views[client.client_id] = view

    def _disconnect(self, client: viser.ClientHandle) -> None:
        with self._lock:
            view = self.views.pop(client.client_id, None)
        if view is not None:
            view.close()
            _give_memory_back()

    def stop(self) -> None:
        """Stop every session's worker and the server."""
        with self._lock:
            views = list(self.views.values())
            self.views.clear()
        for view in views:
            view.close()
        self.server.stop()


class ClientView:
    """One tab: its session, its worker, and its GUI and scene handles."""

    def __init__(self, client: viser.ClientHandle, resources: Resources, config: WorkbenchConfig):
        self.client = client
        self.config = config
        self.gui = client.gui
        self.scene = client.scene
        self.worker = SessionWorker(f"goag-session-{client.client_id}", self._on_busy, self._on_error)
        self.session = Session(
            resources,
            config.gripper,
            config.object,
            seed=config.seed,
            max_upload_bytes=int(config.max_upload_mb * 2**20),
            max_upload_faces=config.max_upload_faces,
        )
        self.pose_latencies: list[float] = []
        """Seconds from the end of each palm drag to the updated contact field being sent."""
        self.live_frames = 0
        """Optimiser steps drawn live during the last optimisation."""
        self._drag_end: float | None = None
        self._last_live = 0.0
        self._last_plot = 0.0
        self._link_handles: list[Any] = []
        self._joint_sliders: list[viser.GuiInputHandle] = []
        self._buttons: list[Any] = []
        self._planner_buttons: list[Any] = []
        self._optimised_buttons: list[Any] = []
        self._closed = False
        self._taxonomy_view = False
        self._in_taxonomy_tab = False
        self._sync_lock = threading.Lock()
        with client.atomic():
            self._build_gui()
            self._build_scene()
        self._frame_camera()
        self.submit(self._predict_live, "first prediction (building the object's field)")

    # Plumbing -----------------------------------------------------------------------------------

    def close(self) -> None:
        self._closed = True
        self.worker.close()
        self.session.close()

    def submit(self, fn: Callable[[], Any], label: str, busy: bool = True) -> Any:
        """Queue a job on this tab's worker."""
        return self.worker.submit(fn, label=label, busy=busy)

    def _on_busy(self, busy: bool, label: str) -> None:
        if not self._closed:
            self._sync_buttons(label)

    def _on_error(self, label: str, exc: BaseException, trace: str) -> None:
        if isinstance(exc, WorkbenchError | TaxonomyError):
            self.status(f"**{label} refused:** {_message(exc)}", error=True)
        else:
            print(trace)
            self.status(f"**{label} failed:** {type(exc).__name__}: {_message(exc)}", error=True)

    def status(self, text: str, error: bool = False) -> None:
        """Show a message in the panel's status line."""
        if self._closed:
            return
        self.status_md.content = ("⚠️ " if error else "") + text

    def _button(
        self, label: str, fn: Callable[[], Any], kind: str = "", busy: bool = True, **kwargs: Any
    ) -> Any:
        button = self.gui.add_button(label, **kwargs)
        job = fn if self._in_taxonomy_tab else self._outside_taxonomy(fn)

        @button.on_click
        def _(event: viser.GuiEvent) -> None:
            self.submit(job, label, busy=busy)

        self._buttons.append(button)
        if kind == "planner":
            self._planner_buttons.append(button)
        elif kind == "optimised":
            self._planner_buttons.append(button)
            self._optimised_buttons.append(button)
        return button

    def _redraw_on(self, handle: Any, draw: Callable[[], None]) -> None:
        """Redraw (a coalescing job) when the user changes a display option (of a tab other than
        Taxonomy: the hand's normal colouring comes back)."""
        job = self._outside_taxonomy(draw)

        @handle.on_update
        def _(event: viser.GuiEvent) -> None:
            if event.client is not None:
                self.worker.submit_latest(draw.__name__, job, label="redraw")

    def _outside_taxonomy(self, fn: Callable[[], Any]) -> Callable[[], Any]:
        """``fn`` as a job of a control outside the Taxonomy tab: it first ends the taxonomy view."""

        def job() -> Any:
            self._leave_taxonomy_view()
            return fn()

        return job

    def _enter_taxonomy_view(self) -> None:
        """Colour the handprint by the shown grasp type while the user works in the Taxonomy tab
        (the "Colour handprint by" option is left as the user set it)."""
        self._taxonomy_view = True

    def _leave_taxonomy_view(self) -> None:
        """Back to the handprint's own colouring once the user acts outside the Taxonomy tab (viser
        reports no tab switch, so the first action elsewhere is when the tab was left)."""
        if self._taxonomy_view:
            self._taxonomy_view = False
            self._draw_handprint()

    def _sync_buttons(self, label: str = "") -> None:
        """Enable or disable the buttons from the current busy state and what the session has.

        Busy changes are reported from several threads; the lock and reading the state inside
        it make the last report win with the latest state."""
        with self._sync_lock:
            busy = self.worker.busy
            session = self.session
            for button in self._buttons:
                disabled = busy
                if button in self._planner_buttons:
                    disabled = disabled or not session.has_planner
                if button in self._optimised_buttons:
                    disabled = disabled or session.optimisation is None
                button.disabled = disabled
            self.upload.disabled = busy
            self.busy_md.content = f"*working: {label}…*" if busy else "*ready*"

    # GUI ----------------------------------------------------------------------------------------

    def _build_gui(self) -> None:
        gui = self.gui
        gui.add_markdown("**goag workbench**: dexterous grasps learnt from the gripper alone")
        self.status_md = gui.add_markdown("Ready.")
        self.busy_md = gui.add_markdown("*ready*")
        tabs = gui.add_tab_group()
        with tabs.add_tab("Gripper", icon=viser.Icon.HAND_STOP):
            self._build_gripper_tab()
        with tabs.add_tab("Taxonomy", icon=viser.Icon.CATEGORY):
            self._in_taxonomy_tab = True
            self._build_taxonomy_tab()
            self._in_taxonomy_tab = False
        with tabs.add_tab("Object", icon=viser.Icon.CUBE):
            self._build_object_tab()
        with tabs.add_tab("Predict", icon=viser.Icon.SPARKLES):
            self._build_predict_tab()
        with tabs.add_tab("Optimise", icon=viser.Icon.ADJUSTMENTS):
            self._build_optimise_tab()
        self._sync_buttons()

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

    def _build_predict_tab(self) -> None:
        gui = self.gui
        self.planner_md = gui.add_markdown("")
        self.live = gui.add_checkbox("Live prediction", True, hint="Recompute ĉ while the palm gizmo moves")
        self.show_field = gui.add_checkbox("Show contact field ĉ", True)
        self.field_threshold = gui.add_slider("Show ĉ above", 0.0, 1.0, 0.05, 0.5)
        self._button("Resample z", self._resample_z, kind="planner")
        self._button("Check force closure", self._check_force_closure, kind="planner")
        self.prediction_md = gui.add_markdown("")
        self.legend = gui.add_html("")
        self._redraw_on(self.show_field, self._draw_prediction)
        self._redraw_on(self.field_threshold, self._draw_prediction)

    def _build_optimise_tab(self) -> None:
        gui = self.gui
        self._button("Optimise", self._optimise, kind="planner")
        empty = np.zeros(1)
        self.plot = gui.add_uplot(
            data=(empty,) * (1 + len(ENERGY_TERMS)),
            series=(
                viser.uplot.Series(label="step"),
                *(
                    viser.uplot.Series(label=label, stroke=colour, width=2)
                    for label, colour in zip(_PLOT_LABELS, _ENERGY_COLOURS, strict=True)
                ),
            ),
            title="log10 of E and its weighted terms per step",
            scales={"x": viser.uplot.Scale(time=False, auto=True), "y": viser.uplot.Scale(auto=True)},
            aspect=1.4,
        )
        self.optimise_md = gui.add_markdown("")
        protocols = Session.physics_protocols()
        self.protocol_dd = gui.add_dropdown(
            "Physics protocol",
            tuple(protocols),
            initial_value=DEFAULT_PROTOCOL,
            hint="The physics test's constants (goag.eval.sim.PROTOCOLS); see 'About the protocol'",
        )
        with gui.add_folder("About the protocol", expand_by_default=False):
            self.protocol_md = gui.add_markdown(protocols[DEFAULT_PROTOCOL].describe())
        self._button("Physics test", self._simulate, kind="optimised")
        self.physics_bar = gui.add_progress_bar(0.0, visible=False, animated=True)
        self.physics_md = gui.add_markdown("")

        @self.protocol_dd.on_update
        def _(event: viser.GuiEvent) -> None:
            self.protocol_md.content = Session.physics_protocols()[self.protocol_dd.value].describe()

        self._button("Export grasp", self._export, kind="optimised")

    # Scene --------------------------------------------------------------------------------------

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

    # Panel texts --------------------------------------------------------------------------------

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

    def _show_object_info(self) -> None:
        obj = self.session.obj
        kind = (
            f"mesh, {len(obj.mesh.faces)} faces"
            if obj.mesh is not None
            else f"point cloud, {len(obj.points)} points"
        )
        ext = " × ".join(f"{100 * e:.1f}" for e in obj.extent)
        self.object_md.content = f"**{self.session.object_label}** ({kind}), {ext} cm"

    def _show_planner(self) -> None:
        s = self.session
        if s.has_planner:
            self.planner_md.content = f"Planner for **{s.gripper_name}** loaded."
        else:
            self.planner_md.content = s.planner_message
            self.optimise_md.content = s.planner_message
        self._sync_buttons()

    def _show_prediction(self) -> None:
        s = self.session
        p = s.prediction
        if p is None:
            self.prediction_md.content = "No prediction." if s.has_planner else ""
            self.legend.content = ""
            return
        if p.force_closure is None:
            fc = "force closure: not checked"
        else:
            verdict = "**passes**" if p.force_closure else "**fails**"
            fc = f"force closure {verdict} (margin {p.margin:.3g}) after {p.tries} tr{'y' if p.tries == 1 else 'ies'}"
        drag = f" · last drag → field {1000 * self.pose_latencies[-1]:.0f} ms" if self.pose_latencies else ""
        self.prediction_md.content = (
            f"Prediction `{p.digest}`: {len(p.index)} contacts, max ĉ {p.contact.max():.2f}\n\n"
            f"{fc}\n\nencode + decode {1000 * p.latency:.0f} ms{drag}"
        )
        names = self.session.gripper.link_names
        palette = colors.link_colors(len(names))
        used = sorted(set(int(i) for i in p.links))
        self.legend.content = " ".join(
            f'<span style="color:{colors.hex_color(palette[i])};font-size:0.8em">◆ {names[i]}</span>'
            for i in used
        )

    # Jobs (run on the worker) -------------------------------------------------------------------

    def _set_gripper(self, name: str) -> None:
        self.status(f"loading gripper {name}…")
        try:
            self.session.set_gripper(name)
        except Exception:
            self.gripper_dd.value = self.session.gripper_name
            raise
        with self.client.atomic():
            self._build_joint_sliders()
            self._draw_all()
        self._predict_live()
        self.status(
            f"gripper **{name}**: {len(self.session.joint_names)} joints, "
            f"{len(self.session.gripper.link_names)} links"
        )

    def _open_hand(self) -> None:
        self.session.open_hand()
        self._after_q()
        self.status("hand opened (the gripper's open joint values)")

    def _on_joint_slider(self, event: viser.GuiEvent) -> None:
        if event.client is None:
            return
        self.worker.submit_latest("joints", self._apply_sliders, label="joints")

    def _apply_sliders(self) -> None:
        self._leave_taxonomy_view()
        self.session.set_q(np.array([s.value for s in self._joint_sliders]))
        self._pose_links()
        self._draw_handprint()

    def _after_q(self) -> None:
        with self.client.atomic():
            for slider, value in zip(self._joint_sliders, self.session.q, strict=True):
                slider.value = float(value)
            self._pose_links()
            self._draw_handprint()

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
        self.status(f"region **{name}** of **{self.session.grasp_type}** in dark green")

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
        if mode == "click":
            self.scene.on_click()(self._on_click)
        elif mode == "rectangle":
            self.scene.on_rect_select()(self._on_rect)
        if mode != "off":
            self._enter_taxonomy_view()
            self.worker.submit_latest("_draw_handprint", self._draw_handprint, label="redraw")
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
            points, normals = self.session.handprint_in_world()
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
            points, normals = self.session.handprint_in_world()
            picked = select_in_rect(points, camera, event.screen_min, event.screen_max, normals=normals)
            self.session.select_points(picked, "add")
            self._show_taxonomy()
            self._draw_handprint()
            self.status(f"{len(picked)} points added to the selection")

        self.submit(job, "pick", busy=False)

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
        with self.client.atomic():
            self._show_object_choice()
            self._draw_object()
            self._place_palm()
            self._show_object_info()
            self.optimise_md.content = ""
        self._after_q()
        self._frame_camera()
        if self.session.has_planner:
            self.status("first prediction for this object (building its field)…")
        self._predict_live()

    def _sample_pose(self) -> None:
        self.session.sample_palm_pose()
        self._place_palm()
        self._predict_live()
        depth = self.session.palm_penetration()
        self.status(
            f"palm pose {self.session.pose_seed} sampled on the dilated hull of **{self.session.object_label}**"
            + (f"; {_palm_warning(depth)}" if depth > 0 else ""),
            error=depth > 0,
        )

    def _back_palm_out(self) -> None:
        depth = self.session.palm_penetration()
        moved = self.session.back_palm_out()
        self._place_palm()
        self._predict_live()
        if moved > 0:
            self.status(
                f"palm backed out {1000 * moved:.1f} mm along its normal (it was {1000 * depth:.1f} mm "
                f"inside the object; now {1000 * self.session.palm_clearance():.1f} mm clear)"
            )
        else:
            self.status("the palm is clear of the object already")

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

    def _predict_live(self) -> None:
        if not self.session.has_planner:
            return
        self.session.predict()
        self._draw_prediction()

    def _resample_z(self) -> None:
        p = self.session.resample_latent()
        self._draw_prediction()
        verdict = "passes" if p.force_closure else "fails"
        self.status(f"new latent: force closure {verdict} after {p.tries} tr{'y' if p.tries == 1 else 'ies'}")

    def _check_force_closure(self) -> None:
        p = self.session.check_force_closure()
        self._draw_prediction()
        verdict = "passes" if p.force_closure else "fails"
        self.status(f"force closure of prediction `{p.digest}` {verdict} (margin {p.margin:.3g})")

    def _optimise(self) -> None:
        self.live_frames = 0
        self._last_live = self._last_plot = 0.0
        rows: list[dict[str, float]] = []
        self.optimise_md.content = "optimising…"
        depth = self.session.palm_penetration()
        if depth > 0:
            self.status(f"optimising although {_palm_warning(depth)}", error=True)

        def on_step(step: int, q: np.ndarray, energies: dict[str, float]) -> None:
            rows.append(energies)
            now = time.perf_counter()
            if now - self._last_live >= self.config.live_interval:
                self._last_live = now
                self.live_frames += 1
                self._pose_links(q)
                self.optimise_md.content = f"step {step}: E = {energies['total']:.4g}"
            if now - self._last_plot >= self.config.plot_interval:
                self._last_plot = now
                self._plot(rows)

        result = self.session.optimise(on_step)
        self._plot(rows)
        self._after_q()
        self._place_palm()
        rate = result.steps / result.seconds if result.seconds > 0 else float("nan")
        kept = "the start" if result.best_step == 0 else f"step {result.best_step}"
        self.optimise_md.content = (
            f"**Final grasp** after {result.steps} steps ({result.seconds:.1f} s, {rate:.0f} steps/s, "
            f"{self.live_frames} shown live); lowest energy at {kept}\n\n"
            f"{energy_table(result)}\n\n"
            f"penetration {1000 * result.penetration:.1f} mm · contact distance {1000 * result.contact_distance:.1f} mm"
        )
        self._sync_buttons()
        depth = self.session.palm_penetration()
        if depth > 0:
            self.status(f"optimisation done, but {_palm_warning(depth)}", error=True)
        else:
            self.status("optimisation done: final grasp shown")

    def _plot(self, rows: list[dict[str, float]]) -> None:
        """log10 of E and of each weighted term per step, the parts that sum to E (a zero term sits
        on the floor, -6)."""
        if not rows:
            return
        weights = {"total": 1.0, **self.session.energy_weights}
        steps = np.arange(len(rows), dtype=np.float64)
        columns = [
            np.log10(np.maximum(weights[k] * np.array([r[k] for r in rows]), 1e-6)) for k in ENERGY_TERMS
        ]
        self.plot.data = (steps, *columns)

    def _simulate(self) -> None:
        name = self.protocol_dd.value
        protocol = Session.physics_protocols()[name]
        start = time.perf_counter()
        phase = ["starting", start]
        done = threading.Event()

        def on_phase(what: str) -> None:
            phase[:] = [what, time.perf_counter()]

        def progress(text: str) -> None:
            self.physics_md.content = text  # beside the button: the status line may be scrolled away
            self.status(text)

        def show_progress() -> None:
            """Every half second until the test ends: what it is doing and for how long."""
            while not done.wait(0.5):
                now = time.perf_counter()
                if phase[0] == "decomposing":
                    limit = protocol.coacd_timeout
                    self.physics_bar.value = min(99.0, 100.0 * (now - phase[1]) / limit)
                    progress(
                        f"physics test ({name}): decomposing the object into convex parts with CoACD, "
                        f"{now - phase[1]:.0f} s so far (the first physics test of an object only: "
                        f"cached on disk after; at most {limit:.0f} s, then its convex hull is used)"
                    )
                elif phase[0] == "simulating":
                    self.physics_bar.visible = False
                    progress(
                        f"physics test ({name}): simulating the grasp in MuJoCo, {now - start:.0f} s in all"
                    )

        progress(f"physics test ({name}) starting…")
        self.physics_bar.value, self.physics_bar.visible = 0.0, True
        ticker = threading.Thread(target=show_progress, name="physics-progress", daemon=True)
        ticker.start()
        try:
            run = self.session.simulate(name, on_phase)
        finally:
            done.set()
            ticker.join()
            self.physics_bar.visible = False
            self.physics_md.content = ""
        r = run.result
        verdict = "holds" if r.success else "slips"
        strict = "passes" if r.strict_success else "fails"
        parts = len(run.decomposition)
        shape = f"{run.decomposition.method}, {parts} part{'s' if parts != 1 else ''}"
        self.optimise_md.content += (
            f"\n\n**Physics ({r.protocol})**: the grasp {verdict} (strict: {strict}); "
            f"max displacement {1000 * r.max_displacement:.1f} mm, initial penetration "
            f"{1000 * r.initial_penetration:.1f} mm, {r.contacts} contacts; "
            f"**{run.seconds:.1f} s** in all: collision shape {run.preparation_seconds:.1f} s ({shape}), "
            f"simulation {r.wall_time:.1f} s"
        )
        self.status(f"physics test ({r.protocol}) done in {run.seconds:.1f} s: the grasp {verdict}")

    def _export(self) -> None:
        files = self.session.export_grasp()
        for name, content in files.items():
            self.client.send_file_download(name, content, save_immediately=True)
        self.status("exported " + ", ".join(f"`{n}`" for n in files))


def run(config: WorkbenchConfig) -> Workbench:
    """Start a workbench (the server runs in background threads; call ``stop()`` to end it)."""
    return Workbench(config)
