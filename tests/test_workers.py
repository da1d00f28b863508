"""One way to run work in parallel (goag/eval/workers.py): in this process, in local processes and
on a real Ray cluster of two nodes, with workers lost mid-run."""

from __future__ import annotations

import os
import signal
from dataclasses import replace
from functools import partial
from pathlib import Path

import numpy as np
import pytest
from conftest import untrained_allegro

from goag.errors import GoagError
from goag.eval.workers import LostWorkerError, run_tasks

OBJECTS = Path(__file__).resolve().parents[1] / "objects"


def _offset(value: int) -> int:
    return value


def _add(offset: int, task: int) -> tuple[int, int]:
    return task + offset, os.getpid()


def _dies_once(marker: str, offset: int, task: int) -> tuple[int, int]:
    """Task 3 kills its own process the first time it runs (the marker file says it did)."""
    if task == 3 and not os.path.exists(marker):
        Path(marker).write_text("died")
        os.kill(os.getpid(), signal.SIGKILL)
    return task + offset, os.getpid()


def _always_dies(offset: int, task: int) -> int:
    os.kill(os.getpid(), signal.SIGKILL)
    return task


def _fails(offset: int, task: int) -> int:
    if task == 2:
        raise ValueError("task 2 is bad input")
    return task


def _cannot_start() -> int:
    raise GoagError("this worker cannot load its planner")


@pytest.mark.parametrize("workers", [1, 2])
def test_every_task_runs_once_in_this_process_or_in_workers(workers: int) -> None:
    got = dict(run_tasks(partial(_offset, 10), _add, list(range(7)), workers=workers))
    assert sorted(got) == list(range(7)) and [got[i][0] for i in range(7)] == list(range(10, 17))
    pids = {pid for _, pid in got.values()}
    assert (pids == {os.getpid()}) if workers == 1 else (os.getpid() not in pids)


def test_a_lost_worker_costs_only_its_tasks(tmp_path: Path) -> None:
    marker = tmp_path / "died"
    got = dict(run_tasks(partial(_offset, 10), partial(_dies_once, str(marker)), list(range(6)), workers=2))
    assert marker.is_file(), "no worker was lost: the test proves nothing"
    assert sorted(got) == list(range(6)) and [got[i][0] for i in range(6)] == list(range(10, 16))


def test_a_worker_lost_every_time_stops_the_run_with_the_reason() -> None:
    with pytest.raises(LostWorkerError, match=r"worker process died.*retries=1"):
        list(run_tasks(partial(_offset, 0), _always_dies, [0, 1], workers=2, retries=1))


def test_a_task_error_is_raised_as_it_is_not_retried() -> None:
    with pytest.raises(ValueError, match="task 2 is bad input"):
        list(run_tasks(partial(_offset, 0), _fails, list(range(4)), workers=2))


def test_a_worker_that_cannot_start_says_why() -> None:
    with pytest.raises(GoagError, match="cannot load its planner"):
        list(run_tasks(_cannot_start, _add, [0, 1, 2], workers=2))


# A real Ray cluster: a head and a second node (separate raylets) on this machine -------------------


@pytest.fixture
def ray_cluster():
    """A head and a second node, fresh for each test (nothing one test left on the cluster can hold
    up the next); a run that stalls fails after 5 minutes rather than hanging."""
    ray = pytest.importorskip("ray")
    import goag.eval.workers as workers

    stall, workers.STALL_TIMEOUT_S = workers.STALL_TIMEOUT_S, 300.0
    from ray.cluster_utils import Cluster

    # The nodes' worker processes inherit this environment: they import goag and these tests'
    # helpers as this process does.
    here = Path(__file__).resolve().parent
    saved = os.environ.get("PYTHONPATH")
    os.environ["PYTHONPATH"] = os.pathsep.join([str(here), str(here.parent), *([saved] if saved else [])])

    import inspect

    options = (
        {"enable_token_auth": False} if "enable_token_auth" in inspect.signature(Cluster).parameters else {}
    )
    cluster = Cluster(
        initialize_head=True, head_node_args={"num_cpus": 1, "include_dashboard": False}, **options
    )
    cluster.add_node(num_cpus=1)
    ray.init(address=cluster.address, log_to_driver=False)
    try:
        yield cluster
    finally:
        workers.STALL_TIMEOUT_S = stall
        ray.shutdown()
        cluster.shutdown()
        if saved is None:
            os.environ.pop("PYTHONPATH", None)
        else:
            os.environ["PYTHONPATH"] = saved


def _ray_workers() -> list[int]:
    """The processes of this module's Ray actors (Linux: their command line names the class)."""
    pids = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                if b"_RayWorker" in (entry / "cmdline").read_bytes():
                    pids.append(int(entry.name))
            except OSError:
                continue
    return pids


@pytest.mark.slow
def test_ray_runs_the_tasks_and_survives_a_lost_actor(ray_cluster, tmp_path: Path) -> None:
    marker = tmp_path / "died"
    got = dict(
        run_tasks(partial(_offset, 10), partial(_dies_once, str(marker)), list(range(8)), ray_address="auto")
    )
    assert marker.is_file(), "no actor was lost: the test proves nothing"
    assert sorted(got) == list(range(8)) and [got[i][0] for i in range(8)] == list(range(10, 18))
    assert len({pid for _, pid in got.values()}) >= 2, "the tasks did not spread over the actors"


@pytest.mark.slow
def test_a_dataset_on_ray_is_the_local_one_even_when_a_worker_is_killed(ray_cluster, tmp_path: Path) -> None:
    import torch

    from goag.eval.grasp_dataset import DatasetCommand, make_dataset
    from goag.plan.grasps import Grasps

    torch.set_num_threads(1)
    objects = tmp_path / "set.txt"
    objects.write_text("\n".join(str(OBJECTS / f"{n}.obj") for n in ("sphere", "box", "cylinder")) + "\n")
    cmd = replace(
        DatasetCommand(), objects=objects, grasps=4, chunk=1, batch_size=1, workers=1, progress=False
    )
    make_dataset(replace(cmd, out=tmp_path / "local"), untrained_allegro)

    killed: list[int] = []

    def kill_a_worker(label: str) -> None:
        if not killed:
            pids = _ray_workers()
            assert pids, "no Ray worker process found"
            os.kill(pids[0], signal.SIGKILL)
            killed.append(pids[0])

    on_ray = replace(cmd, out=tmp_path / "ray", ray_address="auto", workers=None)
    summary = make_dataset(on_ray, untrained_allegro, on_written=kill_a_worker)
    assert killed and sorted(summary.written) == ["box", "cylinder", "sphere"] and not summary.failed
    for name in ("sphere", "box", "cylinder"):
        local = Grasps.load(tmp_path / "local" / name / "grasps.npz")
        remote = Grasps.load(tmp_path / "ray" / name / "grasps.npz")
        np.testing.assert_array_equal(remote.q, local.q)
        physics = [(tmp_path / run / name / "physics.csv").read_text() for run in ("local", "ray")]
        assert physics[0] == physics[1]
