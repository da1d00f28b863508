"""What the panels of a workbench tab share: the tab's state and GUI handles, the job plumbing
(submit, status line, buttons that disable while busy) and the calls one panel makes of another.

:class:`~workbench.app.ClientView` is made of one class per panel (scene, gripper, taxonomy,
object, planning), each a :class:`ViewBase`; the annotations below are the contract between them.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np
import viser
import viser.transforms as vtf

from goag.hand.taxonomy import TaxonomyError

from .state import Session, WorkbenchError
from .worker import SessionWorker

if TYPE_CHECKING:
    from .app import WorkbenchConfig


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


class ViewBase:
    """The state and plumbing every panel of a tab uses."""

    # State and GUI handles the panels share (set by ClientView.__init__ and the panels' builders).
    _buttons: list[Any]
    _closed: bool
    _drag_end: float | None
    _in_taxonomy_tab: bool
    _joint_sliders: list[viser.GuiInputHandle]
    _last_live: float
    _last_plot: float
    _link_handles: list[Any]
    _optimised_buttons: list[Any]
    _planner_buttons: list[Any]
    _sync_lock: threading.Lock
    _taxonomy_view: bool
    auto_frame: Any
    back_out_button: Any
    busy_md: Any
    client: viser.ClientHandle
    colouring: Any
    config: WorkbenchConfig
    field_threshold: Any
    gui: Any
    hand_opacity: Any
    live: Any
    live_frames: int
    object_opacity: Any
    optimise_md: Any
    palm: Any
    palm_md: Any
    pose_latencies: list[float]
    scene: Any
    session: Session
    show_basis: Any
    show_field: Any
    show_hand: Any
    show_handprint: Any
    show_object: Any
    status_md: Any
    upload: Any
    worker: SessionWorker

    # What one panel calls of another (defined by the panel named).
    _after_q: Callable[[], None]  # gripper_panel
    _clear_results: Callable[[], None]  # planning_panel
    _draw_all: Callable[[], None]  # scene_view
    _draw_links: Callable[[], None]  # scene_view
    _draw_basis: Callable[[], None]  # scene_view
    _draw_handprint: Callable[[], None]  # scene_view
    _draw_object: Callable[[], None]  # scene_view
    _draw_prediction: Callable[[], None]  # scene_view
    _end_replay_view: Callable[[], None]  # scene_view
    _face_palm: Callable[[], None]  # scene_view
    _frame_camera: Callable[..., None]  # scene_view
    _place_palm: Callable[[], None]  # scene_view
    _pose_links: Callable[..., None]  # scene_view
    _predict_live: Callable[[], None]  # planning_panel
    _show_object_info: Callable[[], None]  # object_panel
    _show_planner: Callable[[], None]  # planning_panel
    _show_prediction: Callable[[], None]  # planning_panel
    _show_replay_sample: Callable[[int], None]  # scene_view
    _show_taxonomy: Callable[[], None]  # taxonomy_panel
    _shown_q: Callable[[], np.ndarray]  # scene_view
    _stop_replay: Callable[[], None]  # planning_panel
    _style_hand: Callable[[], None]  # scene_view

    def submit(self, fn: Callable[[], Any], label: str, busy: bool = True) -> Any:
        """Queue a job on this tab's worker."""
        return self.worker.submit(fn, label=label, busy=busy)

    def _on_busy(self, busy: bool, label: str) -> None:
        if not self._closed:
            self._sync_buttons()

    def _on_activity(self, label: str | None) -> None:
        """The busy line: what the tab's worker is doing, until it is done."""
        if not self._closed:
            self.busy_md.content = f"*working: {label}…*" if label else "*ready*"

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
        """While the user works in the Taxonomy tab: the open hand alone, its handprint coloured by
        the shown grasp type (the "Colour handprint by" option is left as the user set it), the
        object, the contact field and the contacts hidden, the camera on the palm."""
        if self._taxonomy_view:
            return
        self._stop_replay()
        self._taxonomy_view = True
        self._redraw_scene()

    def _leave_taxonomy_view(self) -> None:
        """Back to the grasp once the user acts outside the Taxonomy tab (viser reports no tab
        switch, so the first action elsewhere is when the tab was left)."""
        if self._taxonomy_view:
            self._taxonomy_view = False
            self._redraw_scene()

    def _redraw_scene(self) -> None:
        with self.client.atomic():
            self._draw_object()
            self._pose_links()
            self._style_hand()
            self._draw_handprint()
            self._draw_prediction()
        self._frame_camera()

    def _sync_buttons(self) -> None:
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
