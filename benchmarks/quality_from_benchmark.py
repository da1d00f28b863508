"""Grasp quality (issue 4's numbers) from the grasps a `goag benchmark` run saved.

    python benchmarks/quality_from_benchmark.py runs/benchmark

Per gripper: the median over grasps of the maximum penetration depth, the median distance from the
contacts to their assigned links, grasps with a joint outside its limits, force-closure passes and
the mean number of tries. Reads ``<out>/grasps/<gripper>/**/*.npz``; plans nothing.

The contact distance is split in two by projecting every contact on the object (its nearest
surface sample): how far the predicted contacts lie from the object's surface (signed: > 0 inside
the object, where the contact field puts them, see `goag.hand.fields`), and the distance from that
surface point to the assigned link, i.e. whether the link touches the object where it was told to.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch

from goag.hand.gripper import Gripper
from goag.plan.grasps import Grasps
from goag.plan.objects import GraspObject, load_object, resolve_object


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path, help="the benchmark's --out folder")
    root = parser.parse_args().out / "grasps"
    if not root.is_dir():
        raise SystemExit(f"error: {root} does not exist; pass the --out folder of a `goag benchmark` run")
    for folder in sorted(p for p in root.iterdir() if p.is_dir()):
        gripper = Gripper.from_name(folder.name)
        lower, upper = gripper.lower.cpu().numpy(), gripper.upper.cpu().numpy()
        grasps = [Grasps.load(f) for f in sorted(folder.rglob("*.npz"))]
        if not grasps:
            continue
        pen = np.concatenate([g.max_penetration for g in grasps])
        dist = np.concatenate([g.contact_distance for g in grasps])
        outside = sum(int(((g.q < lower - 1e-6) | (g.q > upper + 1e-6)).any(1).sum()) for g in grasps)
        passed = sum(int(g.force_closure.sum()) for g in grasps)
        tries = np.concatenate([g.force_closure_tries for g in grasps])
        objects: dict[str, GraspObject] = {}
        for name in {g.object_name for g in grasps}:
            objects[name] = load_object(resolve_object(name))
        split = [projected_distances(gripper, g, objects[g.object_name]) for g in grasps]
        depth = np.concatenate([d for d, _ in split])
        reach = np.concatenate([r for _, r in split])
        print(
            f"{folder.name}: {len(pen)} grasps, median max penetration {1000 * np.median(pen):.2f} mm, "
            f"median contact distance {1000 * np.nanmedian(dist):.1f} mm, joints outside limits {outside}, "
            f"force closure passed {passed}/{len(pen)}, mean tries {tries.mean():.1f}; "
            f"contacts inside the object by a median {1000 * np.median(depth):.1f} mm, "
            f"their surface points {1000 * np.median(reach):.1f} mm from the assigned link"
        )


def projected_distances(gripper: Gripper, grasps: Grasps, obj: GraspObject) -> tuple[np.ndarray, np.ndarray]:
    """Per valid contact: its signed depth inside the object [m] (> 0 inside) and the distance [m]
    from its nearest object surface sample to the nearest handprint point of its assigned link."""
    T = grasps.T_object_palm.astype(np.float64)
    contacts = grasps.contacts @ T[:, :3, :3].transpose(0, 2, 1) + T[:, None, :3, 3]  # object frame
    b, k = np.nonzero(grasps.contact_valid)
    p = contacts[b, k]
    nearest = np.asarray(obj.surface_tree.query(p)[1])
    surface, normals = obj.points[nearest], obj.normals[nearest]
    depth = np.einsum("ij,ij->i", surface - p, normals)
    with torch.no_grad():
        hand, _ = gripper.handprint_at(torch.as_tensor(grasps.q, dtype=torch.float32))
    hand_obj = hand.double().numpy() @ T[:, :3, :3].transpose(0, 2, 1) + T[:, None, :3, 3]
    link_of = gripper.handprint.link_index.cpu().numpy()
    labels = grasps.contact_links[b, k]
    reach = np.full(len(p), np.nan)
    for link in np.unique(labels):
        on_link = link_of == link
        rows = np.flatnonzero(labels == link)
        if not on_link.any():
            continue
        pts = hand_obj[b[rows]][:, on_link]  # (R, n, 3)
        reach[rows] = np.sqrt(((pts - surface[rows, None]) ** 2).sum(-1).min(1))
    return depth, reach[np.isfinite(reach)]


if __name__ == "__main__":
    main()
