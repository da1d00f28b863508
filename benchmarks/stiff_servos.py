"""Replay saved grasps under release-like servos (no closing, stiff, undamped) beside the protocols.

    python benchmarks/stiff_servos.py runs/benchmark --gripper allegro --objects 6 --grasps 10

Prints, per protocol, the share of runs that stayed stable and the strict success rate. The
authors' Isaac Gym test holds joints with stiffness 1e5 and no damping; this shows what MuJoCo does
with that in goag-mj-v1's scene (docs/results/protocols.md).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from goag.eval.sim import GOAG_MJ_CLOSE, GOAG_MJ_V1, GraspSimulator, hand_spec
from goag.hand.gripper import Gripper
from goag.plan.grasps import Grasps
from goag.plan.objects import load_object


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("run", type=Path, help="a goag benchmark output folder (its grasps/ are replayed)")
    parser.add_argument("--gripper", default="allegro")
    parser.add_argument("--variant", default="goag")
    parser.add_argument("--objects", type=int, default=6, help="first N objects (alphabetical)")
    parser.add_argument("--grasps", type=int, default=10, help="first N grasps of each")
    parser.add_argument("--stiffness", type=float, nargs="+", default=[1e3, 1e4, 1e5])
    args = parser.parse_args()
    spec = hand_spec(Gripper.from_name(args.gripper))
    protocols = [GOAG_MJ_V1, GOAG_MJ_CLOSE] + [
        GOAG_MJ_V1.replace(name=f"stiff-{kp:g}", kp_revolute=kp, damping_revolute=0.0)
        for kp in args.stiffness
    ]
    files = sorted((args.run / "grasps" / args.gripper / args.variant).glob("*.npz"))[: args.objects]
    if not files:
        raise SystemExit(f"error: no saved grasps under {args.run / 'grasps' / args.gripper / args.variant}")
    rows: dict[str, list[tuple[bool, bool]]] = {p.name: [] for p in protocols}
    for path in files:
        grasps = Grasps.load(path)
        mesh = load_object(Path("objects") / f"{path.stem}.obj").mesh
        for protocol in protocols:
            sim = GraspSimulator(spec, mesh, protocol)
            for i in range(min(args.grasps, len(grasps.q))):
                r = sim.simulate(grasps.T_object_palm[i], grasps.q[i])
                rows[protocol.name].append((r.stable, r.strict_success))
    print(f"{args.gripper}, {len(files)} objects ({', '.join(p.stem for p in files)}) x {args.grasps} grasps")
    for name, values in rows.items():
        a = np.array(values, dtype=float)
        print(
            f"  {name:16s} stable {100 * a[:, 0].mean():5.1f} %   strict success {100 * a[:, 1].mean():5.1f} %"
        )


if __name__ == "__main__":
    main()
