"""Does force closure predict physics success? Strict success of a benchmark run's grasps split by
the planner's force-closure check (on the predicted contacts) and by force closure of the realised
contacts (the links touching the object at the planned joints).

    python benchmarks/force_closure_vs_success.py runs/benchmark [--touch 0.002]

Realised contacts: the collision points (`Gripper.collision_surface`) closer than ``--touch`` to
the object at the planned q (`goag.plan.ranking.touching_points`), labelled with their links, go
through the planner's own check (`GraspPlanner.realised_force_closure`: one barycentre per link
with enough points, projected on the surface, the planner's friction model), as the ranking does. Needs the run's saved grasps
(``<run>/grasps/<gripper>/<variant>/<object>.npz``).
"""

from __future__ import annotations

import argparse
import collections
import csv
from pathlib import Path

import numpy as np
import torch

from goag.plan.objects import load_object, resolve_object
from goag.plan.planner import GraspPlanner, PreparedObject
from goag.plan.ranking import touching_points


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("run", type=Path)
    parser.add_argument("--touch", type=float, default=0.002, help="contact distance [m]")
    args = parser.parse_args()
    rows = list(csv.DictReader((args.run / "grasps.csv").open()))
    success = {
        (r["protocol"], r["gripper"], r["variant"], r["object"], int(r["grasp"])): int(
            r["strict_success"] in ("1", "True")
        )
        for r in rows
    }
    predicted = {
        (r["gripper"], r["variant"], r["object"], int(r["grasp"])): r["force_closure"] in ("1", "True")
        for r in rows
    }
    split: dict[tuple, list[int]] = collections.defaultdict(lambda: [0, 0])
    planners: dict[str, GraspPlanner] = {}
    for path in sorted((args.run / "grasps").glob("*/*/*.npz")):
        gripper_name, variant, obj_name = path.parts[-3], path.parts[-2], path.stem
        if gripper_name not in planners:
            planners[gripper_name] = GraspPlanner.from_pretrained(gripper_name, device="cpu")
        saved = np.load(path)
        planner, obj = planners[gripper_name], load_object(resolve_object(obj_name))
        T = torch.as_tensor(saved["T_object_palm"], dtype=torch.float32)
        q = torch.as_tensor(saved["q"], dtype=torch.float32)
        touching = touching_points(planner.gripper, obj, T, q, args.touch)
        realised = planner.realised_force_closure(PreparedObject(obj, None), T, touching).cpu().numpy()
        for protocol in sorted({k[0] for k in success}):
            for b, real in enumerate(realised):
                s = success[(protocol, gripper_name, variant, obj_name, b)]
                fc = predicted[(gripper_name, variant, obj_name, b)]
                for check, passed in (("predicted", fc), ("realised", real)):
                    entry = split[(gripper_name, protocol, variant, check, bool(passed))]
                    entry[0] += 1
                    entry[1] += s
    print(
        f"{args.run}: strict success % (grasps) by force closure of the predicted and the realised contacts"
    )
    print(f"{'gripper':<9}{'protocol':<15}{'variant':<8}{'check':<11}{'passed':>16}{'failed':>16}")
    for key in sorted({k[:4] for k in split}):
        cells = []
        for passed in (True, False):
            n, s = split.get((*key, passed), [0, 0])
            cells.append(f"{100 * s / n:.1f} ({n})" if n else "-")
        print(f"{key[0]:<9}{key[1]:<15}{key[2]:<8}{key[3]:<11}{cells[0]:>16}{cells[1]:>16}")


if __name__ == "__main__":
    main()
