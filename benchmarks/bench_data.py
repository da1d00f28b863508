"""Training-data generation speed: samples per second at M basis points.

    python benchmarks/bench_data.py --gripper allegro --configs 8 --workers 1 2

Each worker process runs its own generator with one torch thread; the figure is the number of
samples (configurations × grasp types × sets per type) written per second of wall time.
"""

from __future__ import annotations

import argparse
import multiprocessing
import time

import torch

from goag.hand.gripper import Gripper
from goag.hand.taxonomy import Taxonomy
from goag.hand.workspace import Workspace
from goag.learn.data import DataConfig, SampleGenerator


def _run(task: tuple[str, int, int, int]) -> int:
    name, configs, seed, threads = task
    torch.set_num_threads(threads)
    gripper = Gripper.from_name(name)
    workspace = Workspace.for_gripper(gripper, progress=False)
    generator = SampleGenerator(gripper, Taxonomy.for_gripper(gripper), workspace.points, DataConfig())
    count = 0
    for batch in generator.batches(configs, seed=seed):
        count += len(batch["contact"])
    return count


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--gripper", default="allegro")
    parser.add_argument("--configs", type=int, default=8, help="configurations per worker")
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    args = parser.parse_args()
    _run((args.gripper, 1, 123, 1))  # warm-up: builds caches, imports
    ctx = multiprocessing.get_context("spawn")
    for workers in args.workers:
        with ctx.Pool(workers) as pool:
            pool.map(_run, [(args.gripper, 1, 999 + i, 1) for i in range(workers)])  # start-up outside timing
            start = time.perf_counter()
            counts = pool.map(_run, [(args.gripper, args.configs, i, 1) for i in range(workers)])
            wall = time.perf_counter() - start
        # Each task also loads the gripper and workspace (~0.5 s); that stays in the figure.
        print(f"{args.gripper}, M=8192, {workers} worker(s): {sum(counts)} samples in {wall:.1f} s")
        print(f"{sum(counts) / wall:.0f} samples/s")


if __name__ == "__main__":
    main()
