"""Tasks spread over workers that each keep what they made: local processes or Ray actors.

A worker is made once by ``make()`` (a picklable callable: a planner, a set of physics scenes) and
then runs tasks, ``run(state, task)``, one at a time. :func:`run_tasks` yields each task's result as
it finishes, with the task's index. The same call runs in this process (``workers=1``), in a pool of
local processes (started with ``spawn``, so it behaves the same on Linux, macOS and Windows), or on
a Ray cluster (``ray_address``: one actor per worker). This is the one way goag runs work in
parallel: the physics test of many grasps (:func:`goag.eval.sim.simulate_many`) and the dataset
(:mod:`goag.eval.grasp_dataset`) both go through it.

A worker that is lost (its process killed, out of memory, a crash in a native library, a node
gone) costs only the tasks it held: they are run again on a fresh worker, up to ``retries`` times
each. An exception raised by a task itself is not retried: it is raised here, as it would be in one
process.
"""

from __future__ import annotations

import contextlib
import importlib
import multiprocessing as mp
import os
import pickle
import tempfile
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any, TypeVar

from ..errors import GoagError

S = TypeVar("S")
T = TypeVar("T")
R = TypeVar("R")

__all__ = ["LostWorkerError", "MissingRayError", "default_workers", "import_ray", "run_tasks"]

IN_FLIGHT = 2
"""Tasks handed to each worker ahead: one running, one waiting, so that no worker idles between
tasks, and an interrupt or a lost worker leaves little work in flight."""

STALL_TIMEOUT_S = 1800.0
"""On Ray: how long the run waits with no task finishing before it stops with an error (a cluster
that lost every node, or cannot place a new worker, would otherwise wait forever)."""

MAIN_GUARD = '`if __name__ == "__main__":` (workers are started with spawn, which re-imports the main module)'
"""The fix for a script that starts workers from its top-level code."""


class LostWorkerError(GoagError):
    """Workers were lost more often than the retries allow."""


def default_workers() -> int:
    """The CPU cores this process may use."""
    if hasattr(os, "sched_getaffinity"):
        return max(1, len(os.sched_getaffinity(0)))
    return max(1, os.cpu_count() or 1)


def run_tasks(
    make: Callable[[], S],
    run: Callable[[S, T], R],
    tasks: Sequence[T],
    *,
    workers: int | None = None,
    ray_address: str | None = None,
    retries: int = 2,
) -> Iterator[tuple[int, R]]:
    """Run ``run(state, task)`` for every task, ``state = make()`` made once per worker; yield
    ``(index, result)`` as the tasks finish (not in order).

    Args:
        make: makes a worker's state; picklable (a module-level function or class, or a
            ``functools.partial`` of one) unless everything runs in this process.
        run: runs one task on a worker's state; picklable likewise.
        tasks: picklable task descriptions.
        workers: local processes, or Ray actors (default: the usable CPU cores; on Ray, the
            cluster's CPUs); 1 without ``ray_address`` runs in this process.
        ray_address: run on this Ray cluster (``auto``, ``ray://host:10001``; ``local`` starts one
            in this process) instead of local processes; needs ``pip install goag[ray]``.
        retries: how many times a task whose worker was lost is run again.
    """
    if not tasks:
        return iter(())
    if ray_address is not None:
        return _run_ray(make, run, tasks, workers, ray_address, retries)
    count = min(default_workers() if workers is None else max(1, workers), len(tasks))
    if count == 1:
        return _run_here(make, run, tasks)
    return _run_processes(make, run, tasks, count, retries)


def _run_here(make: Callable[[], S], run: Callable[[S, T], R], tasks: Sequence[T]) -> Iterator[tuple[int, R]]:
    state = make()
    for i, task in enumerate(tasks):
        yield i, run(state, task)


class _Schedule:
    """Which tasks are left, which ran how often, and the error when a task has run out of tries."""

    def __init__(self, count: int, retries: int):
        self.todo = list(range(count))[::-1]  # popped from the end: in order
        self.tries = [0] * count
        self.retries = retries

    def next(self) -> int:
        i = self.todo.pop()
        self.tries[i] += 1
        return i

    def lost(self, indices: Sequence[int], what: str) -> None:
        """The tasks of a lost worker go back to the front of the queue."""
        for i in indices:
            if self.tries[i] > self.retries:
                raise LostWorkerError(
                    f"{what}; task {i} was lost with its worker {self.tries[i]} times "
                    f"(retries={self.retries}), so the run stops. If this was called from a script, "
                    f"check that its top-level code is under {MAIN_GUARD}"
                )
            self.todo.append(i)


# Local processes ----------------------------------------------------------------------------------

_STATE: Any = None


class _StartFailed:
    """A worker whose ``make()`` raised: each task it is given raises that error, so that the
    caller sees why (a pool whose initializer raises only reports a broken pool)."""

    def __init__(self, error: BaseException):
        self.error = error


def _init_from_file(path: str) -> None:
    """Make this process's worker state from a pickled ``make``: it passes through a file, not
    through the pipe that starts the worker (a worker that dies while starting reads no more of
    that pipe, and a parent writing a large scene into it would wait forever)."""
    global _STATE
    try:
        with open(path, "rb") as f:
            make = pickle.load(f)
        _STATE = make()
    except Exception as error:
        _STATE = _StartFailed(error)


def _call(run: Callable[[Any, T], R], task: T) -> R:
    if isinstance(_STATE, _StartFailed):
        raise _STATE.error
    return run(_STATE, task)


def _run_processes(
    make: Callable[[], S], run: Callable[[S, T], R], tasks: Sequence[T], count: int, retries: int
) -> Iterator[tuple[int, R]]:
    if getattr(mp.current_process(), "_inheriting", False):
        raise GoagError(
            "workers were asked for while a worker process was starting up: the script that asked "
            f"runs its code at import time. Put that code under {MAIN_GUARD}"
        )
    schedule = _Schedule(len(tasks), retries)
    with contextlib.ExitStack() as stack:
        spec = tempfile.NamedTemporaryFile(prefix="goag-worker-", suffix=".pkl", delete=False)
        stack.callback(os.unlink, spec.name)
        with spec:
            pickle.dump(make, spec, protocol=pickle.HIGHEST_PROTOCOL)
        while schedule.todo:
            pool = ProcessPoolExecutor(
                count, mp_context=mp.get_context("spawn"), initializer=_init_from_file, initargs=(spec.name,)
            )
            running: dict[Future[R], int] = {}
            try:
                while schedule.todo or running:
                    while schedule.todo and len(running) < IN_FLIGHT * count:
                        i = schedule.next()
                        running[pool.submit(_call, run, tasks[i])] = i
                    done, _ = wait(running, return_when=FIRST_COMPLETED)
                    for future in done:
                        result = future.result()  # a broken pool raises here, the task still running
                        yield running.pop(future), result
            except BrokenProcessPool:
                # A process died: the pool is gone with every task it held; a new one runs them.
                lost = list(running.values())
                for future in running:
                    future.cancel()
                schedule.lost(lost, "a worker process died (killed, out of memory, or crashed)")
            finally:
                pool.shutdown(wait=True, cancel_futures=True)


# Ray ----------------------------------------------------------------------------------------------


class _RayWorker:
    """The state of one Ray actor."""

    def __init__(self, make: Callable[[], Any]):
        self.state = make()

    def run(self, run: Callable[[Any, Any], Any], task: Any) -> Any:
        return run(self.state, task)


class MissingRayError(GoagError, ImportError):
    """Ray was asked for and is not installed."""


def import_ray() -> Any:
    """The ``ray`` module, or an error that says how to install it."""
    try:
        import ray
    except ImportError as exc:
        raise MissingRayError("running on a Ray cluster needs Ray: pip install goag[ray]") from exc
    return ray


def _run_ray(
    make: Callable[[], S],
    run: Callable[[S, T], R],
    tasks: Sequence[T],
    workers: int | None,
    address: str,
    retries: int,
) -> Iterator[tuple[int, R]]:
    ray = import_ray()
    # What a lost actor raises (ActorUnavailableError exists in newer Ray only).
    errors = importlib.import_module("ray.exceptions")
    lost_errors = tuple(
        getattr(errors, name)
        for name in ("RayActorError", "ActorDiedError", "ActorUnavailableError")
        if hasattr(errors, name)
    )
    if not ray.is_initialized():
        ray.init(address=None if address == "local" else address, log_to_driver=False)
    free = ray.available_resources().get("CPU", 0.0)
    count = workers or max(1, int(ray.cluster_resources().get("CPU", 1)))
    count = min(count, len(tasks))
    actor_class = ray.remote(num_cpus=1)(_RayWorker)
    make_ref, run_ref = ray.put(make), ray.put(run)
    actors = [actor_class.remote(make_ref) for _ in range(count)]
    load = {a: 0 for a in actors}
    running: dict[Any, tuple[int, Any]] = {}
    schedule = _Schedule(len(tasks), retries)
    try:
        while schedule.todo or running:
            for actor in list(load):
                while schedule.todo and load[actor] < IN_FLIGHT:
                    i = schedule.next()
                    running[actor.run.remote(run_ref, tasks[i])] = (i, actor)
                    load[actor] += 1
            done, _ = ray.wait(list(running), num_returns=1, timeout=STALL_TIMEOUT_S)
            if not done:
                raise LostWorkerError(
                    f"no Ray task finished for {STALL_TIMEOUT_S:.0f} s with {len(running)} running and "
                    f"{len(schedule.todo)} waiting (goag.eval.workers.STALL_TIMEOUT_S); check the "
                    "cluster's nodes (`ray status`)"
                )
            i, actor = running.pop(done[0])
            try:
                result = ray.get(done[0])
            except lost_errors:
                # Its other tasks are lost with it: take them back, and make a new worker.
                held = [ref for ref, (_, a) in running.items() if a is actor]
                gone = [running.pop(ref)[0] for ref in held]
                del load[actor]
                load[actor_class.remote(make_ref)] = 0
                schedule.lost([i, *gone], "a Ray worker was lost")
                continue
            load[actor] -= 1
            yield i, result
    finally:
        for actor in load:
            ray.kill(actor)
        # ray.kill returns before the actors' CPUs are free again; a next run in this driver that
        # asked for them at once could wait for actors that never start.
        deadline = time.monotonic() + 30.0
        while ray.available_resources().get("CPU", 0.0) < free and time.monotonic() < deadline:
            time.sleep(0.1)
