"""Planning speed: seconds per grasp and a per-stage breakdown at 1, 10, 100 and 1000 grasps.

    python benchmarks/bench_plan.py --gripper allegro --object mug --sizes 1 10 100 1000

Times are wall-clock on this machine, generation only (pose sampling, encoding, contact
prediction with force-closure resampling, joint optimisation); the object's field grid is built
once per object and reported separately, as the workbench and benchmarks reuse it.
"""

from __future__ import annotations

import argparse
import resource
import time

import torch

from goag.objects import load_object
from goag.planner import GraspPlanner, PlannerConfig, resolve_object_path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--gripper", default="allegro")
    parser.add_argument("--object", default="mug")
    parser.add_argument("--sizes", type=int, nargs="+", default=[1, 10, 100, 1000])
    parser.add_argument("--no-force-closure", action="store_true")
    parser.add_argument("--device", default="auto")
    args = parser.parse_args()
    cfg = PlannerConfig(force_closure=not args.no_force_closure)
    planner = GraspPlanner.from_pretrained(args.gripper, cfg, device=args.device)
    obj = load_object(resolve_object_path(args.object))
    start = time.perf_counter()
    planner.object_field(obj)
    print(f"{args.gripper} on {obj.name}, device {planner.device}, torch threads {torch.get_num_threads()}")
    print(f"object field grid (once per object): {time.perf_counter() - start:.2f} s")
    planner.plan(obj, num_grasps=2, seed=123)  # warm-up
    header = f"{'grasps':>7} {'total s':>8} {'s/grasp':>8}  stages (s)"
    print(header)
    for n in args.sizes:
        grasps = planner.plan(obj, num_grasps=n, seed=0)
        t = grasps.timings
        stages = ", ".join(f"{k} {v:.3f}" for k, v in t.items() if k != "total")
        print(f"{n:>7} {t['total']:>8.3f} {t['total'] / n:>8.4f}  {stages}")
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"peak memory (max RSS): {peak:.0f} MB")


if __name__ == "__main__":
    main()
