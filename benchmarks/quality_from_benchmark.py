"""Grasp quality (issue 4's numbers) from the grasps a `goag benchmark` run saved.

    python benchmarks/quality_from_benchmark.py runs/benchmark

Per gripper: the median over grasps of the maximum penetration depth, the median distance from the
contacts to their assigned links, grasps with a joint outside its limits, force-closure passes and
the mean number of tries. Reads ``<out>/grasps/<gripper>/**/*.npz``; plans nothing.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from goag.grasps import Grasps
from goag.gripper import Gripper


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
        print(
            f"{folder.name}: {len(pen)} grasps, median max penetration {1000 * np.median(pen):.2f} mm, "
            f"median contact distance {1000 * np.nanmedian(dist):.1f} mm, joints outside limits {outside}, "
            f"force closure passed {passed}/{len(pen)}, mean tries {tries.mean():.1f}"
        )


if __name__ == "__main__":
    main()
