"""New candidate features for the ranking oracle (Shadow real80 k1 run)."""
import csv, sys
from pathlib import Path
import numpy as np, torch
from scipy.spatial import Delaunay
from goag.eval.benchmark import resolve_objects, object_labels
from goag.plan.objects import load_object
from goag.plan.planner import GraspPlanner, PlannerConfig
from goag.plan.grasps import Grasps
from goag.plan.ranking import touching_points
from goag.hand.topology import finger_chains, guess_thumb
run = Path(sys.argv[1]); hand = sys.argv[2] if len(sys.argv) > 2 else "shadow"
objects = sys.argv[3] if len(sys.argv) > 3 else "/work/shared/objects-real"
torch.set_num_threads(1)
pl = GraspPlanner.from_pretrained(hand, PlannerConfig(candidates=1))
G = pl.gripper; L = len(G.link_names)
chains = finger_chains(G); thumb = guess_thumb(G, chains)
finger_of = np.full(L, -1)
for fi, (name, chain) in enumerate(chains.items()):
    for lk in chain: finger_of[G.link_index(lk)] = fi
thumb_i = list(chains).index(thumb) if thumb else -9
print("fingers", list(chains), "thumb", thumb, file=sys.stderr)
entries = resolve_objects(Path(objects))
out = {}
for label, entry in zip(object_labels(entries), entries):
    f = run / "grasps" / hand / "goag" / f"{label}.npz"
    if not f.exists(): continue
    g = Grasps.load(f); obj = load_object(entry.path, name=label); prep = pl.prepare(obj)
    T = torch.as_tensor(g.T_object_palm, dtype=torch.float32); q = torch.as_tensor(g.q, dtype=torch.float32)
    touch = touching_points(G, prep.obj, T, q)
    com = prep.obj.points.mean(0) if isinstance(prep.obj.points, np.ndarray) else prep.obj.points.numpy().mean(0)
    opts = prep.obj.points if isinstance(prep.obj.points, np.ndarray) else prep.obj.points.numpy()
    radius = float(np.linalg.norm(opts - com, axis=1).max())
    allpts = touch.points.numpy()
    for i in range(len(q)):
        Ti = T[i].numpy()
        near = touch.near[i].numpy(); lk = touch.links[i].numpy()
        x = allpts[i][near] @ Ti[:3, :3].T + Ti[:3, 3]
        d = {}
        if len(x):
            _, grad = prep.obj.signed_distance_and_gradient(torch.as_tensor(x, dtype=torch.float32))
            n = torch.nn.functional.normalize(grad.float(), dim=-1).numpy()
        links = np.unique(lk[near])
        per = {l: n[lk[near] == l].mean(0) for l in links}
        per = {l: v / max(np.linalg.norm(v), 1e-9) for l, v in per.items()}
        fingers = {finger_of[l] for l in links}
        d["n_fingers"] = len(fingers - {-1}); d["palm_touch"] = int(-1 in fingers)
        d["thumb_touch"] = int(thumb_i in fingers)
        best_t, best_f = -1.0, -1.0
        for a in links:
            for b in links:
                if a >= b: continue
                dot = -float(per[a] @ per[b])
                if finger_of[a] != finger_of[b]: best_f = max(best_f, dot)
                if (finger_of[a] == thumb_i) != (finger_of[b] == thumb_i): best_t = max(best_t, dot)
        d["finger_opp"] = best_f; d["thumb_opp"] = best_t
        d["imbalance"] = float(np.linalg.norm(np.mean(list(per.values()), 0))) if per else 1.0
        c = x.mean(0) if len(x) else Ti[:3, 3]
        d["com_offset"] = float(np.linalg.norm(c - com)) / radius
        d["palm_dist"] = float(np.linalg.norm(Ti[:3, 3] - com)) / radius
        # enclosure: share of object points inside the hand's hull (all collision points)
        hp = allpts[i] @ Ti[:3, :3].T + Ti[:3, 3]
        try:
            inside = Delaunay(hp).find_simplex(opts[::4]) >= 0
            d["enclosure"] = float(inside.mean())
        except Exception:
            d["enclosure"] = 0.0
        d["n_points"] = int(near.sum())
        out[(label, str(i))] = d
    print(label, file=sys.stderr)
keys = list(next(iter(out.values())))
with open(run / "features3.csv", "w") as fh:
    w = csv.writer(fh); w.writerow(["object", "grasp"] + keys)
    for (o, i), d in out.items(): w.writerow([o, i] + [d[k] for k in keys])
