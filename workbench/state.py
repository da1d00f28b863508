"""What one browser tab is looking at and editing: a :class:`Session`, free of viser.

The session is the workbench's model: the gripper and its joint values, the taxonomy being edited
(with undo), the object and the palm pose, and the planner's latest stage outputs. Every number
comes from goag's public API; the session only keeps them, in the numpy forms the view draws.
A session is used from one thread at a time (its worker, see ``worker.py``); the
:class:`Resources` it draws grippers, objects and planners from are shared by all sessions and
are thread-safe.

Frames: the scene's world frame is the **object frame**; ``T_object_palm`` places the palm (and
everything that lives in the palm frame: links, handprint, basis points, contacts) in it.
"""

from __future__ import annotations

import hashlib
import re
import tempfile
import threading
import time
import warnings
import weakref
from collections import OrderedDict
from collections.abc import Callable, Sequence
from concurrent.futures import Future
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
import trimesh

from goag.errors import GoagError
from goag.files import atomic_write
from goag.hand.gripper import GRIPPERS_ROOT, Gripper, available_grippers
from goag.hand.taxonomy import TAXONOMY_FILE, Region, Taxonomy, TaxonomyError
from goag.hand.workspace import Workspace
from goag.learn.data import SampleGenerator
from goag.plan.objects import (
    DEMO_OBJECTS,
    MESH_EXTENSIONS,
    GraspObject,
    ObjectLoadError,
    load_object,
    load_object_set,
    resolve_object,
)
from goag.plan.optimize import Energies
from goag.plan.palm_poses import sample_palm_poses

BACKUP_SUFFIX = ".bak"
"""Saving a taxonomy first keeps the previous file as ``taxonomy.json.bak``."""

UNDO_DEPTH = 100
"""Taxonomy edits that can be undone."""

PALM_CLEARANCE = 0.001
"""How far outside the object "Back the palm out" leaves the palm link [m]."""


class WorkbenchError(GoagError):
    """An action was refused or failed; the message is meant for the panel (or, for the
    launcher's ``--object``, the command line: a ``GoagError``)."""


class TaxonomyChangedOnDisk(WorkbenchError):
    """A save was refused: the taxonomy file changed since the session read it."""


def no_weights_message(gripper: str) -> str:
    """What the prediction panels say when a gripper has no trained weights."""
    return f"no trained weights for {gripper}: run `goag train --gripper {gripper}`"


PlannerLoader = Callable[[Gripper], Any]
"""Builds the planner of a gripper (raises when there are no weights)."""


def load_pretrained_planner(gripper: Gripper, changes: Sequence[str] = ()) -> Any:
    """``GraspPlanner.from_pretrained`` with the weights in the gripper's folder (``weights/``) and
    the planner settings changed as ``goag plan --planner`` takes them (``field=value``)."""
    from goag.plan.planner import GraspPlanner, PlannerConfig, planner_changes

    cfg = planner_changes(changes, PlannerConfig())
    return GraspPlanner.from_pretrained(gripper.name, cfg, root=gripper.folder.parent)


def pretrained_planner_loader(changes: Sequence[str] = ()) -> PlannerLoader:
    """A ``planner_loader`` for :func:`load_pretrained_planner` with these settings; a bad setting
    raises a ``GoagError`` here, before anything is served."""
    from goag.plan.planner import PlannerConfig, planner_changes

    planner_changes(changes, PlannerConfig())
    return lambda gripper: load_pretrained_planner(gripper, changes)


def _fingerprint(values: np.ndarray) -> str:
    return hashlib.sha1(np.round(np.asarray(values, dtype=np.float64), 4).tobytes()).hexdigest()[:10]


def _read_text(path: Path) -> str | None:
    try:
        return path.read_text(encoding="utf-8")
    except FileNotFoundError:
        return None


def _text_digest(text: str | None) -> str | None:
    return None if text is None else hashlib.sha256(text.encode("utf-8")).hexdigest()


def _face_count(path: Path) -> int:
    """Triangles in a mesh file (0 for a point cloud or a file trimesh cannot read: the loader
    then says what is wrong), read without processing the mesh."""
    if path.suffix.lower() not in MESH_EXTENSIONS:
        return 0
    try:
        geometry = trimesh.load(path, process=False)
    except Exception:  # noqa: BLE001 - load_object reports unreadable files with its own message
        return 0
    parts = geometry.geometry.values() if isinstance(geometry, trimesh.Scene) else [geometry]
    return sum(len(getattr(part, "faces", ())) for part in parts)


def _rigid_from(wxyz: np.ndarray, position: np.ndarray) -> np.ndarray:
    import viser.transforms as vtf

    return vtf.SE3.from_rotation_and_translation(vtf.SO3(np.asarray(wxyz)), np.asarray(position)).as_matrix()


IDLE_OBJECTS = 2
"""Demo objects whose prepared planner state is kept after their last tab left them."""


class ObjectState:
    """A gripper's planner's preparation of one object (``GraspPlanner.prepare``: its field, hull
    and surface tree), shared by every tab on that object and built once, by the first tab that
    needs it (:meth:`Resources.prepared`)."""

    def __init__(self, planner: Any, obj: GraspObject) -> None:
        self.planner = planner
        self.obj = obj
        self.users: weakref.WeakSet[Any] = weakref.WeakSet()
        """The sessions showing this object (a collected session leaves by itself)."""
        self.preparation: Future | None = None
        """The ``PreparedObject``, once a tab started building it."""
        self.simulators: dict[str, Any] = {}
        """The object's compiled physics scenes (``goag.eval.sim.GraspSimulator``) by protocol name."""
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
        self._planners: dict[str, tuple[Any | None, str]] = {}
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

    def planner(self, name: str) -> tuple[Any | None, str]:
        """(planner, "") or (None, why there is none)."""
        with self._lock:
            if name not in self._planners:
                self._planners[name] = self._load_planner(name)
            return self._planners[name]

    def object_state(self, gripper: str, obj: GraspObject, user: Any) -> ObjectState | None:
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

    def prepared(self, entry: ObjectState) -> Any:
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

    def release(self, user: Any) -> None:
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

    def simulator(self, entry: ObjectState, gripper: Gripper, protocol: Any, spec: Any) -> Any:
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

    def _load_planner(self, name: str) -> tuple[Any | None, str]:
        if self.planner_loader is None:
            return None, no_weights_message(name)
        try:
            return self.planner_loader(self.gripper(name)), ""
        except Exception as exc:  # noqa: BLE001 - any reason for "no planner" goes to the panel
            detail = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            return None, f"{no_weights_message(name)}\n\n({type(exc).__name__}: {detail})"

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


@dataclass(frozen=True)
class UploadedObject:
    """An object uploaded in a tab."""

    label: str
    """The file's name, as uploaded."""
    obj: GraspObject
    """The loaded object."""


@dataclass
class Prediction:
    """The planner's stage outputs for the current pose and latent, as the view draws them."""

    contact: np.ndarray
    """(M,) predicted contact field ĉ in [0, 1] on the basis points."""
    index: np.ndarray
    """(K,) basis indices of the selected contacts (valid ones only)."""
    points: np.ndarray
    """(K, 3) selected contact points in the palm frame [m]."""
    links: np.ndarray
    """(K,) link label of each selected contact."""
    latency: float
    """Seconds for encode + decode + selection + link mapping."""
    force_closure: bool | None = None
    """Force-closure verdict (None: not checked for this prediction)."""
    margin: float | None = None
    """Force-closure margin of the verdict."""
    tries: int = 0
    """Latent samples drawn for the verdict (0: not checked)."""
    stages: tuple[Any, ...] = field(default=(), repr=False)
    """The planner's raw (encoding, proposal), for the next stages."""

    @property
    def digest(self) -> str:
        """A short fingerprint of ĉ (changes when the prediction does)."""
        return _fingerprint(self.contact)


DEFAULT_PROTOCOL = "goag-mj-v1"
"""The physics protocol chosen when a tab opens (a key of ``goag.eval.sim.PROTOCOLS``)."""


@dataclass
class PhysicsRun:
    """A finished physics test."""

    result: Any
    """Its ``goag.eval.sim.PhysicsResult`` (``wall_time``: the simulation alone)."""
    protocol: Any
    """The ``goag.eval.sim.PhysicsProtocol`` it ran under."""
    decomposition: Any
    """The object's ``goag.eval.sim.ConvexDecomposition`` (its method and parts)."""
    preparation_seconds: float
    """Time to get the object's collision shape and compile the scene: the convex decomposition
    is shipped for the demo objects, computed the first time another object is tested and read
    from the disk cache after that; the scene is compiled once per object and protocol."""
    seconds: float
    """The whole test: preparation and simulation."""

    @property
    def trajectory(self) -> Any:
        """The simulated run (``goag.eval.sim.Trajectory``), for the replay."""
        return self.result.trajectory

    @property
    def slip_index(self) -> int | None:
        """The first sample of the replay at which the object had moved past the protocol's
        threshold during a push (None: it held)."""
        t = self.trajectory
        over = (t.phase >= 0) & (t.displacement > self.protocol.max_displacement)
        return int(np.argmax(over)) if over.any() else None


@dataclass
class Optimisation:
    """A finished joint optimisation."""

    q: np.ndarray
    """(D,) final joint values."""
    T_object_palm: np.ndarray
    """(4, 4) final palm pose."""
    energies: dict[str, float]
    """Final energy terms (total, dist, pen, spen, joints), the four terms unweighted."""
    weights: dict[str, float]
    """The optimiser's weight of each term (dist, pen, spen, joints): ``total`` is their
    weighted sum (see :attr:`weighted`)."""
    history: dict[str, np.ndarray]
    """Energy terms per step (step index under ``"step"``)."""
    penetration: float
    """Deepest hand point inside the object mesh [m] (0 when none is): goag's signed distance of
    the object at the hand's surface samples, on the final (closed) hand."""
    contact_distance: float
    """Mean distance from each selected contact to the nearest handprint point of its link [m]."""
    steps: int
    """Optimiser steps taken."""
    seconds: float
    """Wall time of the optimisation."""
    prediction: Prediction = field(repr=False)
    """The contacts it went for."""
    result: Any = field(default=None, repr=False)
    """The planner's Realisation (the optimiser's result and the closed hand)."""
    physics: PhysicsRun | None = None
    """The physics test, once run."""
    best_step: int = 0
    """The optimiser's step whose iterate was kept (0: the start)."""

    @property
    def weighted(self) -> dict[str, float]:
        """Each term times its weight (dist, pen, spen, joints, cross); they sum to ``energies["total"]``."""
        return {k: self.weights[k] * self.energies[k] for k in WEIGHTED_TERMS}


ENERGY_TERMS: tuple[str, ...] = Energies._fields
"""The optimiser's energy terms (goag.plan.optimize.Energies fields)."""
WEIGHTED_TERMS = ENERGY_TERMS[1:]
"""The terms whose weighted sum is ``total``."""


def energy_weights(cfg: Any) -> dict[str, float]:
    """The weight of each term in ``goag.plan.optimize.OptimizeConfig`` ``cfg`` (dist, pen, spen, joints, cross)."""
    return {k: float(getattr(cfg, f"weight_{k}")) for k in WEIGHTED_TERMS}


def _energies_row(energies: Any) -> dict[str, float]:
    return {k: float(torch.as_tensor(getattr(energies, k)).reshape(-1)[0]) for k in ENERGY_TERMS}


class Session:
    """One tab's state. Methods raise :class:`WorkbenchError` (or ``TaxonomyError``) with a
    message for the panel when an action is refused; the state is then unchanged."""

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
        self.max_upload_bytes = max_upload_bytes
        self.max_upload_faces = max_upload_faces
        self.generator = torch.Generator().manual_seed(seed)
        self.pose_seed = seed
        self.obj: GraspObject = resources.demo_object(object_name)
        self.object_label = object_name
        self.start_label = object_name
        """The object the session started with (a demo name, or a path given at start)."""
        self.uploaded: UploadedObject | None = None
        """The tab's last uploaded object, which it can go back to."""
        self.set_gripper(gripper)

    # Gripper ------------------------------------------------------------------------------------

    def set_gripper(self, name: str) -> None:
        """Switch to another gripper: open hand, its taxonomy from disk, a new palm pose."""
        gripper = self.resources.gripper(name)
        taxonomy, digest = self._read_taxonomy(gripper)
        self.gripper_name = name
        self.gripper = gripper
        self.taxonomy = taxonomy
        self._taxonomy_digest = digest
        self.history: list[Taxonomy] = []
        self.saved_taxonomy = taxonomy
        self.q = gripper.open_q.detach().cpu().numpy().astype(np.float64)
        self.grasp_type = taxonomy.grasp_type_names[0]
        self.region = taxonomy.region_names(self.grasp_type)[0]
        self.selection = np.zeros(len(gripper.handprint.points), dtype=bool)
        self.examples = np.zeros(0, dtype=np.int64)
        self.planner, self.planner_message = self.resources.planner(name)
        self._object_state = self.resources.object_state(name, self.obj, self)
        self.prediction: Prediction | None = None
        self.optimisation: Optimisation | None = None
        self._z: torch.Tensor | None = None
        self.sample_palm_pose(self.pose_seed)

    @property
    def joint_names(self) -> list[str]:
        return list(self.gripper.joint_names)

    @property
    def limits(self) -> tuple[np.ndarray, np.ndarray]:
        """(D,) lower and upper joint limits."""
        return (
            self.gripper.lower.detach().cpu().numpy().astype(np.float64),
            self.gripper.upper.detach().cpu().numpy().astype(np.float64),
        )

    def set_q(self, q: np.ndarray) -> None:
        """Set the shown joint values (clipped to the limits)."""
        q = np.asarray(q, dtype=np.float64).reshape(-1)
        if q.shape != (self.gripper.num_joints,):
            raise WorkbenchError(f"expected {self.gripper.num_joints} joint values, got {q.shape[0]}")
        lo, hi = self.limits
        self.q = np.clip(q, lo, hi)

    def open_hand(self) -> None:
        self.set_q(self.open_q)

    def link_poses(self, q: np.ndarray | None = None) -> np.ndarray:
        """(L, 4, 4) T_palm_link at ``q`` (default: the shown joint values)."""
        q = self.q if q is None else q
        with torch.no_grad():
            poses = self.gripper.link_poses(torch.as_tensor(q, dtype=torch.float32)[None])
        return poses[0].cpu().numpy().astype(np.float64)

    def handprint(self, q: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Handprint at ``q`` (default: the shown joint values) in the palm frame: points (N, 3),
        normals (N, 3)."""
        q = self.q if q is None else q
        with torch.no_grad():
            pts, nrm = self.gripper.handprint_at(torch.as_tensor(q, dtype=torch.float32)[None])
        return pts[0].cpu().numpy(), nrm[0].cpu().numpy()

    def handprint_in_world(self, q: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Handprint at ``q`` in the object (world) frame: points (N, 3), normals (N, 3)."""
        pts, nrm = self.handprint(q)
        R, t = self.T_object_palm[:3, :3], self.T_object_palm[:3, 3]
        return pts @ R.T + t, nrm @ R.T

    def hand_surface_in_world(self, q: np.ndarray | None = None) -> np.ndarray:
        """(S, 3) surface samples of every link at ``q`` (default: the shown joint values) in the
        object (world) frame."""
        q = self.q if q is None else q
        with torch.no_grad():
            pts, _ = self.gripper.surface_at(torch.as_tensor(q, dtype=torch.float32)[None])
        R, t = self.T_object_palm[:3, :3], self.T_object_palm[:3, 3]
        return pts[0].cpu().numpy().astype(np.float64) @ R.T + t

    @property
    def open_q(self) -> np.ndarray:
        """(D,) the gripper's open joint values."""
        return self.gripper.open_q.detach().cpu().numpy().astype(np.float64)

    @property
    def link_labels(self) -> np.ndarray:
        """(N,) link label of each handprint point."""
        return self.gripper.handprint.link_index.cpu().numpy()

    def basis(self) -> np.ndarray:
        """(M, 3) workspace basis points in the palm frame."""
        return self.resources.workspace(self.gripper_name).points.cpu().numpy()

    # Taxonomy -----------------------------------------------------------------------------------

    def select_type(self, name: str) -> None:
        regions = self.taxonomy.region_names(name)
        self.grasp_type = name
        if self.region not in regions:
            self.region = regions[0]
        self.examples = np.zeros(0, dtype=np.int64)

    def select_region(self, name: str) -> None:
        if name not in self.taxonomy.region_names(self.grasp_type):
            raise WorkbenchError(f"grasp type '{self.grasp_type}' has no region '{name}'")
        self.region = name

    def type_mask(self) -> np.ndarray:
        """(N,) bool: the admissible points of the shown grasp type."""
        return self.taxonomy.type_mask(self.grasp_type).cpu().numpy()

    def region_mask(self) -> np.ndarray:
        """(N,) bool: the points of the region being edited."""
        return self.taxonomy.region_mask(self.grasp_type, self.region).cpu().numpy()

    def resample_examples(self) -> np.ndarray:
        """Example contact points (handprint indices) of the shown type at the shown joint values,
        drawn as the training data draws them."""
        generator = SampleGenerator(
            self.gripper, self.taxonomy, self.resources.workspace(self.gripper_name).points
        )
        sets = generator.contact_sets(
            torch.as_tensor(self.q, dtype=torch.float32), self.grasp_type, self.generator
        )
        self.examples = torch.cat(sets).cpu().numpy() if sets else np.zeros(0, dtype=np.int64)
        return self.examples

    def select_points(self, indices: np.ndarray | list[int], mode: str = "add") -> int:
        """Change the picked handprint points: ``add``, ``remove``, ``toggle`` or ``replace``;
        returns how many are picked."""
        idx = np.asarray(indices, dtype=np.int64).reshape(-1)
        if len(idx) and (idx.min() < 0 or idx.max() >= len(self.selection)):
            raise WorkbenchError(f"handprint point indices must be in [0, {len(self.selection)})")
        if mode == "replace":
            self.selection[:] = False
            self.selection[idx] = True
        elif mode == "add":
            self.selection[idx] = True
        elif mode == "remove":
            self.selection[idx] = False
        elif mode == "toggle":
            self.selection[idx] = ~self.selection[idx]
        else:
            raise WorkbenchError(f"unknown selection mode '{mode}'")
        return int(self.selection.sum())

    def clear_selection(self) -> None:
        self.selection[:] = False

    def _selected(self) -> list[int]:
        picked = np.flatnonzero(self.selection).tolist()
        if not picked:
            raise WorkbenchError("no handprint points selected: click points or drag a rectangle first")
        return picked

    def _apply(self, edited: Taxonomy) -> None:
        self.history.append(self.taxonomy)
        del self.history[:-UNDO_DEPTH]
        self.taxonomy = edited
        if self.grasp_type not in edited.grasp_types:
            self.grasp_type = edited.grasp_type_names[0]
        if self.region not in edited.region_names(self.grasp_type):
            self.region = edited.region_names(self.grasp_type)[0]
        self.examples = np.zeros(0, dtype=np.int64)

    def add_selection_to_region(self, region: str | None = None) -> None:
        """Put the picked points into a region of the shown type (a new name creates it)."""
        name = region or self.region
        self._apply(self.taxonomy.with_region_points(self.grasp_type, name, add=self._selected()))
        self.region = name
        self.clear_selection()

    def remove_selection_from_region(self) -> None:
        """Take the picked points out of the region being edited."""
        self._apply(self.taxonomy.with_region_points(self.grasp_type, self.region, remove=self._selected()))
        self.clear_selection()

    def add_link_to_region(self, link: str) -> None:
        self._apply(self.taxonomy.with_region_links(self.grasp_type, self.region, add=[link]))

    def remove_link_from_region(self, link: str) -> None:
        self._apply(self.taxonomy.with_region_links(self.grasp_type, self.region, remove=[link]))

    def delete_region(self) -> None:
        self._apply(self.taxonomy.without_region(self.grasp_type, self.region))

    def new_type(self, name: str) -> None:
        """A new grasp type whose one region ``contact`` holds the picked points."""
        name = name.strip()
        if name in self.taxonomy.grasp_types:
            raise WorkbenchError(f"a grasp type '{name}' exists already")
        self._apply(self.taxonomy.with_type(name, {"contact": Region(add_points=tuple(self._selected()))}))
        self.grasp_type, self.region = name, "contact"
        self.clear_selection()

    def rename_type(self, new: str) -> None:
        new = new.strip()
        self._apply(self.taxonomy.renamed_type(self.grasp_type, new))
        self.grasp_type = new

    def delete_type(self) -> None:
        self._apply(self.taxonomy.without_type(self.grasp_type))

    def undo(self) -> None:
        """Go back one taxonomy edit."""
        if not self.history:
            raise WorkbenchError("nothing to undo")
        self.taxonomy = self.history.pop()
        if self.grasp_type not in self.taxonomy.grasp_types:
            self.grasp_type = self.taxonomy.grasp_type_names[0]
        if self.region not in self.taxonomy.region_names(self.grasp_type):
            self.region = self.taxonomy.region_names(self.grasp_type)[0]

    @property
    def taxonomy_path(self) -> Path:
        return self.gripper.folder / TAXONOMY_FILE

    @property
    def taxonomy_dirty(self) -> bool:
        """Whether the taxonomy differs from the file it was loaded from or saved to."""
        return self.taxonomy != self.saved_taxonomy

    @staticmethod
    def _read_taxonomy(gripper: Gripper) -> tuple[Taxonomy, str | None]:
        """The gripper's taxonomy file, parsed, and the fingerprint of the text it was parsed from
        (one read, so the two agree)."""
        path = gripper.folder / TAXONOMY_FILE
        text = _read_text(path)
        if text is None:
            raise TaxonomyError(f"{path}: no taxonomy file")
        return Taxonomy.from_json(text, gripper, where=str(path)), _text_digest(text)

    @property
    def taxonomy_changed_on_disk(self) -> bool:
        """Whether the taxonomy file differs from the one this session last read or wrote
        (another tab, or an editor, saved it since)."""
        return _text_digest(_read_text(self.taxonomy_path)) != self._taxonomy_digest

    def save_taxonomy(self, overwrite: bool = False) -> Path:
        """Write the taxonomy file atomically, keeping the previous one as ``taxonomy.json.bak``;
        reads the written file back to check it. Returns the path.

        Refused (:class:`TaxonomyChangedOnDisk`, nothing written) when the file changed since this
        session read or wrote it, unless ``overwrite``: then the other version is the backup."""
        path = self.taxonomy_path
        with self.resources.file_lock:  # the check and the write, atomic between tabs
            if not overwrite and self.taxonomy_changed_on_disk:
                when = (
                    time.strftime("%H:%M:%S", time.localtime(path.stat().st_mtime)) if path.is_file() else "?"
                )
                raise TaxonomyChangedOnDisk(
                    f"`{path.name}` changed on disk since this tab read it (saved at {when} by another "
                    "tab or program): nothing was written. **Reload taxonomy** takes the file's version "
                    "(your edits stay in Undo); **Overwrite taxonomy file** writes yours over it (the "
                    f"file's version is kept as `{path.name}{BACKUP_SUFFIX}`)."
                )
            if path.is_file():
                previous = path.read_bytes()
                atomic_write(path.with_name(path.name + BACKUP_SUFFIX), lambda f: f.write(previous))
            self.taxonomy.save(path)
            reloaded, digest = self._read_taxonomy(self.gripper)
        if reloaded != self.taxonomy:
            raise WorkbenchError(f"{path}: the file read back differs from the taxonomy written")
        self.saved_taxonomy = reloaded
        self._taxonomy_digest = digest
        return path

    def reload_taxonomy(self) -> None:
        """Drop unsaved edits: read the gripper's taxonomy file again (undo keeps the edits)."""
        taxonomy, digest = self._read_taxonomy(self.gripper)
        self._apply(taxonomy)
        self.saved_taxonomy = self.taxonomy
        self._taxonomy_digest = digest

    # Object and palm pose -----------------------------------------------------------------------

    def load_demo_object(self, name: str) -> None:
        self._set_object(self.resources.demo_object(name), name)

    def load_uploaded_object(self, filename: str, content: bytes) -> list[str]:
        """Load an uploaded mesh or point cloud; returns the loader's warnings. A refused file
        leaves the current object in place."""
        size_mb = len(content) / 2**20
        limit_mb = self.max_upload_bytes / 2**20
        if len(content) > self.max_upload_bytes:
            raise WorkbenchError(
                f"{filename}: {size_mb:.1f} MB is over the upload limit of {limit_mb:.0f} MB"
            )
        if not content:
            raise WorkbenchError(f"{filename}: the file is empty")
        base = Path(filename).name
        stem = re.sub(r"[^A-Za-z0-9_.\-]", "_", Path(base).stem) or "upload"
        with tempfile.TemporaryDirectory(prefix="goag-upload-") as folder:
            path = Path(folder) / f"{stem}{Path(base).suffix.lower()}"
            path.write_bytes(content)
            faces = _face_count(path)
            if faces > self.max_upload_faces:
                raise WorkbenchError(
                    f"{base}: {faces:,} faces is over the upload limit of {self.max_upload_faces:,} "
                    "(preparing the object would take minutes): simplify the mesh first, e.g. with "
                    "quadric edge collapse decimation in MeshLab or Blender's Decimate modifier"
                )
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                try:
                    obj = load_object(path, name=stem, cache_dir=None)
                except ObjectLoadError as exc:
                    raise WorkbenchError(str(exc).replace(str(path), base)) from exc
                except Exception as exc:  # noqa: BLE001 - a broken file must not take the tab down
                    raise WorkbenchError(
                        f"{base}: could not be loaded ({type(exc).__name__}: {exc})"
                    ) from exc
                if obj.mesh is None:
                    # The optimiser queries the SDF at every step: a grid beats a neighbour search.
                    obj = obj.with_sdf_grid()
        self.uploaded = UploadedObject(base, obj)
        self._set_object(obj, base)
        return [str(w.message).replace(str(path), base) for w in caught]

    def load_uploaded_again(self) -> None:
        """Go back to the tab's last uploaded object."""
        if self.uploaded is None:
            raise WorkbenchError("no object was uploaded in this tab")
        self._set_object(self.uploaded.obj, self.uploaded.label)

    @property
    def showing_upload(self) -> bool:
        """Whether the object shown is the tab's uploaded one."""
        return self.uploaded is not None and self.obj is self.uploaded.obj

    def _set_object(self, obj: GraspObject, label: str) -> None:
        """Show another object, from the open hand (the joints closed on the previous object mean
        nothing on this one) at a new palm pose."""
        self.obj, self.object_label = obj, label
        self._object_state = self.resources.object_state(self.gripper_name, obj, self)
        self.prediction = None
        self.optimisation = None
        self.open_hand()
        self.sample_palm_pose(self.pose_seed)

    def sample_palm_pose(self, seed: int | None = None) -> np.ndarray:
        """A palm pose on the object's dilated convex hull, facing it (``seed`` default: the next)."""
        self.pose_seed = self.pose_seed + 1 if seed is None else seed
        if self.planner is not None:
            T = self.planner.sample_poses(self.obj, 1, seed=self.pose_seed)
        else:
            # As the planner does: the palm centre, not the palm frame's origin, sits on the hull.
            T = sample_palm_poses(
                self.obj,
                1,
                palm_normal=self.gripper.palm_normal,
                seed=self.pose_seed,
                palm_center=self.gripper.config.palm_center,
            )
        self.T_object_palm = T[0].cpu().numpy().astype(np.float64)
        self.optimisation = None
        self._z = None  # the next prediction is the planner's proposal at this pose
        return self.T_object_palm

    def set_palm_pose(self, wxyz: np.ndarray, position: np.ndarray) -> None:
        """The palm pose from a gizmo: orientation ``wxyz`` and position [m] in the object frame."""
        self.T_object_palm = _rigid_from(wxyz, position)
        self.optimisation = None

    def _palm_points(self) -> np.ndarray:
        """(P, 3) the palm link's surface and handprint samples in the palm frame (none when the
        palm link carries no geometry)."""
        g = self.gripper
        if g.palm_link not in g.link_names:
            return np.zeros((0, 3))
        palm = g.link_index(g.palm_link)
        q = torch.as_tensor(self.q, dtype=torch.float32)[None]
        with torch.no_grad():
            parts = [
                posed(q)[0][0][template.link_index == palm]
                for posed, template in ((g.surface_at, g.surface), (g.handprint_at, g.handprint))
            ]
        return torch.cat(parts).cpu().numpy().astype(np.float64)

    def palm_clearance(self, T_object_palm: np.ndarray | None = None) -> float:
        """The object's least signed distance over the palm link's surface and handprint samples at
        the palm pose [m]: negative when the palm is inside the object (inf without palm geometry).

        The optimiser moves the fingers only, so a palm inside the object stays there: the
        penetration energy is flat in the joints and the hand does not close."""
        points = self._palm_points()
        if not len(points):
            return float("inf")
        T = self.T_object_palm if T_object_palm is None else T_object_palm
        x = torch.as_tensor(points @ T[:3, :3].T + T[:3, 3], dtype=torch.float32)
        with torch.no_grad():
            return float(self.obj.signed_distance(x).min())

    def palm_penetration(self) -> float:
        """How deep the palm link is inside the object [m] (0 when it is clear)."""
        return max(0.0, -self.palm_clearance())

    def back_palm_out(self, clearance: float = PALM_CLEARANCE) -> float:
        """Move the palm back along its normal until the palm link is ``clearance`` outside the
        object; returns the distance moved [m] (0 when it was clear already)."""
        T = self.T_object_palm.copy()
        back = -(T[:3, :3] @ self.gripper.palm_normal)
        moved = 0.0
        for _ in range(100):
            gap = self.palm_clearance(T)
            if gap >= clearance:
                break
            # The signed distance grows by at most the distance moved: never overshoots by more
            # than the tolerance, and converges in a few steps.
            step = clearance - gap + 1e-5
            T[:3, 3] += step * back
            moved += step
        else:
            raise WorkbenchError("the palm could not be backed out of the object along its normal")
        if moved > 0:
            self.T_object_palm = T
            self.optimisation = None
        return moved

    # Planner stages -----------------------------------------------------------------------------

    @property
    def has_planner(self) -> bool:
        return self.planner is not None

    def _need_planner(self) -> tuple[Any, Any]:
        """The planner and the object shown, prepared for it."""
        if self._object_state is None:
            raise WorkbenchError(self.planner_message)
        return self._object_state.planner, self.resources.prepared(self._object_state)

    def _encode(self, planner: Any, prepared: Any) -> Any:
        return planner.encode(prepared, torch.as_tensor(self.T_object_palm, dtype=torch.float32)[None])

    def close(self) -> None:
        """The tab closed: let go of the per-object planner state it used."""
        self.resources.release(self)
        self._object_state = None

    def predict(self) -> Prediction:
        """Encode the object at the palm pose and decode the contact field with the current latent;
        then select contacts and map them to links.

        Without a latent to keep (a new tab, gripper, object or sampled palm pose) this is the
        planner's proposal, :meth:`resample_latent`: a single raw latent, unchecked, is not what
        the planner would ever use (on the Allegro hand and the mug the first one selects 8 points,
        all of them labelled ``base_link``, which fails the force-closure test)."""
        if self._z is None:
            return self.resample_latent()
        planner, prepared = self._need_planner()
        start = time.perf_counter()
        with torch.no_grad():
            enc = self._encode(planner, prepared)
            proposal = planner.draw(prepared, enc, self.generator, z=self._z)
        self._z = proposal.prediction.z
        self.prediction = self._prediction(enc, proposal, time.perf_counter() - start)
        return self.prediction

    def _prediction(self, enc: Any, proposal: Any, latency: float) -> Prediction:
        sel = proposal.selection
        valid = sel.valid[0].cpu().numpy().astype(bool)
        return Prediction(
            contact=proposal.prediction.contact[0].detach().cpu().numpy(),
            index=sel.index[0].cpu().numpy()[valid],
            points=sel.points[0].detach().cpu().numpy()[valid],
            links=proposal.links[0].cpu().numpy()[valid],
            latency=latency,
            stages=(enc, proposal),
        )

    def check_force_closure(self) -> Prediction:
        """Force-closure verdict of the current prediction (one try)."""
        planner, prepared = self._need_planner()
        prediction = self.prediction or self.predict()
        enc, proposal = prediction.stages
        check = planner.check_force_closure(
            prepared, enc, proposal.selection, proposal.links, exact_margins=True
        )
        prediction.force_closure = bool(check.passed[0])
        prediction.margin = float(check.margin[0])
        prediction.tries = max(prediction.tries, 1)
        return prediction

    def resample_latent(self) -> Prediction:
        """New latents until the contacts pass the force-closure test (the planner's ``propose``:
        at most ``max_tries`` samples); the verdict records the tries."""
        planner, prepared = self._need_planner()
        start = time.perf_counter()
        with torch.no_grad():
            enc = self._encode(planner, prepared)
            proposal = planner.propose(prepared, enc, self.generator)
        self._z = proposal.prediction.z
        prediction = self._prediction(enc, proposal, time.perf_counter() - start)
        prediction.tries = int(proposal.tries[0])
        if proposal.force_closure is not None:
            # The same verdict with the exact margin: the batch test may report a bound, and this one is shown.
            check = planner.check_force_closure(
                prepared, enc, proposal.selection, proposal.links, exact_margins=True
            )
            prediction.force_closure = bool(check.passed[0])
            prediction.margin = float(check.margin[0])
        self.prediction = prediction
        return prediction

    def optimise(
        self, callback: Callable[[int, np.ndarray, dict[str, float]], None] | None = None
    ) -> Optimisation:
        """Run the planner's stages after the proposal (``GraspPlanner.realise``: the joint
        optimiser, from the open hand, towards the selected contacts, then closing the hand).

        ``callback(step, q (D,), energies)`` sees every iterate (the view throttles its redraws).
        """
        planner, prepared = self._need_planner()
        prediction = self.prediction or self.predict()
        enc, proposal = prediction.stages
        rows: list[dict[str, float]] = []

        def on_step(step: int, q: torch.Tensor, energies: Any) -> None:
            row = _energies_row(energies)
            rows.append(row)
            if callback is not None:
                callback(int(step), q[0].detach().cpu().numpy().astype(np.float64), row)

        start = time.perf_counter()
        realised = planner.realise(prepared, enc, proposal, callback=on_step)
        result = realised.optimisation
        seconds = time.perf_counter() - start
        q = realised.q[0].detach().cpu().numpy().astype(np.float64)
        T = result.T_object_palm[0].detach().cpu().numpy().astype(np.float64)
        history = {k: np.array([r[k] for r in rows]) for k in ENERGY_TERMS}
        history["step"] = np.arange(len(rows), dtype=np.float64)
        self.set_q(q)
        self.T_object_palm = T
        self.optimisation = Optimisation(
            q=q,
            T_object_palm=T,
            energies=_energies_row(result.energies),
            weights=self.energy_weights,
            history=history,
            penetration=float(realised.max_penetration[0]),
            contact_distance=float(result.contact_distance[0]),
            steps=max(len(rows) - 1, 0),
            seconds=seconds,
            prediction=prediction,
            result=realised,
            best_step=int(result.best_step[0]),
        )
        return self.optimisation

    @property
    def energy_weights(self) -> dict[str, float]:
        """The optimiser's weight of each energy term (the planner's ``OptimizeConfig``)."""
        if self.planner is None:
            raise WorkbenchError(self.planner_message)
        return energy_weights(self.planner.cfg.optimizer)

    @staticmethod
    def physics_protocols() -> dict[str, Any]:
        """The physics protocols by name (``goag.eval.sim.PROTOCOLS``)."""
        from goag.eval.sim import PROTOCOLS

        return dict(PROTOCOLS)

    def simulate(
        self, protocol: str = DEFAULT_PROTOCOL, on_phase: Callable[[str], None] | None = None
    ) -> PhysicsRun:
        """Run the physics success test (``goag.eval.sim.GraspSimulator``) on the optimised grasp
        under the named protocol of ``goag.eval.sim.PROTOCOLS``, recording it for the replay.

        Two phases, each announced to ``on_phase`` as it starts: ``"decomposing"``, the object's
        collision shape for the protocol (``goag.eval.sim.object_spec``: its CoACD convex decomposition,
        shipped for the demo objects, else tens of seconds the first time an object is tested, then
        read from the disk cache) and the compiled scene, and ``"simulating"``, the test itself."""
        if self.optimisation is None:
            raise WorkbenchError("optimise a grasp first")
        if self.obj.mesh is None:
            raise WorkbenchError("the physics test needs a mesh; this object is a point cloud")
        from goag.eval.sim import object_spec

        protocols = self.physics_protocols()
        if protocol not in protocols:
            raise WorkbenchError(f"unknown physics protocol '{protocol}' (known: {', '.join(protocols)})")
        chosen = protocols[protocol]
        entry = self._object_state
        if entry is None:
            raise WorkbenchError(self.planner_message)
        start = time.perf_counter()
        if on_phase is not None:
            on_phase("decomposing")
        spec = object_spec(self.obj.mesh, chosen)
        sim = self.resources.simulator(entry, self.gripper, chosen, spec)
        prepared = time.perf_counter()
        if on_phase is not None:
            on_phase("simulating")
        with entry.simulator_lock:
            result = sim.simulate(self.optimisation.T_object_palm, self.optimisation.q, record=True)
        run = PhysicsRun(
            result=result,
            protocol=chosen,
            decomposition=spec.decomposition,
            preparation_seconds=prepared - start,
            seconds=time.perf_counter() - start,
        )
        self.optimisation.physics = run
        return run

    def replay_q(self, index: int) -> np.ndarray:
        """(D,) the hand's joint values at sample ``index`` of the last physics test's replay
        (a joint the simulation does not move keeps its optimised value)."""
        if self.optimisation is None or self.optimisation.physics is None:
            raise WorkbenchError("run a physics test first")
        t = self.optimisation.physics.trajectory
        values = dict(zip(t.joint_names, t.joint_values[index].tolist(), strict=True))
        return np.array(
            [values.get(n, q) for n, q in zip(self.joint_names, self.optimisation.q, strict=True)]
        )

    def grasps(self) -> Any:
        """The optimised grasp as goag ``Grasps`` (one grasp)."""
        if self.optimisation is None:
            raise WorkbenchError("optimise a grasp first")

        opt = self.optimisation
        _, proposal = opt.prediction.stages
        return self._need_planner()[0].grasps(self.obj.name, proposal, opt.result, {"optimize": opt.seconds})

    def export_grasp(self) -> dict[str, bytes]:
        """The optimised grasp as files (name → bytes), written by ``Grasps.save`` (NPZ + JSON)."""
        grasps = self.grasps()
        with tempfile.TemporaryDirectory(prefix="goag-export-") as folder:
            grasps.save(Path(folder) / f"{self.gripper_name}_{self.obj.name}_grasp")
            return {p.name: p.read_bytes() for p in sorted(Path(folder).iterdir()) if p.is_file()}
