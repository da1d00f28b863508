"""What one browser tab is looking at and editing: a :class:`Session`, free of viser, and the
:class:`Resources` that every session draws grippers, objects and planners from.

A session is composed of one part per role, each in its own module:

- :class:`~workbench.object_source.ObjectSource`: the object shown (demo objects, uploads);
- :class:`~workbench.hand_pose.HandPose`: the gripper's joint values and the palm pose, and the
  palm's clearance from the object;
- :class:`~workbench.taxonomy_editor.TaxonomyEditor`: the taxonomy being edited, its undo and save;
- :class:`~workbench.planning_session.PlanningSession`: the planner's stages, the physics test
  and its replay, export.

The session only does what involves several parts (a new gripper, a new object, a new palm pose).
Every number comes from goag's public API. A session is used from one thread at a time (its
worker, see ``worker.py``); the :class:`Resources` are shared by all sessions and are
thread-safe.

Frames: the scene's world frame is the **object frame**; ``T_object_palm`` places the palm (and
everything that lives in the palm frame: links, handprint, basis points, contacts) in it.
"""

from __future__ import annotations

import threading
import traceback
import weakref
from collections import OrderedDict
from collections.abc import Callable
from concurrent.futures import Future
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import torch

from goag.errors import GoagError
from goag.hand.gripper import GRIPPERS_ROOT, Gripper, available_grippers
from goag.hand.workspace import Workspace
from goag.plan.objects import (
    DEMO_OBJECTS,
    GraspObject,
    ObjectLoadError,
    load_object,
    load_object_set,
    resolve_object,
)
from goag.plan.palm_poses import sample_palm_poses

from .errors import WorkbenchError
from .hand_pose import PALM_CLEARANCE, HandPose
from .object_source import ObjectSource
from .planning_session import PlanningSession
from .taxonomy_editor import TaxonomyChangedOnDisk, TaxonomyEditor

if TYPE_CHECKING:
    from goag.eval.sim import GraspSimulator, ObjectSpec, PhysicsProtocol
    from goag.plan.planner import GraspPlanner, PlannerConfig, PreparedObject

__all__ = [
    "DEMO_OBJECTS",
    "PALM_CLEARANCE",
    "ObjectState",
    "PlannerLoader",
    "Resources",
    "Session",
    "TaxonomyChangedOnDisk",
    "WorkbenchError",
    "load_pretrained_planner",
    "no_weights_message",
    "pretrained_planner_loader",
]


def no_weights_message(gripper: str) -> str:
    """What the prediction panels say when a gripper has no planner loader at all."""
    return f"no trained weights for {gripper}: run `goag train --gripper {gripper}`"


PlannerLoader = Callable[[Gripper], "GraspPlanner"]
"""Builds the planner of a gripper (raises a ``GoagError`` when there are no weights)."""


def load_pretrained_planner(gripper: Gripper, cfg: PlannerConfig | None = None) -> GraspPlanner:
    """``GraspPlanner.from_pretrained`` with the weights in the gripper's folder (``weights/``) and
    these planner settings (default: the defaults)."""
    from goag.plan.planner import GraspPlanner, PlannerConfig

    cfg = PlannerConfig() if cfg is None else cfg
    return GraspPlanner.from_pretrained(gripper.name, cfg, root=gripper.folder.parent)


def pretrained_planner_loader(cfg: PlannerConfig | None = None) -> PlannerLoader:
    """A ``planner_loader`` for :func:`load_pretrained_planner` with these settings."""
    return lambda gripper: load_pretrained_planner(gripper, cfg)


def palm_poses_without_planner(obj: GraspObject, gripper: Gripper, seed: int) -> np.ndarray:
    """(4, 4) a palm pose on ``obj``'s dilated convex hull, facing it, for a gripper without a
    planner: as ``GraspPlanner.sample_poses`` places them, the palm centre (not the palm frame's
    origin) on the hull (``sample_palm_poses``' ``palm_center``)."""
    T = sample_palm_poses(
        obj, 1, palm_normal=gripper.palm_normal, seed=seed, palm_center=gripper.config.palm_center
    )
    return T[0].cpu().numpy().astype(np.float64)


IDLE_OBJECTS = 2
"""Demo objects whose prepared planner state is kept after their last tab left them."""


class ObjectState:
    """A gripper's planner's preparation of one object (``GraspPlanner.prepare``: its field, hull
    and surface tree), shared by every tab on that object and built once, by the first tab that
    needs it (:meth:`Resources.prepared`)."""

    def __init__(self, planner: GraspPlanner, obj: GraspObject) -> None:
        self.planner = planner
        self.obj = obj
        self.users: weakref.WeakSet[object] = weakref.WeakSet()
        """The sessions showing this object (a collected session leaves by itself)."""
        self.preparation: Future[PreparedObject] | None = None
        """The ``PreparedObject``, once a tab started building it."""
        self.simulators: dict[str, GraspSimulator] = {}
        """The object's compiled physics scenes by protocol name."""
        self.simulator_lock = threading.Lock()
        """Held while one of them runs (a simulator holds one MuJoCo state)."""


class Resources:
    """Grippers, workspaces, demo objects and planners, loaded once and shared by every session
    (treat what they return as read-only).

    Each (gripper, object) pair a session shows gets its :class:`ObjectState`; it lives while a
    session uses it, then, for a demo object, among the last ``idle_objects`` ones (an uploaded
    object is one tab's own: its state goes with the tab)."""

    def __init__(
        self,
        grippers_root: Path = GRIPPERS_ROOT,
        objects_list: Path = DEMO_OBJECTS,
        planner_loader: PlannerLoader | None = load_pretrained_planner,
        idle_objects: int = IDLE_OBJECTS,
    ) -> None:
        self.grippers_root = Path(grippers_root)
        self.objects_list = Path(objects_list)
        self.planner_loader = planner_loader
        self.idle_objects = idle_objects
        self._lock = threading.RLock()
        self.file_lock = threading.Lock()
        """Held by a session while it checks and writes a gripper's taxonomy file."""
        self._grippers: dict[str, Gripper] = {}
        self._workspaces: dict[str, Workspace] = {}
        self._planners: dict[str, tuple[GraspPlanner | None, str]] = {}
        self._objects: dict[str, GraspObject] = {}
        self._object_states: OrderedDict[tuple[str, int], ObjectState] = OrderedDict()

    def gripper_names(self) -> list[str]:
        """The grippers of the root folder."""
        return available_grippers(self.grippers_root)

    def gripper(self, name: str) -> Gripper:
        """A gripper by registry name (``GripperError`` lists the known ones)."""
        with self._lock:
            if name not in self._grippers:
                self._grippers[name] = Gripper.from_name(name, root=self.grippers_root)
            return self._grippers[name]

    def workspace(self, name: str) -> Workspace:
        """The gripper's workspace basis (built and cached in its folder if missing)."""
        with self._lock:
            if name not in self._workspaces:
                self._workspaces[name] = Workspace.for_gripper(self.gripper(name), progress=False)
            return self._workspaces[name]

    def planner(self, name: str) -> tuple[GraspPlanner | None, str]:
        """(planner, "") or (None, why there is none)."""
        with self._lock:
            if name not in self._planners:
                self._planners[name] = self._load_planner(name)
            return self._planners[name]

    def object_state(self, gripper: str, obj: GraspObject, user: object) -> ObjectState | None:
        """The gripper's planner state for ``obj`` (None without a planner), now used by ``user``
        (a session), which leaves the object it used before."""
        planner, _ = self.planner(gripper)
        with self._lock:
            for entry in self._object_states.values():
                entry.users.discard(user)
            if planner is None:
                self._evict()
                return None
            key = (gripper, id(obj))
            entry = self._object_states.get(key)
            if entry is None or entry.obj is not obj:
                entry = self._object_states[key] = ObjectState(planner, obj)
            self._object_states.move_to_end(key)
            entry.users.add(user)
            self._evict()
            return entry

    def prepared(self, entry: ObjectState) -> PreparedObject:
        """The ``PreparedObject`` of ``entry``: built by the first caller, outside the lock (other
        objects' tabs go on meanwhile), waited for by the others; a failed build is tried again
        by the next caller."""
        with self._lock:
            build = entry.preparation is None
            if build:
                entry.preparation = Future()
            preparation = entry.preparation
        assert preparation is not None
        if build:
            try:
                preparation.set_result(entry.planner.prepare(entry.obj))
            except BaseException as exc:
                with self._lock:
                    entry.preparation = None
                preparation.set_exception(exc)
        return preparation.result()

    def release(self, user: object) -> None:
        """``user`` (a closed session) no longer shows any object: the states no other session
        uses go, demo objects' too (a closed tab gives back what it held)."""
        with self._lock:
            for entry in self._object_states.values():
                entry.users.discard(user)
            self._evict(idle_objects=0)

    def object_states(self) -> list[ObjectState]:
        """The per-object planner states kept now, least recently used first."""
        with self._lock:
            return list(self._object_states.values())

    def _evict(self, idle_objects: int | None = None) -> None:
        """Drop the states no session uses: an uploaded object's at once, a demo object's beyond
        the ``idle_objects`` (default ``self.idle_objects``) most recently used."""
        keep = self.idle_objects if idle_objects is None else idle_objects
        demos = {id(o) for o in self._objects.values()}
        idle = 0
        for key, entry in reversed(list(self._object_states.items())):
            if len(entry.users):
                continue
            idle += id(entry.obj) in demos
            if id(entry.obj) not in demos or idle > keep:
                del self._object_states[key]

    def simulator(
        self, entry: ObjectState, gripper: Gripper, protocol: PhysicsProtocol, spec: ObjectSpec
    ) -> GraspSimulator:
        """The compiled physics scene of ``entry``'s object (``spec``, its ``ObjectSpec``) under
        ``protocol``, built once and kept with the object's state (so it goes when that does)."""
        from goag.eval.sim import GraspSimulator

        with self._lock:
            sim = entry.simulators.get(protocol.name)
        if sim is None:
            sim = GraspSimulator(gripper, spec, protocol)
            with self._lock:
                sim = entry.simulators.setdefault(protocol.name, sim)
        return sim

    def _load_planner(self, name: str) -> tuple[GraspPlanner | None, str]:
        """(planner, "") or (None, why not): without weights the planner's ``GoagError`` says which
        are missing and how to train them; any other failure is reported as what it is."""
        if self.planner_loader is None:
            return None, no_weights_message(name)
        try:
            return self.planner_loader(self.gripper(name)), ""
        except GoagError as exc:
            return None, str(exc).strip() or no_weights_message(name)
        except Exception as exc:  # noqa: BLE001 - a broken planner must not take the tab down
            traceback.print_exc()
            detail = str(exc).strip() or "(no message)"
            return None, f"the planner of {name} could not be loaded: {type(exc).__name__}: {detail}"

    def demo_objects(self) -> dict[str, Path]:
        """Demo object names (file stems) → paths, in list order."""
        return {p.stem: p for p in load_object_set(self.objects_list)}

    def demo_object(self, name: str) -> GraspObject:
        """A demo object by name (``WorkbenchError`` lists the known ones)."""
        with self._lock:
            if name not in self._objects:
                try:
                    self._objects[name] = load_object(resolve_object(name, self.objects_list))
                except ObjectLoadError as exc:
                    raise WorkbenchError(str(exc)) from exc
            return self._objects[name]


class Session:
    """One tab's state: its parts (:attr:`objects`, :attr:`hand`, :attr:`editor`,
    :attr:`planning`) and the actions that involve several of them. Methods raise
    :class:`WorkbenchError` (or ``TaxonomyError``) with a message for the panel when an action is
    refused; the state is then unchanged.

    The gripper's parts (:attr:`hand`, :attr:`editor`, :attr:`planning`) are made anew by
    :meth:`set_gripper`: read them from the session, do not keep them."""

    def __init__(
        self,
        resources: Resources,
        gripper: str,
        object_name: str,
        seed: int = 0,
        max_upload_bytes: int = 20 * 1024 * 1024,
        max_upload_faces: int = 500_000,
    ) -> None:
        self.resources = resources
        self.seed = seed
        self.generator = torch.Generator().manual_seed(seed)
        """Draws the latents and the example contacts."""
        self.pose_seed = seed
        """Seed of the palm pose last sampled."""
        self.objects = ObjectSource(resources, object_name, max_upload_bytes, max_upload_faces)
        self.set_gripper(gripper)

    @property
    def gripper(self) -> Gripper:
        return self.hand.gripper

    @property
    def gripper_name(self) -> str:
        return self.hand.gripper.name

    @property
    def obj(self) -> GraspObject:
        """The object shown."""
        return self.objects.obj

    def basis(self) -> np.ndarray:
        """(M, 3) the gripper's workspace basis points in the palm frame [m]."""
        return self.resources.workspace(self.gripper_name).points.cpu().numpy()

    def set_gripper(self, name: str) -> None:
        """Switch to another gripper: open hand, its taxonomy from disk, a new palm pose."""
        gripper = self.resources.gripper(name)
        editor = TaxonomyEditor(gripper, self.resources, self.generator)
        self.hand = HandPose(gripper, self.objects)
        self.editor = editor
        self.planning = PlanningSession(self.resources, self.hand, self.objects, self, self.generator)
        self.sample_palm_pose(self.pose_seed)

    def load_demo_object(self, name: str) -> None:
        """Show a demo object (see :meth:`ObjectSource.load_demo`)."""
        self.objects.load_demo(name)
        self._object_changed()

    def load_uploaded_object(self, filename: str, content: bytes) -> list[str]:
        """Load an uploaded mesh or point cloud; returns the loader's warnings. A refused file
        leaves the current object in place."""
        notes = self.objects.load_upload(filename, content)
        self._object_changed()
        return notes

    def load_uploaded_again(self) -> None:
        """Go back to the tab's last uploaded object."""
        self.objects.load_uploaded_again()
        self._object_changed()

    def _object_changed(self) -> None:
        """Another object is shown: from the open hand (the joints closed on the previous object
        mean nothing on this one) at a new palm pose."""
        self.planning.object_changed()
        self.hand.open_hand()
        self.sample_palm_pose(self.pose_seed)

    def sample_palm_pose(self, seed: int | None = None) -> np.ndarray:
        """A palm pose on the object's dilated convex hull, facing it (``seed`` default: the next);
        the next prediction is the planner's proposal there."""
        self.pose_seed = self.pose_seed + 1 if seed is None else seed
        planner = self.planning.planner
        if planner is not None:
            T = planner.sample_poses(self.obj, 1, seed=self.pose_seed, grasp_type=self.planning.grasp_type)
            T = T[0].cpu().numpy().astype(np.float64)
        else:
            T = palm_poses_without_planner(self.obj, self.gripper, self.pose_seed)
        self.hand.T_object_palm = T
        self.planning.pose_changed(new_latent=True)
        return T

    def set_palm_pose(self, wxyz: np.ndarray, position: np.ndarray) -> None:
        """The palm pose from a gizmo: orientation ``wxyz`` and position [m] in the object frame."""
        self.hand.set_palm_pose(wxyz, position)
        self.planning.pose_changed()

    def back_palm_out(self, clearance: float = PALM_CLEARANCE) -> float:
        """:meth:`HandPose.back_palm_out`; a palm that moved leaves no optimised grasp."""
        moved = self.hand.back_palm_out(clearance)
        if moved > 0:
            self.planning.pose_changed()
        return moved

    def close(self) -> None:
        """The tab closed: let go of the per-object planner state it used."""
        self.planning.close()
