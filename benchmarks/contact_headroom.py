"""How much the contact set can change a grasp's outcome at a fixed palm pose.

    python benchmarks/contact_headroom.py --gripper barrett --poses 20 --draws 4

For every demo object, ``--poses`` palm poses are sampled once; at each pose the planner runs
``--draws`` times with other seeds, once with the learned prior (``cvae``) and once with random
contacts (``random``), and every grasp is simulated under both physics protocols. Per protocol and
contact source it prints the strict success rate, and how the poses split: those where every draw
held, those where none did, and the mixed ones. Only on the mixed poses can a choice of contacts
make a difference, so their share bounds how far any contact prior can get ahead of random
contacts at these palm poses; "best of draws" is the rate if an oracle picked the best draw of
each pose.
"""

from __future__ import annotations

import argparse

import numpy as np
from _shared import planners_by_source

from goag.eval.sim import GOAG_MJ_CLOSE, GOAG_MJ_V1, simulate_many
from goag.plan.objects import demo_objects, load_object


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--gripper", default="barrett")
    parser.add_argument("--poses", type=int, default=20, help="palm poses per object")
    parser.add_argument("--draws", type=int, default=4, help="planner runs (seeds) per pose")
    parser.add_argument("--objects", nargs="*", default=None, help="demo object names (default: all)")
    args = parser.parse_args()
    base, sources = planners_by_source(args.gripper)
    demo = demo_objects()
    names = args.objects or list(demo)
    held: dict[tuple[str, str], list[np.ndarray]] = {}
    for name in names:
        obj = load_object(demo[name])
        poses = base.sample_poses(obj, args.poses, seed=0)
        prepared = base.prepare(obj)  # the sources differ in contact source only, so they share it
        for source, planner in sources.items():
            grasps = [planner.plan(prepared, palm_poses=poses, seed=1000 + d) for d in range(args.draws)]
            T = np.concatenate([g.T_object_palm for g in grasps])
            q = np.concatenate([g.q for g in grasps])
            for protocol in (GOAG_MJ_V1, GOAG_MJ_CLOSE):
                results = simulate_many(planner.gripper, obj.mesh, (T, q), protocol, progress=False)
                ok = np.array([r.strict_success for r in results], dtype=bool).reshape(args.draws, -1)
                held.setdefault((protocol.name, source), []).append(ok)
        print(f"{name}: done", flush=True)
    print(f"\n{args.gripper}, {len(names)} objects x {args.poses} poses x {args.draws} draws, strict success")
    print("protocol        source  rate %  poses: all held / none / mixed   best of draws %")
    for (protocol, source), parts in held.items():
        ok = np.concatenate(parts, axis=1)  # (draws, poses)
        per_pose = ok.mean(0)
        all_held, none = (per_pose == 1).mean(), (per_pose == 0).mean()
        print(
            f"{protocol:15s} {source:7s} {100 * ok.mean():6.1f}  "
            f"{100 * all_held:5.1f} / {100 * none:5.1f} / {100 * (1 - all_held - none):5.1f} %"
            f"   {100 * ok.any(0).mean():6.1f}"
        )


if __name__ == "__main__":
    main()
