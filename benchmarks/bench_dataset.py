"""Throughput of ``goag dataset``: grasps per second against the number of workers.

    python benchmarks/bench_dataset.py --gripper allegro --objects objects/demo.txt --max-objects 6 \\
        --grasps 20 --workers 1 2
    python benchmarks/bench_dataset.py ... --ray-address auto --workers 4 8   # on a Ray cluster

Each setting makes a fresh dataset in a temporary folder and prints its wall time, grasps per
second, and the shares of the workers' time spent planning and in physics (from the objects'
``timings.json``), so that the bottleneck can be read off: the planner, the physics, or the writer.
Run it with nothing else on the machine.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from dataclasses import replace
from pathlib import Path

from goag.eval.benchmark import file_name
from goag.eval.grasp_dataset import DatasetCommand, make_dataset


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--gripper", default="allegro")
    parser.add_argument("--objects", type=Path, default=Path("objects/demo.txt"))
    parser.add_argument("--max-objects", type=int, default=6, help="the first N objects of the set")
    parser.add_argument("--grasps", type=int, default=20, help="grasps per object")
    parser.add_argument("--chunk", type=int, default=None, help="grasps per task (default: one object)")
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--protocol", nargs="+", default=["goag-mj-close"])
    parser.add_argument("--ray-address", default=None)
    args = parser.parse_args()

    with tempfile.TemporaryDirectory(prefix="goag-bench-dataset-") as tmp:
        subset = Path(tmp) / "objects.txt"
        lines = [line for line in _set_lines(args.objects) if line][: args.max_objects]
        subset.write_text("\n".join(lines) + "\n")
        print(
            f"{args.gripper}, {len(lines)} objects x {args.grasps} grasps, protocols {' '.join(args.protocol)}"
        )
        print("| workers | wall s | grasps/s | planning share | physics share | worker s per grasp |")
        print("|---:|---:|---:|---:|---:|---:|")
        for workers in args.workers:
            cmd = replace(
                DatasetCommand(),
                gripper=args.gripper,
                objects=subset,
                grasps=args.grasps,
                chunk=args.chunk,
                protocols=tuple(args.protocol),
                workers=workers,
                ray_address=args.ray_address,
                out=Path(tmp) / f"w{workers}",
                progress=False,
            )
            start = time.perf_counter()
            summary = make_dataset(cmd)
            wall = time.perf_counter() - start
            grasps = sum(o["num_grasps"] for o in summary.objects.values())
            times = [
                json.loads((cmd.out / file_name(label) / "timings.json").read_text())
                for label in summary.objects
            ]
            plan = sum(t["plan_s"] for t in times)
            physics = sum(t["physics_s"] for t in times)
            busy = plan + physics
            print(
                f"| {workers} | {wall:.1f} | {grasps / wall:.2f} | {plan / busy:.2f} | {physics / busy:.2f} "
                f"| {busy / max(1, grasps):.3f} |"
            )
            summary_path = cmd.out / "summary.json"
            assert json.loads(summary_path.read_text())["num_grasps"] == grasps


def _set_lines(path: Path) -> list[str]:
    """The set's mesh paths: a set list's lines (relative to the list), or a folder's meshes."""
    from goag.eval.benchmark import resolve_objects

    return [str(Path(o.path).resolve()) for o in resolve_objects(path)]


if __name__ == "__main__":
    main()
