"""Planner pair depth with test points on the link meshes (shipped) or on their convex hulls, against
MuJoCo's depth on the hulls, for the returned grasps of a run (all objects)."""
import sys, glob, numpy as np, torch
import goag.hand.gripper as G
from goag.hand.gripper import Gripper
from goag.plan.grasps import Grasps
from goag.eval.sim.mjcf import hand_spec, self_penetration
hand, run = sys.argv[1], sys.argv[2]
orig = G._self_collision_points
mode = sys.argv[3]
if mode == "hull":
    G._self_collision_points = lambda mesh, rng, n=G.SELF_COLLISION_POINTS, e=G.SELF_COLLISION_EDGE_POINTS: orig(G._convex_solid(mesh), rng, n, e)
g = Gripper.from_name(hand)
spec = hand_spec(g)
pairs = g.collision_pairs
coup = {str(k): (str(x[0]), float(x[1]), float(x[2])) for k, x in g.couplings.items()}
def full(names, row):
    v = dict(zip(names, map(float, row)))
    for f, (lead, m, o) in coup.items():
        v[f] = o + m * v[lead]
    return v
P, M = [], []
for path in sorted(glob.glob(f"{run}/grasps/{hand}/*/*.npz")):
    gr = Grasps.load(path)
    q = torch.as_tensor(gr.q, dtype=torch.float32)
    fine = g.pair_penetration(q, pairs).amax(1).numpy()
    mj = self_penetration(spec, [full(gr.joint_names, r) for r in gr.q])
    P += list(fine); M += [max(d.values()) if d else 0.0 for d in mj]
P, M = np.array(P) * 1000, np.array(M) * 1000
print(mode, "grasps", len(P))
for t in (1.0, 1.5, 2.0):
    print(f"  mujoco > {t} mm: {int((M > t).sum())}; of them planner > {t}: {int(((M > t) & (P > t)).sum())}, planner > 1.0: {int(((M > t) & (P > 1.0)).sum())}; planner > {t} where mujoco <= {t}: {int(((M <= t) & (P > t)).sum())}")
big = M > 1.0
print("  mujoco>1mm: planner - mujoco median %.2f, min %.2f" % (np.median(P[big] - M[big]) if big.any() else 0, (P[big] - M[big]).min() if big.any() else 0))
