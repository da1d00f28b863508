"""Success rates of a benchmark's saved grasps under another physics protocol (no replanning).

    python benchmarks/resimulate.py runs/benchmark --protocol goag-mj-v1-noself --workers 2

Reads ``<out>/grasps/<gripper>/<variant>/<object>.npz`` and the meshes (``--objects-dir``), runs
the physics test (early stop, as ``goag benchmark`` does) under each protocol given, and prints
strict and plain success per gripper and variant, with the share of grasps whose object was
thrown more than 2 cm while settling. Protocols are those of ``goag.eval.benchmark.PROTOCOLS``.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import trimesh
from _shared import benchmark_output, mesh_file, named_protocols

from goag.eval.benchmark import PROTOCOLS
from goag.eval.sim import GOAG_MJ_V1, simulate_many
from goag.plan.grasps import Grasps


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path, help="the --out folder of a `goag benchmark` run")
    parser.add_argument("--protocol", nargs="+", default=[GOAG_MJ_V1.name], help=f"of {', '.join(PROTOCOLS)}")
    parser.add_argument("--objects-dir", type=Path, default=Path("objects"), help="where the meshes are")
    parser.add_argument("--workers", type=int, default=None, help="physics processes (default: all cores)")
    args = parser.parse_args()
    root = benchmark_output(args.out, "grasps")
    protocols = named_protocols(args.protocol)
    print(
        f"{'protocol':20s} {'gripper':8s} {'variant':8s} {'grasps':>6s} {'strict %':>8s} {'plain %':>8s} {'thrown %':>8s}"
    )
    for protocol in protocols:
        name = protocol.name
        for hand in sorted(p for p in root.iterdir() if p.is_dir()):
            for variant in sorted(p for p in hand.iterdir() if p.is_dir()):
                files = sorted(variant.glob("*.npz"))
                poses, qs, meshes = [], [], []
                for f in files:
                    g = Grasps.load(f)
                    mesh = trimesh.load(mesh_file(args.objects_dir, f.stem), force="mesh")
                    poses += list(g.T_object_palm)
                    qs += list(g.q)
                    meshes += [mesh] * len(g.q)
                start = time.perf_counter()
                results = simulate_many(
                    hand.name,
                    meshes,
                    list(zip(poses, qs, strict=True)),
                    protocol,
                    workers=args.workers,
                    progress=False,
                )
                wall = time.perf_counter() - start
                strict = np.mean([r.strict_success for r in results])
                plain = np.mean([r.success for r in results])
                thrown = np.mean([r.settle_displacement > protocol.max_displacement for r in results])
                print(
                    f"{name:20s} {hand.name:8s} {variant.name:8s} {len(results):6d} {100 * strict:8.1f} "
                    f"{100 * plain:8.1f} {100 * thrown:8.1f}   ({wall:.0f} s)",
                    flush=True,
                )


if __name__ == "__main__":
    main()
