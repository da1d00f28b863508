import sys, numpy as np, torch
from goag.hand.gripper import Gripper
from goag.plan.grasps import Grasps
from goag.eval.sim.mjcf import hand_spec, self_penetration
g = Gripper.from_name(sys.argv[1])
spec = hand_spec(g)
gr = Grasps.load(sys.argv[2])
idx = [int(i) for i in sys.argv[3].split(",")] if len(sys.argv) > 3 else range(len(gr.q))
q = torch.as_tensor(gr.q[list(idx)], dtype=torch.float32)
pairs = g.collision_pairs
planner = g.pair_penetration(q, pairs)
full = g.full_q(q) if hasattr(g, "full_q") else None
def full(row):
    v = dict(zip(gr.joint_names, map(float, row)))
    for f, (lead, m, o) in {str(k): (str(x[0]), float(x[1]), float(x[2])) for k, x in g.couplings.items()}.items():
        v[f] = o + m * v[lead]
    return v
mj = self_penetration(spec, [full(row) for row in gr.q[list(idx)]])
for k, i in enumerate(idx):
    top = planner[k].max().item()
    names = [(g.link_names[a], g.link_names[b]) for a, b in pairs]
    j = int(planner[k].argmax())
    mjmax = max(mj[k].values()) if mj[k] else 0.0
    mjpair = max(mj[k], key=mj[k].get) if mj[k] else None
    print(i, f"planner {top*1000:.2f} mm {names[j]} | mujoco {mjmax*1000:.2f} mm {mjpair}")
if len(sys.argv) > 4:
    a, b = g.link_names.index(sys.argv[4]), g.link_names.index(sys.argv[5])
    print("pair in collision_pairs:", (a, b) in pairs or (b, a) in pairs)
    print("planner fine depth", g.pair_penetration(q, [(a, b)])[:, 0] * 1000)
    print("coarse", g.pair_penetration_at(*(g.link_poses(q)[:, [a]].squeeze(1), g.link_poses(q)[:, [b]].squeeze(1)), torch.tensor([a]), torch.tensor([b]), coarse=True) * 1000)
