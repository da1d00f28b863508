"""What every panel of a browser tab uses: the client, the tab's session and worker, the status
lines, and the buttons that disable while the worker is busy (:class:`Tab`)."""

from __future__ import annotations

import threading
from collections.abc import Callable
from concurrent.futures import Future
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
import viser
import viser.transforms as vtf

from goag.hand.taxonomy import TaxonomyError

from .state import Session, WorkbenchError
from .worker import SessionWorker

if TYPE_CHECKING:
    from .app import WorkbenchConfig

ButtonKind = Literal["", "planner", "optimised"]
"""When a button is enabled besides "not busy": always, with a planner, with an optimised grasp."""


def pose_of(T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(4, 4) → (wxyz, position) for viser."""
    return vtf.SO3.from_matrix(T[:3, :3]).wxyz, T[:3, 3].copy()


def message_of(exc: BaseException) -> str:
    """An exception's message for the status line."""
    return str(exc).strip() or type(exc).__name__


def palm_warning(depth: float) -> str:
    """What the panels say when the palm is ``depth`` [m] inside the object."""
    return (
        f"the palm is {1000 * depth:.1f} mm inside the object: the optimiser moves only the fingers, "
        "so the hand cannot close from here. **Back the palm out** (Object tab) moves it back along "
        "its normal until it is clear"
    )


class Tab:
    """One browser tab's plumbing: its :class:`~workbench.state.Session`, the
    :class:`~workbench.worker.SessionWorker` its jobs run on, the status and busy lines (built
    here, at the top of the panel) and the buttons, enabled from the busy state and what the
    session has."""

    def __init__(self, client: viser.ClientHandle, session: Session, config: WorkbenchConfig) -> None:
        self.client = client
        self.gui = client.gui
        self.session = session
        self.config = config
        self.closed = False
        """Whether the tab was closed (nothing is drawn or sent after that)."""
        self._buttons: list[viser.GuiButtonHandle] = []
        self._needs: dict[int, ButtonKind] = {}
        self._disabled_while_busy: list[viser.GuiUploadButtonHandle] = []
        self._sync_lock = threading.Lock()
        self.gui.add_markdown("**goag workbench**: dexterous grasps learnt from the gripper alone")
        self.status_md = self.gui.add_markdown("Ready.")
        self.busy_md = self.gui.add_markdown("*ready*")
        self.worker = SessionWorker(
            f"goag-session-{client.client_id}", self._on_busy, self._on_error, self._on_activity
        )

    def submit(self, fn: Callable[[], Any], label: str, busy: bool = True) -> Future:
        """Queue a job on this tab's worker."""
        return self.worker.submit(fn, label=label, busy=busy)

    def status(self, text: str, error: bool = False) -> None:
        """Show a message in the panel's status line."""
        if self.closed:
            return
        self.status_md.content = ("⚠️ " if error else "") + text

    def button(
        self,
        label: str,
        job: Callable[[], Any],
        needs: ButtonKind = "",
        busy: bool = True,
        **kwargs: Any,
    ) -> viser.GuiButtonHandle:
        """A button that queues ``job``; disabled while the worker is busy and, by ``needs``,
        without a planner or an optimised grasp. ``kwargs`` go to ``gui.add_button``."""
        button = self.gui.add_button(label, **kwargs)

        @button.on_click
        def _(event: viser.GuiEvent) -> None:
            self.submit(job, label, busy=busy)

        self._buttons.append(button)
        self._needs[id(button)] = needs
        return button

    def disable_while_busy(self, handle: viser.GuiUploadButtonHandle) -> None:
        """Disable ``handle`` (not a :meth:`button`) while the worker is busy."""
        self._disabled_while_busy.append(handle)

    def sync_buttons(self) -> None:
        """Enable or disable the buttons from the current busy state and what the session has.

        Busy changes are reported from several threads; the lock and reading the state inside
        it make the last report win with the latest state."""
        with self._sync_lock:
            busy = self.worker.busy
            planning = self.session.planning
            for button in self._buttons:
                needs = self._needs[id(button)]
                disabled = busy
                if needs in ("planner", "optimised"):
                    disabled = disabled or not planning.has_planner
                if needs == "optimised":
                    disabled = disabled or planning.optimisation is None
                button.disabled = disabled
            for handle in self._disabled_while_busy:
                handle.disabled = busy

    def close(self) -> None:
        """The tab closed: stop its worker (after the running job) and let go of its session."""
        self.closed = True
        self.worker.close()
        self.session.close()

    def _on_busy(self, busy: bool, label: str) -> None:
        if not self.closed:
            self.sync_buttons()

    def _on_activity(self, label: str | None) -> None:
        """The busy line: what the tab's worker is doing, until it is done."""
        if not self.closed:
            self.busy_md.content = f"*working: {label}…*" if label else "*ready*"

    def _on_error(self, label: str, exc: BaseException, trace: str) -> None:
        if isinstance(exc, WorkbenchError | TaxonomyError):
            self.status(f"**{label} refused:** {message_of(exc)}", error=True)
        else:
            print(trace)
            self.status(f"**{label} failed:** {type(exc).__name__}: {message_of(exc)}", error=True)
