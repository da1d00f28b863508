"""Grasp quality on the shipped demo objects: penetration, contact distance, joint limits.

    python benchmarks/bench_quality.py --gripper allegro --grasps 20

For every object of ``objects/demo.txt``: the median over grasps of the maximum penetration depth
of the hand in the object, the median distance from the predicted contacts to their assigned
links, and whether any joint left its limits.
"""

from __future__ import annotations

import argparse

import numpy as np

from goag.hand.gripper import GRIPPERS_ROOT
from goag.plan.objects import load_object, load_object_set
from goag.plan.planner import GraspPlanner, PlannerConfig


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--gripper", default="allegro")
    parser.add_argument("--grasps", type=int, default=20)
    parser.add_argument("--objects", default=str(GRIPPERS_ROOT.parent / "objects" / "demo.txt"))
    args = parser.parse_args()
    planner = GraspPlanner.from_pretrained(args.gripper, PlannerConfig())
    lower, upper = planner.gripper.lower.cpu().numpy(), planner.gripper.upper.cpu().numpy()
    pens, dists, outside = [], [], 0
    print(f"{'object':<12} {'median max pen. mm':>19} {'median contact dist. mm':>24} {'FC passed':>10}")
    for path in load_object_set(args.objects):
        obj = load_object(path)
        g = planner.plan(obj, num_grasps=args.grasps, seed=0)
        outside += int(((g.q < lower - 1e-6) | (g.q > upper + 1e-6)).any(axis=1).sum())
        pens.append(g.max_penetration)
        dists.append(g.contact_distance)
        print(
            f"{obj.name:<12} {1000 * np.median(g.max_penetration):>19.2f} "
            f"{1000 * np.nanmedian(g.contact_distance):>24.2f} {int(g.force_closure.sum()):>6}/{len(g)}"
        )
    pen, dist = np.concatenate(pens), np.concatenate(dists)
    print(
        f"all objects: median max penetration {1000 * np.median(pen):.2f} mm, median contact distance "
        f"{1000 * np.nanmedian(dist):.2f} mm, grasps with a joint outside its limits: {outside}"
    )


if __name__ == "__main__":
    main()
