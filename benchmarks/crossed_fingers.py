"""Crossed fingers of planned grasps: how many have two links more than 2 mm inside each other
after the optimiser and after closing, by the planner's test (`Gripper.pair_penetration`) and by
MuJoCo's on the hand alone (`goag.eval.sim.self_penetration`), and which link pairs.

    python benchmarks/crossed_fingers.py --gripper shadow --objects objects/mug.obj objects/box.obj --grasps 50
"""

from __future__ import annotations

import argparse
from collections import Counter

import numpy as np
import torch

from goag.eval.sim import hand_spec, self_penetration
from goag.plan.objects import load_object
from goag.plan.planner import GraspPlanner
from goag.plan.ranking import SELF_PENETRATION_LIMIT


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--gripper", default="allegro")
    parser.add_argument("--objects", nargs="+", default=["objects/mug.obj"])
    parser.add_argument("--grasps", type=int, default=50, help="palm poses per object (one candidate each)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    planner = GraspPlanner.from_pretrained(args.gripper)
    gripper = planner.gripper
    spec = hand_spec(gripper)
    n, limit = args.grasps, SELF_PENETRATION_LIMIT
    for path in args.objects:
        prepared = planner.prepare(load_object(path))
        T = planner.sample_poses(prepared.obj, n, args.seed)
        encoding = planner.encode(prepared, T)
        proposal = planner.propose(prepared, encoding, torch.Generator().manual_seed(args.seed))
        realised = planner.realise(prepared, encoding, proposal)
        for stage, q in (("optimised", realised.optimisation.q), ("closed", realised.q)):
            ours = gripper.pair_penetration(q, gripper.collision_pairs).amax(dim=1).numpy()
            theirs = self_penetration(spec, [spec.full_values(row.numpy()) for row in q])
            deepest = np.array([max(d.values(), default=0.0) for d in theirs])
            pairs = Counter(pair for d in theirs for pair, depth in d.items() if depth > limit)
            print(
                f"{args.gripper} {prepared.obj.name} {stage:9s}: > {1000 * limit:g} mm planner "
                f"{int((ours > limit).sum())}/{n}, MuJoCo {int((deepest > limit).sum())}/{n}; MuJoCo median "
                f"{1000 * np.median(deepest):.1f} mm, p90 {1000 * np.percentile(deepest, 90):.1f} mm; "
                f"pairs {pairs.most_common(4)}",
                flush=True,
            )


if __name__ == "__main__":
    main()
