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
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import viser

from goag.hand.gripper import GRIPPERS_ROOT
from goag.plan.planner import PlannerConfig

from .gripper_panel import GripperPanel
from .object_panel import ObjectPanel
from .planning_panel import PlanningPanel
from .scene_view import SceneView
from .state import DEMO_OBJECTS, PlannerLoader, Resources, Session, pretrained_planner_loader
from .taxonomy_panel import TaxonomyPanel
from .worker import SessionWorker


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
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    """Planner settings, each a flag as ``goag plan`` takes them (``--planner.tau 0.7``)."""


def _give_memory_back() -> None:
    """Collect a closed tab's objects and hand the freed heap back to the system: glibc keeps
    freed pages otherwise (docs/results/journal.md, "workbench memory")."""
    gc.collect()
    try:
        ctypes.CDLL(None).malloc_trim(0)
    except (OSError, AttributeError):  # not glibc: nothing to trim
        pass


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
            # Give the memory back once the tab's last job has ended and let go of it.
            threading.Thread(
                target=self._release, args=(view.worker,), name="goag-release", daemon=True
            ).start()

    @staticmethod
    def _release(worker: SessionWorker) -> None:
        worker.join(timeout=300.0)
        _give_memory_back()

    def stop(self) -> None:
        """Stop every session's worker and the server."""
        with self._lock:
            views = list(self.views.values())
            self.views.clear()
        for view in views:
            view.close()
        self.server.stop()


class ClientView(PlanningPanel, ObjectPanel, TaxonomyPanel, GripperPanel, SceneView):
    """One tab: its session, its worker, and its GUI and scene handles; each panel's controls and
    callbacks live in its own module (``workbench/*_panel.py``, ``scene_view.py``)."""

    def __init__(self, client: viser.ClientHandle, resources: Resources, config: WorkbenchConfig):
        self.client = client
        self.config = config
        self.gui = client.gui
        self.scene = client.scene
        self.worker = SessionWorker(
            f"goag-session-{client.client_id}", self._on_busy, self._on_error, self._on_activity
        )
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
        self.submit(self._first_prediction, "first prediction (building the object's field)")

    def _first_prediction(self) -> None:
        self._predict_live()
        self._frame_camera()

    def close(self) -> None:
        self._closed = True
        self._stop_replay()
        self.worker.close()
        self.session.close()

    def _build_gui(self) -> None:
        gui = self.gui
        gui.add_markdown("**goag workbench**: dexterous grasps learnt from the gripper alone")
        self.status_md = gui.add_markdown("Ready.")
        self.busy_md = gui.add_markdown("*ready*")
        self.auto_frame = gui.add_checkbox("Frame the view", True)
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

        @self.auto_frame.on_update
        def _(event: viser.GuiEvent) -> None:
            if event.client is not None and self.auto_frame.value:
                self.worker.submit_latest("frame", self._frame_camera, label="framing the view")


def run(config: WorkbenchConfig) -> Workbench:
    """Start a workbench (the server runs in background threads; call ``stop()`` to end it)."""
    return Workbench(config)
