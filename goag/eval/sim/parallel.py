"""Many grasps through the physics test, spread over workers (:mod:`goag.eval.workers`: local
processes or Ray actors).

Workers rebuild the MuJoCo scenes from picklable specs (:class:`~goag.hand.mujoco_hand.HandSpec`,
:class:`~goag.eval.sim.mjcf.ObjectSpec`, poses and joint values as arrays) and keep one compiled
simulator per object. Local workers are started with ``spawn``, so scripts that call
:func:`simulate_many` with ``workers > 1`` need the usual ``if __name__ == "__main__":`` guard.
Object decompositions are computed (or read from the cache) once, in the calling process.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import trimesh
from tqdm.auto import tqdm

from ...hand.mujoco_hand import GripperLike, HandSpec, _as_numpy, hand_spec
from ..workers import default_workers, import_ray, run_tasks
from .decomposition import mesh_hash
from .mjcf import ObjectSpec, object_spec
from .physics import GraspSimulator, PhysicsResult
from .protocol import GOAG_MJ_V1, PhysicsProtocol

ObjectInput = str | Path | trimesh.Trimesh | ObjectSpec
"""An object as :func:`simulate_many` takes it: a mesh file [m], a mesh, or a prepared spec."""

_Task = tuple[str, list[int], np.ndarray, list[Any], list[np.ndarray | None]]
"""(object key, grasp indices, poses, joint values, the joints each grasp's type closes)."""


@dataclass(frozen=True)
class _Scenes:
    """What a physics worker is made from: the hand, the objects and the protocol (picklable)."""

    hand: HandSpec
    objects: dict[str, ObjectSpec]
    protocol: PhysicsProtocol
    early_stop: bool

    def __call__(self) -> _Simulators:
        return _Simulators(self)


class _Simulators:
    """A worker's simulators, one per object, each compiled the first time a task needs it."""

    def __init__(self, scenes: _Scenes):
        self.scenes = scenes
        self.sims: dict[str, GraspSimulator] = {}

    def get(self, key: str) -> GraspSimulator:
        if key not in self.sims:
            s = self.scenes
            self.sims[key] = GraspSimulator(s.hand, s.objects[key], s.protocol)
        return self.sims[key]


def _simulate_task(sims: _Simulators, task: _Task) -> list[tuple[int, PhysicsResult]]:
    key, indices, poses, qs, masks = task
    sim, early_stop = sims.get(key), sims.scenes.early_stop
    return [
        (i, sim.simulate(T, q, early_stop=early_stop, closing_joints=m))
        for i, T, q, m in zip(indices, poses, qs, masks, strict=True)
    ]


def _grasp_parts(grasp: Any) -> tuple[np.ndarray, Any]:
    """(T_object_palm (4, 4), q) of a grasp given as a pair, a mapping or an object."""
    if isinstance(grasp, Mapping):
        return _as_numpy(grasp["T_object_palm"]), grasp["q"]
    if hasattr(grasp, "T_object_palm") and hasattr(grasp, "q"):
        return _as_numpy(grasp.T_object_palm), grasp.q
    T, q = grasp
    return _as_numpy(T), q


def _split_grasps(grasps: Any) -> tuple[list[np.ndarray], list[Any]]:
    if isinstance(grasps, tuple) and len(grasps) == 2 and getattr(grasps[0], "ndim", None) == 3:
        poses, qs = _as_numpy(grasps[0]), _as_numpy(grasps[1])
        if len(poses) != len(qs):
            raise ValueError(f"{len(poses)} poses but {len(qs)} joint value rows")
        return list(poses), list(qs)
    parts = [_grasp_parts(g) for g in grasps]
    return [p[0] for p in parts], [q if isinstance(q, Mapping) else _as_numpy(q) for _, q in parts]


def _is_single_object(objects: Any) -> bool:
    return isinstance(objects, str | Path | trimesh.Trimesh | ObjectSpec)


def _prepare_object(obj: ObjectInput, protocol: PhysicsProtocol, cache_dir: Path | str | None) -> ObjectSpec:
    if isinstance(obj, ObjectSpec):
        return obj
    mesh = obj if isinstance(obj, trimesh.Trimesh) else trimesh.load(str(obj), force="mesh")
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise ValueError(f"object {obj} holds no triangle mesh")
    return object_spec(mesh, protocol, cache_dir=cache_dir)


def _object_key(obj: ObjectInput) -> str:
    if isinstance(obj, ObjectSpec):
        return obj.decomposition.key
    if isinstance(obj, trimesh.Trimesh):
        return mesh_hash(obj)
    return str(Path(obj).resolve())


def _hand(gripper: str | HandSpec | GripperLike) -> HandSpec:
    if isinstance(gripper, HandSpec):
        return gripper
    if isinstance(gripper, str):
        from ...hand.gripper import Gripper

        gripper = Gripper.from_name(gripper)  # type: ignore[assignment]
    return hand_spec(gripper)  # type: ignore[arg-type]


def simulate_many(
    gripper: str | HandSpec | GripperLike,
    objects: ObjectInput | Sequence[ObjectInput],
    grasps: Any,
    protocol: PhysicsProtocol = GOAG_MJ_V1,
    *,
    workers: int | None = None,
    ray_address: str | None = None,
    progress: bool = True,
    early_stop: bool = True,
    cache_dir: Path | str | None = None,
    closing_joints: np.ndarray | Sequence[np.ndarray | None] | None = None,
) -> list[PhysicsResult]:
    """Run the physics test on many grasps, in parallel; results in the order of ``grasps``.

    Args:
        gripper: a registered gripper name, a gripper object, or its :class:`HandSpec`.
        objects: one object for every grasp, or a sequence with one object per grasp (mesh
            files [m], meshes or :class:`ObjectSpec`); each distinct object is decomposed once.
        grasps: a sequence of ``(T_object_palm (4, 4), q)`` pairs, of mappings or objects with
            ``T_object_palm`` and ``q``, or one pair of arrays ``(poses (B, 4, 4), q (B, D))``.
        protocol: the test's constants.
        workers: processes (default: the usable CPU cores); 1 runs in this process.
        ray_address: run on this Ray cluster ("auto", "ray://host:10001", …), one actor per
            worker, instead of local processes; needs ``pip install goag[ray]``.
        progress: show a tqdm progress bar.
        early_stop: stop each grasp at its first failing sample (see :meth:`GraspSimulator.simulate`).
        cache_dir: decomposition cache folder (default ``objects/cache/``).
        closing_joints: per grasp, the joints its type closes ((D,) bool over the hand's
            ``joint_names``, or None for every joint), as (B, D) or a sequence of B rows; read only
            by a protocol with ``close_type_only`` (:meth:`GraspSimulator.simulate`). None: every
            joint of every grasp.
    """
    poses, qs = _split_grasps(grasps)
    n = len(poses)
    masks: list[np.ndarray | None] = [None] * n if closing_joints is None else list(closing_joints)
    if len(masks) != n:
        raise ValueError(f"{len(masks)} closing_joints rows for {n} grasps")
    if _is_single_object(objects):
        per_grasp: list[ObjectInput] = [objects] * n  # type: ignore[list-item]
    else:
        per_grasp = list(objects)  # type: ignore[arg-type]
        if len(per_grasp) != n:
            raise ValueError(f"{len(per_grasp)} objects for {n} grasps; give one object or one per grasp")
    if n == 0:
        return []
    hand = _hand(gripper)
    if ray_address is not None:
        import_ray()  # before the objects are decomposed: a missing Ray is said at once

    keys = [_object_key(o) for o in per_grasp]
    specs: dict[str, ObjectSpec] = {}
    for key, obj in zip(keys, per_grasp, strict=True):
        if key not in specs:
            specs[key] = _prepare_object(obj, protocol, cache_dir)

    spread = default_workers() if workers is None else max(1, workers)  # for the chunk size only
    by_object: dict[str, list[int]] = {}
    for i, key in enumerate(keys):
        by_object.setdefault(key, []).append(i)
    chunk = max(1, min(64, math.ceil(n / (4 * spread))))
    tasks: list[_Task] = []
    for key, idx in by_object.items():
        for s in range(0, len(idx), chunk):
            part = idx[s : s + chunk]
            tasks.append(
                (
                    key,
                    part,
                    np.stack([poses[i] for i in part]),
                    [qs[i] for i in part],
                    [masks[i] for i in part],
                )
            )

    results: list[PhysicsResult | None] = [None] * n
    scenes = _Scenes(hand, specs, protocol, early_stop)
    with tqdm(total=n, desc=f"physics {protocol.name}", unit="grasp", disable=not progress) as bar:
        done = run_tasks(scenes, _simulate_task, tasks, workers=workers, ray_address=ray_address)
        for _, part in done:
            for i, r in part:
                results[i] = r
            bar.update(len(part))
    assert all(r is not None for r in results)
    return results  # type: ignore[return-value]
