"""Planning fingerprint: plan a few grasps with fixed seeds and save (or compare) the outputs.

    python benchmarks/plan_fingerprint_opt.py --save before.npz
    python benchmarks/plan_fingerprint_opt.py --compare before.npz [--save after.npz]

A refactoring that claims to leave the planner's arithmetic unchanged runs it before and after:
``--compare`` prints, per gripper and object, the largest difference in the joint values, the palm
poses and the energies, and whether they are bit for bit equal. CPU, one thread, shipped weights.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch
from goag.objects import load_object, resolve_object
from goag.planner import GraspPlanner, PlannerConfig

GRIPPERS = ("allegro", "barrett", "shadow")
OBJECTS = ("sphere", "mug")
ENERGIES = ("total", "dist", "pen", "spen", "joints")


def fingerprint(num_grasps: int, seed: int) -> dict[str, np.ndarray]:
    """Planned q, T_object_palm and energies per gripper and object, keyed ``<gripper>/<object>/<what>``."""
    out: dict[str, np.ndarray] = {}
    for name in GRIPPERS:
        planner = GraspPlanner.from_pretrained(name, PlannerConfig(), device="cpu")
        for object_name in OBJECTS:
            obj = load_object(resolve_object(object_name))
            grasps = planner.plan(obj, num_grasps=num_grasps, seed=seed)
            key = f"{name}/{object_name}"
            out[f"{key}/q"] = grasps.q
            out[f"{key}/T_object_palm"] = grasps.T_object_palm
            for term in ENERGIES:
                out[f"{key}/energy_{term}"] = grasps.energies[term]
            print(f"{key}: {len(grasps)} grasps, mean total energy {grasps.energies['total'].mean():.6g}")
    return out


def compare(before: dict[str, np.ndarray], after: dict[str, np.ndarray]) -> bool:
    """Print the largest difference per array; True when every array is bit for bit equal."""
    identical = True
    for key in sorted(before):
        a, b = before[key], after.get(key)
        if b is None or a.shape != b.shape:
            print(f"{key}: missing or reshaped")
            identical = False
            continue
        same = np.array_equal(a, b)
        identical &= same
        if same:
            print(f"{key}: identical")
            continue
        per_grasp = np.abs(a - b).reshape(len(a), -1).max(axis=1)
        print(
            f"{key}: max |diff| {per_grasp.max():.3g}, median {np.median(per_grasp):.3g}, "
            f"{int((per_grasp > 1e-3).sum())} of {len(a)} grasps above 1e-3"
        )
    return identical


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--save", type=Path, help="write the fingerprint to this .npz")
    parser.add_argument("--compare", type=Path, help="compare with the fingerprint in this .npz")
    parser.add_argument("--grasps", type=int, default=10)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    if args.save is None and args.compare is None:
        parser.error("give --save, --compare or both")
    torch.set_num_threads(1)
    now = fingerprint(args.grasps, args.seed)
    if args.save is not None:
        np.savez(args.save, **now)
        print(f"wrote {args.save}")
    if args.compare is None:
        return
    with np.load(args.compare) as stored:
        before = {k: stored[k] for k in stored.files}
    print("bit for bit equal" if compare(before, now) else "differences above")


if __name__ == "__main__":
    main()
