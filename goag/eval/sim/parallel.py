"""Many grasps through the physics test: a process pool, or Ray tasks on a cluster.

Workers rebuild the MuJoCo scenes from picklable specs (:class:`~goag.eval.sim.mjcf.HandSpec`,
:class:`~goag.eval.sim.mjcf.ObjectSpec`, poses and joint values as arrays), so the pool uses the
``spawn`` start method and works the same on Linux, macOS and Windows. Scripts that call
:func:`simulate_many` with ``workers > 1`` need the usual ``if __name__ == "__main__":`` guard.
Object decompositions are computed (or read from the cache) once, in the calling process.
"""

from __future__ import annotations

import contextlib
import math
import multiprocessing as mp
import os
import pickle
import tempfile
from collections.abc import Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path
from typing import Any

import numpy as np
import trimesh
from tqdm.auto import tqdm

from ...errors import GoagError
from .decomposition import mesh_hash
from .mjcf import GripperLike, HandSpec, ObjectSpec, _as_numpy, hand_spec, object_spec
from .physics import GraspSimulator, PhysicsResult
from .protocol import GOAG_MJ_V1, PhysicsProtocol

ObjectInput = str | Path | trimesh.Trimesh | ObjectSpec
"""An object as :func:`simulate_many` takes it: a mesh file [m], a mesh, or a prepared spec."""

_Task = tuple[str, list[int], np.ndarray, list[Any], list[np.ndarray | None]]
"""(object key, grasp indices, poses, joint values, the joints each grasp's type closes)."""

_worker_hand: HandSpec | None = None
_worker_objects: dict[str, ObjectSpec] = {}
_worker_protocol: PhysicsProtocol = GOAG_MJ_V1
_worker_early_stop = True
_worker_sims: dict[str, GraspSimulator] = {}


def _init_worker(
    hand: HandSpec, objects: dict[str, ObjectSpec], protocol: PhysicsProtocol, early_stop: bool
) -> None:
    global _worker_hand, _worker_objects, _worker_protocol, _worker_early_stop
    _worker_hand, _worker_objects, _worker_protocol, _worker_early_stop = hand, objects, protocol, early_stop
    _worker_sims.clear()


def _init_worker_from_file(path: str) -> None:
    """`_init_worker` with its arguments read from a pickle file: the scene passes through a file,
    not through the pipe that starts the worker. A worker that dies while starting (a script
    without a main guard) reads no more of that pipe, and a parent writing a scene larger than the
    pipe's buffer into it would wait forever."""
    with open(path, "rb") as f:
        _init_worker(*pickle.load(f))


def _run_task(task: _Task) -> list[tuple[int, PhysicsResult]]:
    key, indices, poses, qs, masks = task
    sim = _worker_sims.get(key)
    if sim is None:
        assert _worker_hand is not None, "worker not initialised"
        sim = GraspSimulator(_worker_hand, _worker_objects[key], _worker_protocol)
        _worker_sims[key] = sim
    return [
        (i, sim.simulate(T, q, early_stop=_worker_early_stop, closing_joints=m))
        for i, T, q, m in zip(indices, poses, qs, masks, strict=True)
    ]


def _ray_task(
    hand: HandSpec, obj: ObjectSpec, protocol: PhysicsProtocol, early_stop: bool, task: _Task
) -> list[tuple[int, PhysicsResult]]:
    _init_worker(hand, {task[0]: obj}, protocol, early_stop)
    return _run_task(task)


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


_MAIN_GUARD = (
    '`if __name__ == "__main__":` (workers are started with spawn, which re-imports the main module)'
)
"""The fix for a script that starts workers from its top-level code, named in both errors about it."""


def _default_workers() -> int:
    if hasattr(os, "sched_getaffinity"):
        return max(1, len(os.sched_getaffinity(0)))
    return max(1, os.cpu_count() or 1)


def _import_ray() -> Any:
    try:
        import ray
    except ImportError as exc:
        raise ImportError("simulate_many(ray_address=...) needs Ray: pip install goag[ray]") from exc
    return ray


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
        ray_address: run as Ray tasks on this cluster ("auto", "ray://host:10001", …) instead
            of a local pool; needs ``pip install goag[ray]``.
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
    if getattr(mp.current_process(), "_inheriting", False):
        raise GoagError(
            "simulate_many was called while a physics worker process was starting up: the script "
            f"that called it runs its code at import time. Put that code under {_MAIN_GUARD}"
        )
    hand = _hand(gripper)
    ray = _import_ray() if ray_address is not None else None

    keys = [_object_key(o) for o in per_grasp]
    specs: dict[str, ObjectSpec] = {}
    for key, obj in zip(keys, per_grasp, strict=True):
        if key not in specs:
            specs[key] = _prepare_object(obj, protocol, cache_dir)

    workers = _default_workers() if workers is None else max(1, workers)
    by_object: dict[str, list[int]] = {}
    for i, key in enumerate(keys):
        by_object.setdefault(key, []).append(i)
    chunk = max(1, min(64, math.ceil(n / (4 * workers))))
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
    bar = tqdm(total=n, desc=f"physics {protocol.name}", unit="grasp", disable=not progress)
    stack = contextlib.ExitStack()
    try:
        if ray is not None:
            if not ray.is_initialized():
                ray.init(address=ray_address)
            remote = ray.remote(_ray_task)
            hand_ref, protocol_ref = ray.put(hand), ray.put(protocol)
            obj_refs = {k: ray.put(v) for k, v in specs.items()}
            pending = [remote.remote(hand_ref, obj_refs[t[0]], protocol_ref, early_stop, t) for t in tasks]
            while pending:
                done, pending = ray.wait(pending, num_returns=1)
                for i, r in ray.get(done[0]):
                    results[i] = r
                    bar.update(1)
        elif workers == 1 or len(tasks) == 1:
            _init_worker(hand, specs, protocol, early_stop)
            try:
                for task in tasks:
                    for i, r in _run_task(task):
                        results[i] = r
                        bar.update(1)
            finally:
                _init_worker(hand, {}, protocol, early_stop)
        else:
            # An executor, not multiprocessing.Pool: a worker that dies (killed, out of memory, a
            # crash inside MuJoCo) breaks it with an error, where a Pool waits for the lost task forever.
            scene = tempfile.NamedTemporaryFile(prefix="goag-physics-", suffix=".pkl", delete=False)
            stack.callback(os.unlink, scene.name)
            with scene:
                pickle.dump((hand, specs, protocol, early_stop), scene, protocol=pickle.HIGHEST_PROTOCOL)
            with ProcessPoolExecutor(
                min(workers, len(tasks)),
                mp_context=mp.get_context("spawn"),
                initializer=_init_worker_from_file,
                initargs=(scene.name,),
            ) as pool:
                try:
                    for future in as_completed([pool.submit(_run_task, task) for task in tasks]):
                        for i, r in future.result():
                            results[i] = r
                            bar.update(1)
                except BrokenProcessPool as exc:
                    raise GoagError(
                        "a physics worker process died (killed, out of memory, or crashed in MuJoCo) "
                        f"after {bar.n} of {n} grasps; rerun with workers=1 to find the grasp. If this "
                        f"was called from a script, check that the script's top-level code is under {_MAIN_GUARD}"
                    ) from exc
    finally:
        bar.close()
        stack.close()
    assert all(r is not None for r in results)
    return results  # type: ignore[return-value]
