"""Physics speed and protocol agreement on planned grasps (those a `goag benchmark` run saved).

`bench_sim.py` times hand-made grasps; this one replays the planner's own grasps, the mix a
benchmark really simulates. Per hand and protocol it prints:

- grasps per CPU-second of the **full** schedule (``early_stop=False``) on grasps that held under
  ``goag-mj-v1`` in the saved run (the expensive case: all 8 s are simulated) and on grasps that
  failed, and how many verdicts (plain and strict) equal ``goag-mj-v1``'s;
- grasps per CPU-second of the benchmark's own mode (``early_stop=True``) over the first
  ``--mix`` grasps of every object, in the order planned.

MuJoCo steps on one thread, so CPU seconds of this process are seconds on one core. Run from the
repository root after a benchmark, e.g.::

    goag benchmark --grasps 100 --variants goag --out runs/benchmark
    python benchmarks/bench_sim_planned.py runs/benchmark --holds 3 --fails 2 --mix 40
    python benchmarks/bench_sim_planned.py runs/benchmark --protocol goag-mj-v1-rest \\
        --variant='--name no-self --no-hand-self-collision'
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import trimesh
from _shared import grasp_rows, mesh_file, named_protocols, parse_protocol_variant, rows_of_protocol

from goag.eval.benchmark import PROTOCOLS
from goag.eval.sim import GOAG_MJ_V1, GraspSimulator, hand_spec
from goag.hand.gripper import Gripper
from goag.plan.grasps import Grasps


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path, help="the --out folder of a `goag benchmark` run")
    parser.add_argument("--objects-dir", type=Path, default=Path("objects"), help="where the meshes are")
    parser.add_argument("--variant-name", default="goag", help="planner variant whose grasps are replayed")
    parser.add_argument("--holds", type=int, default=3, help="held grasps replayed per object")
    parser.add_argument("--fails", type=int, default=2, help="failed grasps replayed per object")
    parser.add_argument("--mix", type=int, default=40, help="grasps per object for the early-stop speed")
    parser.add_argument(
        "--protocol", action="append", default=[], help=f"named protocol ({', '.join(PROTOCOLS)})"
    )
    parser.add_argument(
        "--variant",
        action="append",
        default=[],
        help="goag-mj-v1 changed by the flags of its fields ('--timestep 0.004 --name dt4ms')",
    )
    args = parser.parse_args()
    protocols = [GOAG_MJ_V1, *named_protocols([p for p in args.protocol if p != GOAG_MJ_V1.name])]
    protocols += [parse_protocol_variant(v) for v in args.variant]
    # Held and failed are the saved run's goag-mj-v1 verdicts (a run may hold other protocols' too).
    saved = rows_of_protocol(grasp_rows(args.out), GOAG_MJ_V1.name, args.out)
    rows = [r for r in saved if r["variant"] == args.variant_name]
    for hand in sorted({r["gripper"] for r in rows}):
        spec = hand_spec(Gripper.from_name(hand))
        cpu = {p.name: {"hold": 0.0, "fail": 0.0, "mix": 0.0} for p in protocols}
        count = {"hold": 0, "fail": 0, "mix": 0}
        agree = {p.name: 0 for p in protocols}
        for obj in sorted({r["object"] for r in rows if r["gripper"] == hand}):
            mine = [r for r in rows if r["gripper"] == hand and r["object"] == obj]
            grasps = Grasps.load(args.out / "grasps" / hand / args.variant_name / f"{obj}.npz")
            mesh = trimesh.load(mesh_file(args.objects_dir, obj), force="mesh")
            sims = [GraspSimulator(spec, mesh, p) for p in protocols]
            chosen = {
                "hold": [int(r["grasp"]) for r in mine if r["success"] == "1"][: args.holds],
                "fail": [int(r["grasp"]) for r in mine if r["success"] == "0"][: args.fails],
            }
            for kind, ids in chosen.items():
                for i in ids:
                    results = []
                    for sim in sims:
                        start = time.process_time()
                        results.append(sim.simulate(grasps.T_object_palm[i], grasps.q[i], early_stop=False))
                        cpu[sim.protocol.name][kind] += time.process_time() - start
                    count[kind] += 1
                    ref = results[0]
                    for sim, r in zip(sims, results, strict=True):
                        same = (r.success, r.strict_success) == (ref.success, ref.strict_success)
                        agree[sim.protocol.name] += same
            n = min(args.mix, len(grasps.q))
            count["mix"] += n
            for sim in sims:
                start = time.process_time()
                for i in range(n):
                    sim.simulate(grasps.T_object_palm[i], grasps.q[i], early_stop=True)
                cpu[sim.protocol.name]["mix"] += time.process_time() - start
        replayed = count["hold"] + count["fail"]
        print(
            f"{hand}: {count['hold']} held and {count['fail']} failed grasps (full schedule), {count['mix']} in the mix"
        )
        for p in protocols:
            c = cpu[p.name]
            print(
                f"  {p.name:24s} full: holds {count['hold'] / c['hold']:5.1f}/s, fails {count['fail'] / c['fail']:5.1f}/s;"
                f" early stop, mix: {count['mix'] / c['mix']:5.1f}/s; verdicts = {GOAG_MJ_V1.name} on"
                f" {agree[p.name]}/{replayed}",
                flush=True,
            )


if __name__ == "__main__":
    main()
