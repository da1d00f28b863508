"""Speed of the physics success test (`goag.eval.sim.GraspSimulator`): grasps per second on one core.

For each shipped hand and three simple objects (sphere, box, cylinder) the benchmark makes a few
grasps: the hand closes on the object held static (80 % of the way from open to the upper limits
under the protocol's servos), plus a small squeeze, then jittered copies of that grasp (a mix of
holds and failures). Each grasp is simulated twice: the full protocol (2 s settle + 6 × 1 s of
forces, ``early_stop=False``: the cost of a grasp that holds) and with early stop at the first
failing sample (what ``goag benchmark`` runs). Speeds are CPU seconds of this process (MuJoCo steps
on one thread), after building the scene; the decomposition of each object is cached on disk.

``--variant`` adds protocol variants (``goag-mj-v1`` changed by the flags of its fields, as `goag`
reads settings; ``--variant=--help`` lists them) and prints how often their verdicts agree with the
last protocol listed.

Run from the repository root::

    python benchmarks/bench_sim.py                         # 4 grasps per hand and object
    python benchmarks/bench_sim.py --repeats 8 --hands allegro
    python benchmarks/bench_sim.py --variant='--name dt4ms --timestep 0.004 --contact-solref 0.008 1.0'
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import mujoco
import numpy as np
import trimesh
from _shared import parse_protocol_variant

from goag.eval.sim import GOAG_MJ_V1, GraspSimulator, HandSpec, hand_spec
from goag.eval.sim.mjcf import OBJECT_JOINT
from goag.hand.gripper import Gripper
from goag.hand.mujoco_hand import PALM_PREFIX

OBJECTS: dict[str, Callable[[], trimesh.Trimesh]] = {
    "sphere r4cm": lambda: trimesh.creation.icosphere(subdivisions=3, radius=0.04),
    "box 5x6x8cm": lambda: trimesh.creation.box(extents=(0.05, 0.06, 0.08)),
    "cylinder r3.5 h10cm": lambda: trimesh.creation.cylinder(radius=0.035, height=0.10, sections=32),
}
PLACEMENT_DEPTH = 0.055
"""Distance of the object centre from the palm centre along the palm normal [m]."""
PLACEMENT_LIFT = 0.03
"""Shift of the object centre from the palm centre towards the fingers [m] (along the palm
frame's axis closest to the fingers' direction, estimated from the open hand's handprint)."""


def _placement(gripper: Gripper) -> np.ndarray:
    """Object centre in the palm frame: in front of the palm centre, towards the fingers."""
    normal = np.asarray(gripper.config.palm_normal, dtype=np.float64)
    normal /= np.linalg.norm(normal)
    centre = np.asarray(gripper.config.palm_center, dtype=np.float64)
    points, _ = gripper.handprint_at(gripper.open_q[None].to(gripper.device))
    spread = points[0].detach().cpu().numpy().mean(0) - centre
    along = spread - spread.dot(normal) * normal
    lift = along / np.linalg.norm(along) if np.linalg.norm(along) > 1e-6 else np.zeros(3)
    return centre + PLACEMENT_DEPTH * normal + PLACEMENT_LIFT * lift


def closed_grasp(
    sim: GraspSimulator, spec: HandSpec, gripper: Gripper, T: np.ndarray, squeeze: float
) -> np.ndarray:
    """Joint values (D,) where the hand, closing on the object held static, stops; plus ``squeeze`` [rad]."""
    joints = list(spec.joint_names)
    lo, hi, open_q = (
        x.cpu().numpy().astype(np.float64) for x in (gripper.lower, gripper.upper, gripper.open_q)
    )
    close = open_q + 0.8 * (hi - open_q)
    m = mujoco.MjModel.from_xml_string(sim.xml.replace(f'<freejoint name="{OBJECT_JOINT}"/>', ""))
    d = mujoco.MjData(m)
    d.mocap_pos[0] = T[:3, 3]
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, T[:3, :3].reshape(-1))
    d.mocap_quat[0] = quat
    address = {}
    for name, value in spec.full_values(open_q).items():
        j = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, PALM_PREFIX + name)
        address[name] = int(m.jnt_qposadr[j])
        d.qpos[address[name]] = value
    for k, name in enumerate(joints):
        a = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, PALM_PREFIX + name)
        if a >= 0:
            d.ctrl[a] = close[k]
    mujoco.mj_step(m, d, 1000)
    q = np.array([d.qpos[address[j]] for j in joints])
    return np.clip(q + squeeze * np.sign(close - q), lo, hi)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=4, help="grasps per hand and object")
    parser.add_argument("--hands", nargs="+", default=["allegro", "barrett", "shadow"])
    parser.add_argument("--squeeze", type=float, default=0.03, help="extra closing past contact [rad]")
    parser.add_argument(
        "--variant",
        action="append",
        default=[],
        help="goag-mj-v1 changed by the flags of its fields ('--timestep 0.004 --name dt4ms')",
    )
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    protocols = [GOAG_MJ_V1, *(parse_protocol_variant(v) for v in args.variant)]
    rng = np.random.default_rng(args.seed)
    cpu_full = {p.name: 0.0 for p in protocols}
    cpu_early = {p.name: 0.0 for p in protocols}
    verdicts: dict[str, list[tuple[bool, bool]]] = {p.name: [] for p in protocols}
    total = 0
    print(
        f"{'hand':8s} {'object':20s} {'protocol':12s} {'full/s':>7s} {'early/s':>8s} {'holds':>6s} {'strict':>6s}  pen0"
    )
    for hand in args.hands:
        gripper = Gripper.from_name(hand)
        spec = hand_spec(gripper)
        lo, hi = (x.cpu().numpy() for x in (gripper.lower, gripper.upper))
        T = np.eye(4)
        T[:3, 3] = -_placement(gripper)
        for object_name, make in OBJECTS.items():
            mesh = make()
            sims = {p.name: GraspSimulator(spec, mesh, p) for p in protocols}
            q = closed_grasp(sims[GOAG_MJ_V1.name], spec, gripper, T, args.squeeze)
            grasps = [(T, q)]
            for _ in range(args.repeats - 1):
                Tj = T.copy()
                Tj[:3, 3] += rng.normal(0.0, 0.004, 3)
                grasps.append((Tj, np.clip(q + rng.normal(0.0, 0.02, len(q)), lo, hi)))
            total += len(grasps)
            for p in protocols:
                sim = sims[p.name]
                start = time.process_time()
                full = [sim.simulate(Tg, qg, early_stop=False) for Tg, qg in grasps]
                t_full = time.process_time() - start
                start = time.process_time()
                early = [sim.simulate(Tg, qg, early_stop=True) for Tg, qg in grasps]
                t_early = time.process_time() - start
                cpu_full[p.name] += t_full
                cpu_early[p.name] += t_early
                assert [r.success for r in full] == [r.success for r in early]
                verdicts[p.name] += [(r.success, r.strict_success) for r in full]
                pen = np.median([r.initial_penetration for r in full]) * 1000
                print(
                    f"{hand:8s} {object_name:20s} {p.name[:12]:12s} {len(grasps) / t_full:7.1f} "
                    f"{len(grasps) / t_early:8.1f} {sum(r.success for r in full):3d}/{len(full):<2d} "
                    f"{sum(r.strict_success for r in full):3d}/{len(full):<2d}  {pen:.1f} mm",
                    flush=True,
                )
    reference = verdicts[protocols[-1].name]
    print()
    for p in protocols:
        agree = np.mean([a == b for a, b in zip(verdicts[p.name], reference, strict=True)])
        print(
            f"{p.name}: {total / cpu_full[p.name]:.1f} grasps per CPU-second (full protocol), "
            f"{total / cpu_early[p.name]:.1f} with early stop, over {total} grasps"
            + (f"; verdicts equal to {protocols[-1].name} on {agree:.0%}" if len(protocols) > 1 else "")
        )


if __name__ == "__main__":
    main()
