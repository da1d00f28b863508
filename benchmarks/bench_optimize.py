"""Seconds taken by the batched joint optimiser (`goag.plan.optimize.optimize_grasps`).

For each batch size B the benchmark draws B random joint configurations Q* of the gripper, centres
the demo object on each one's handprint (clear of the palm), and takes as targets the K object surface points nearest
that handprint, each labelled with the link of its nearest handprint point: contacts on the object
that the hand can nearly reach, as the planner would pass them. It then optimises from the open
hand with the default `OptimizeConfig` (150 Adam steps). It prints wall and CPU seconds per run and per grasp,
after one untimed warm-up run.

Run from the repository root::

    python benchmarks/bench_optimize.py                        # Allegro, B = 1, 10, 100, 1000
    python benchmarks/bench_optimize.py --sizes 100 --threads 2 --object objects/mug.obj
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import torch

from goag.hand.gripper import Gripper
from goag.plan.objects import GraspObject, load_object
from goag.plan.optimize import OptimizeConfig, optimize_grasps

ROOT = Path(__file__).resolve().parent.parent


def reachable_problem(gripper: Gripper, obj: GraspObject, batch: int, contacts: int, seed: int):
    """Palm poses T_object_palm (B, 4, 4), targets (B, K, 3) in the palm frame, their links (B, K) and
    the valid mask: for a random Q* per grasp, the object is centred on the handprint at Q* (then
    slid along the palm normal until it clears the palm) and the targets are the K object surface
    points nearest that handprint, each labelled with the link of its nearest handprint point (as
    the links mapper would)."""
    generator = torch.Generator().manual_seed(seed)
    q_star = gripper.sample_q(batch, generator)
    surface = torch.as_tensor(obj.points[:: max(1, len(obj.points) // 1024)])
    T_object_palm = torch.eye(4).repeat(batch, 1, 1)
    targets = torch.zeros(batch, contacts, 3)
    links = torch.zeros(batch, contacts, dtype=torch.long)
    with torch.no_grad():
        hand, _ = gripper.handprint_at(q_star)
        hand = hand.cpu()
        palm = gripper.surface.points[
            gripper.surface.link_index == gripper.link_index(gripper.palm_link)
        ].cpu()
        normal = torch.as_tensor(gripper.palm_normal, dtype=torch.float32)
        offsets = torch.linspace(0.0, 0.2, 81)
        for rows in torch.arange(batch).split(16):
            # Slide the object along the palm normal until it clears the palm, which Q cannot move.
            centres = hand[rows].mean(dim=1)[:, None] + offsets[None, :, None] * normal  # (b, offsets, 3)
            depth = -obj.signed_distance(palm[None, None] - centres[:, :, None]).amin(dim=2)
            clear = torch.where(depth <= 0, offsets, torch.full_like(offsets, math.inf)).argmin(dim=1)
            centre = centres[torch.arange(len(rows)), clear]
            T_object_palm[rows, :3, 3] = -centre
            on_object = surface[None] + centre[:, None]  # object points in the palm frame
            gap, nearest = torch.cdist(on_object, hand[rows]).min(dim=2)
            chosen = gap.topk(contacts, dim=1, largest=False).indices
            targets[rows] = on_object.gather(1, chosen[..., None].expand(-1, -1, 3))
            links[rows] = gripper.handprint.link_index.cpu()[nearest.gather(1, chosen)]
    valid = torch.ones(batch, contacts, dtype=torch.bool)
    return T_object_palm, targets, links, valid


def main() -> None:
    parser = argparse.ArgumentParser(description="Seconds taken by the batched joint optimiser.")
    parser.add_argument("--gripper", default="allegro")
    parser.add_argument("--object", type=Path, default=ROOT / "objects" / "sphere.obj")
    parser.add_argument("--sizes", type=int, nargs="+", default=[1, 10, 100, 1000])
    parser.add_argument("--contacts", type=int, default=32, help="targets K per grasp")
    parser.add_argument("--iterations", type=int, default=OptimizeConfig.iterations)
    parser.add_argument("--threads", type=int, default=1, help="torch CPU threads")
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    torch.set_num_threads(args.threads)
    gripper = Gripper.from_name(args.gripper, device=args.device)
    obj = load_object(args.object)
    cfg = OptimizeConfig(iterations=args.iterations)
    _ = gripper.collision_pairs  # computed once per gripper, on first use
    print(
        f"{gripper.name} ({gripper.num_joints} joints, {len(gripper.link_names)} links), object {obj.name}, "
        f"K = {args.contacts}, {cfg.iterations} iterations, {args.threads} thread(s), device {args.device}"
    )
    print(
        f"{'B':>6} {'wall [s]':>9} {'cpu [s]':>9} {'wall/grasp [ms]':>16} {'mean dist [mm]':>15} {'max pen [mm]':>13}"
    )
    warm = [t.to(gripper.device) for t in reachable_problem(gripper, obj, 4, args.contacts, args.seed)]
    optimize_grasps(gripper, obj, *warm, cfg=OptimizeConfig(iterations=5))
    for batch in args.sizes:
        T_object_palm, targets, links, valid = (
            t.to(gripper.device) for t in reachable_problem(gripper, obj, batch, args.contacts, args.seed)
        )
        if gripper.device.type == "cuda":
            torch.cuda.synchronize()
        wall, cpu = time.perf_counter(), time.process_time()
        result = optimize_grasps(gripper, obj, T_object_palm, targets, links, valid, cfg)
        if gripper.device.type == "cuda":
            torch.cuda.synchronize()
        wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
        print(
            f"{batch:>6} {wall:>9.3f} {cpu:>9.3f} {1e3 * wall / batch:>16.2f} "
            f"{1e3 * result.contact_distance.nanmean().item():>15.2f} {1e3 * result.max_penetration.mean().item():>13.2f}"
        )


if __name__ == "__main__":
    main()
