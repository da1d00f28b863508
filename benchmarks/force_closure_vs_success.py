"""Does force closure predict physics success? Strict success of a benchmark run's grasps split by
the planner's force-closure check (on the predicted contacts) and by force closure of the realised
contacts (the links touching the object at the planned joints).

    python benchmarks/force_closure_vs_success.py runs/benchmark [--touch 0.002]

Realised contacts: the collision points (`Gripper.collision_surface`) closer than ``--touch`` to
the object at the planned q, labelled with their links, go through the planner's own check
(`GraspPlanner.check_force_closure`: one barycentre per link with enough points, projected on the
surface, the planner's friction model). Needs the run's saved grasps
(``<run>/grasps/<gripper>/<variant>/<object>.npz``).
"""

from __future__ import annotations

import argparse
import collections
import csv
from pathlib import Path

import numpy as np
import torch

from goag.plan.objects import GraspObject, load_object, resolve_object
from goag.plan.planner import ContactSelection, GraspPlanner, ObjectEncoding, PreparedObject


def touching_points(
    planner: GraspPlanner, obj: GraspObject, T_object_palm: np.ndarray, q: np.ndarray, touch: float
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The hand's collision points at ``q`` (B, D), palm frame (B, N, 3), which of them lie within
    ``touch`` of the object (B, N), and their links (B, N)."""
    gripper = planner.gripper
    T = torch.as_tensor(T_object_palm, dtype=torch.float32)
    with torch.no_grad():
        points = gripper.collision_surface_at(torch.as_tensor(q, dtype=torch.float32))[0]
        near = obj.signed_distance(points @ T[:, :3, :3].transpose(1, 2) + T[:, None, :3, 3]) < touch
    return points, near, gripper.collision_surface.link_index.expand_as(near)


def realised_force_closure(
    planner: GraspPlanner,
    obj: GraspObject,
    T_object_palm: np.ndarray,
    touching: tuple[torch.Tensor, torch.Tensor, torch.Tensor],
) -> np.ndarray:
    """(B,) bool: the planner's force-closure check on the links touching the object
    (:func:`touching_points`): their collision points near the surface stand in for the selected
    contacts."""
    points, near, links = touching
    # Collision points, not basis points: no index into W (the check reads points and validity).
    selection = ContactSelection(points, torch.full_like(links, -1), near, near.float())
    encoding = ObjectEncoding(
        torch.empty(len(points), 0), torch.as_tensor(T_object_palm, dtype=torch.float32)
    )
    check = planner.check_force_closure(PreparedObject(obj, None), encoding, selection, links)
    return check.passed.cpu().numpy()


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
        touching = touching_points(planner, obj, saved["T_object_palm"], saved["q"], args.touch)
        realised = realised_force_closure(planner, obj, saved["T_object_palm"], touching)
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
