"""Type conformity of planned grasps, per grasp type, without physics: a fast screen.

    python benchmarks/type_conformity.py --gripper allegro --grasps 10 \
        --objects objects/demo.txt ../shared/objects-real --types c6 f23 f34

Plans ``--grasps`` grasps of each type on every object (seed 1000 + the object's index) and prints,
per type, the share that conforms (`goag.eval.conformity.grasp_conformity`: the links within 5 mm
of the object against the type's, Tversky S >= 0.5) and the types they reached. The benchmark
(`goag benchmark --grasp-types`) reports the same beside the physics; this takes minutes instead
of an hour, for screening a closing or placement setting (``--keep-off``, ``--palm-standoff``).
"""

from __future__ import annotations

import argparse
import time
from collections import Counter
from dataclasses import replace
from pathlib import Path

import numpy as np

from goag.eval.benchmark import resolve_objects
from goag.eval.conformity import grasp_conformity
from goag.plan.closing import ClosingConfig
from goag.plan.objects import load_object
from goag.plan.planner import GraspPlanner, PlannerConfig


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--gripper", default="allegro")
    parser.add_argument("--grasps", type=int, default=10, help="grasps per object and type")
    parser.add_argument("--objects", nargs="+", default=["objects/demo.txt"], help="sets, folders or files")
    parser.add_argument("--types", nargs="*", default=None, help="grasp types (default: all)")
    parser.add_argument("--variant", choices=("cvae", "random"), default="cvae", help="contact source")
    parser.add_argument("--keep-off", type=float, default=ClosingConfig.keep_off, help="[m]")
    parser.add_argument("--palm-standoff", type=float, default=PlannerConfig.palm_standoff, help="[m]")
    args = parser.parse_args()
    cfg = PlannerConfig(
        contact_source=args.variant,
        palm_standoff=args.palm_standoff,
        closing=replace(ClosingConfig(), keep_off=args.keep_off),
    )
    planner = GraspPlanner.from_pretrained(args.gripper, cfg=cfg)
    if planner.taxonomy is None:
        raise SystemExit(f"{args.gripper} has no taxonomy: nothing to conform to")
    paths = [entry.path for s in args.objects for entry in resolve_objects(Path(s))]
    prepared = [planner.prepare(load_object(p)) for p in paths]
    start = time.perf_counter()
    shares = []
    for grasp_type in args.types or planner.grasp_types:
        conform, reached = [], Counter()
        for i, p in enumerate(prepared):
            grasps = planner.plan(p, args.grasps, seed=1000 + i, grasp_type=grasp_type)
            c = grasp_conformity(planner.gripper, p.obj, grasps, planner.taxonomy)
            conform.append(c.conforms.mean())
            reached.update(str(r) for r in c.reached_type)
        shares.append(float(np.mean(conform)))
        top = ", ".join(f"{name} {count}" for name, count in reached.most_common(4))
        print(
            f"{args.gripper} {args.variant} {grasp_type}: conform {100 * shares[-1]:.1f} %  reached {top}",
            flush=True,
        )
    print(
        f"mean over types {100 * float(np.mean(shares)):.1f} % ({len(prepared)} objects, {args.grasps} grasps "
        f"each, {time.perf_counter() - start:.0f} s)"
    )


if __name__ == "__main__":
    main()
