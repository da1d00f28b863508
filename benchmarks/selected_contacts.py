"""Where the selected contacts lie relative to the palm: the learned prior against random contacts.

    python benchmarks/selected_contacts.py --gripper allegro --objects mug box cylinder --poses 100

For each object it samples the palm poses of the planner (seed 0), predicts and selects contacts
once with the CVAE (``contact_source="cvae"``) and once with the random-contact baseline
(``"random"``, the same surface gate), and prints per source: selected points per grasp, their
median height above the palm centre along the palm normal, their median lateral distance from the
palm axis, and the median over grasps of their mean distance from the grasp's own centroid
(spread). Plans no grasp and simulates nothing.
"""

from __future__ import annotations

import argparse
import statistics
from dataclasses import replace

import torch

from goag.plan.objects import load_object, resolve_object
from goag.plan.planner import GraspPlanner


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--gripper", default="allegro")
    parser.add_argument("--objects", nargs="+", default=["mug", "box", "cylinder"])
    parser.add_argument("--poses", type=int, default=100)
    args = parser.parse_args()
    base = GraspPlanner.from_pretrained(args.gripper, device="cpu")
    normal = torch.tensor(base.gripper.config.palm_normal, dtype=torch.float32)
    normal = normal / torch.linalg.vector_norm(normal)
    centre = torch.tensor(base.gripper.config.palm_center, dtype=torch.float32)
    print(
        f"{'object':10s} {'source':7s} {'points':>7s} {'height mm':>10s} {'lateral mm':>11s} {'spread mm':>10s}"
    )
    for name in args.objects:
        obj = load_object(resolve_object(name))
        enc = base.encode(base.prepare(obj), base.sample_poses(obj, args.poses, seed=0))
        for source in ("cvae", "random"):
            planner = base.with_config(replace(base.cfg, contact_source=source))
            generator = torch.Generator().manual_seed(0)
            sel = planner.select_contacts(planner.predict_contacts(enc, generator), generator)
            offset = sel.points[sel.valid] - centre
            height = offset @ normal
            lateral = torch.linalg.vector_norm(offset - height[:, None] * normal, dim=-1)
            spread = [
                float(torch.linalg.vector_norm(p - p.mean(0), dim=-1).mean())
                for p in (sel.points[b][sel.valid[b]] for b in range(len(sel.points)))
                if len(p)
            ]
            print(
                f"{name:10s} {source:7s} {sel.valid.sum(1).float().mean():7.1f} {1000 * height.median():10.1f} "
                f"{1000 * lateral.median():11.1f} {1000 * statistics.median(spread):10.1f}"
            )


if __name__ == "__main__":
    main()
