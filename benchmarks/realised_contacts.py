"""Where the optimised hands actually touch the object, and how that predicts the physics test.

    python benchmarks/realised_contacts.py runs/benchmark --touch-mm 2 5 10 --protocol goag-mj-v1

Reads a `goag benchmark` run (``<out>/grasps.csv`` and ``<out>/grasps/<gripper>/<variant>/*.npz``);
plans and simulates nothing. The success rates are those under ``--protocol`` (default
``goag-mj-v1``), one of the protocols the run simulated. For every grasp it poses the gripper's surface samples at the
optimised joint values, takes each link with a sample within ``--touch-mm`` of the object (signed
distance below it) as a realised contact, puts one contact per such link at the nearest object
surface sample to that link's touching samples (with its outward normal), and runs the planner's
own force-closure test on them (μ = 0.3, 8 edges, as `goag.plan.force_closure.FrictionConfig`).

Printed per gripper and variant and per threshold: the mean number of touching links, the share of
grasps whose realised contacts are in force closure, and the strict and plain success rates of the
grasps that are and that are not. The planner checks force closure on the barycentres of the
*predicted* contacts before it optimises; this says whether the hand it returns realises them.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch
from _shared import benchmark_output, grasp_rows, rows_of_protocol

from goag.eval.sim import GOAG_MJ_V1
from goag.hand.gripper import Gripper
from goag.plan.force_closure import FrictionConfig, force_closure_batch
from goag.plan.grasps import Grasps
from goag.plan.objects import GraspObject, load_object, resolve_object


def touch_distances(gripper: Gripper, grasps: Grasps, obj: GraspObject) -> tuple[np.ndarray, np.ndarray]:
    """The gripper's surface samples posed at each grasp, in the object frame (B, N, 3), and their
    signed distances to the object (B, N) [m]."""
    with torch.no_grad():
        palm, _ = gripper.surface_at(torch.as_tensor(grasps.q, dtype=torch.float32, device=gripper.device))
        T = torch.as_tensor(grasps.T_object_palm, dtype=torch.float32, device=gripper.device)
        x = palm @ T[:, :3, :3].transpose(1, 2) + T[:, None, :3, 3]
        return x.cpu().numpy(), obj.signed_distance(x).cpu().numpy()


def realised_contacts(
    gripper: Gripper,
    obj: GraspObject,
    x: np.ndarray,
    phi: np.ndarray,
    touch: float,
) -> tuple[list[tuple[np.ndarray, np.ndarray]], np.ndarray]:
    """Per grasp: (points (K, 3), normals (K, 3)) of one contact per link with a surface sample
    closer to the object than ``touch`` [m] (object frame), and the number of such links (B,);
    ``x``, ``phi`` as :func:`touch_distances` gives them."""
    links = gripper.surface.link_index.cpu().numpy()
    sets, counts = [], np.zeros(len(x), dtype=int)
    for b in range(len(x)):
        touching = phi[b] < touch
        points, normals = [], []
        for link in np.unique(links[touching]):
            centre = x[b][touching & (links == link)].mean(0)
            nearest = int(obj.surface_tree.query(centre)[1])
            points.append(obj.points[nearest])
            normals.append(obj.normals[nearest])
        counts[b] = len(points)
        sets.append((np.asarray(points).reshape(-1, 3), np.asarray(normals).reshape(-1, 3)))
    return sets, counts


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path, help="the --out folder of a `goag benchmark` run")
    parser.add_argument("--touch-mm", type=float, nargs="+", default=[2.0, 5.0, 10.0])
    parser.add_argument("--protocol", default=GOAG_MJ_V1.name, help="whose success rates are split")
    args = parser.parse_args()
    root = benchmark_output(args.out, "grasps")
    outcome: dict[tuple[str, str, str, int], tuple[int, int]] = {}
    for row in rows_of_protocol(grasp_rows(args.out), args.protocol, args.out):
        key = (row["gripper"], row["variant"], row["object"], int(row["grasp"]))
        outcome[key] = (int(row["strict_success"]), int(row["success"]))
    print(f"success rates under protocol {args.protocol}")
    objects: dict[str, GraspObject] = {}
    print(
        f"{'gripper':8s} {'variant':10s} {'touch mm':>8s} {'grasps':>6s} {'links':>6s} {'FC %':>6s} "
        f"{'strict|FC':>9s} {'plain|FC':>9s} {'strict|¬FC':>10s} {'plain|¬FC':>10s}"
    )
    for hand in sorted(p for p in root.iterdir() if p.is_dir()):
        gripper = Gripper.from_name(hand.name)
        for variant in sorted(p for p in hand.iterdir() if p.is_dir()):
            # Each file is loaded and posed once; the thresholds only change which samples touch.
            posed = []
            for file in sorted(variant.glob("*.npz")):
                grasps = Grasps.load(file)
                if grasps.object_name not in objects:
                    objects[grasps.object_name] = load_object(resolve_object(grasps.object_name))
                obj = objects[grasps.object_name]
                results = [
                    outcome[(hand.name, variant.name, grasps.object_name, b)] for b in range(len(grasps))
                ]
                posed.append((obj, *touch_distances(gripper, grasps, obj), results))
            if not posed:
                continue
            strict = np.array([s for *_, results in posed for s, _ in results], dtype=float)
            plain = np.array([p for *_, results in posed for _, p in results], dtype=float)
            for touch_mm in args.touch_mm:
                passed, counts = [], []
                for obj, x, phi, _ in posed:
                    sets, n = realised_contacts(gripper, obj, x, phi, touch_mm / 1000)
                    tested = [b for b in range(len(sets)) if n[b] >= 2]
                    checks = force_closure_batch(
                        [sets[b] for b in tested], [obj.points.mean(0)] * len(tested), FrictionConfig()
                    )
                    fc = np.zeros(len(sets), dtype=bool)
                    fc[tested] = [r.passed for r in checks]
                    passed.append(fc)
                    counts.append(n)
                fc_all, n_all = np.concatenate(passed), np.concatenate(counts)

                def rate(values: np.ndarray, mask: np.ndarray) -> str:
                    return f"{100 * values[mask].mean():.1f}" if mask.any() else "-"

                print(
                    f"{hand.name:8s} {variant.name:10s} {touch_mm:8.1f} {len(fc_all):6d} {n_all.mean():6.2f} "
                    f"{100 * fc_all.mean():6.1f} {rate(strict, fc_all):>9s} {rate(plain, fc_all):>9s} "
                    f"{rate(strict, ~fc_all):>10s} {rate(plain, ~fc_all):>10s}",
                    flush=True,
                )


if __name__ == "__main__":
    main()
