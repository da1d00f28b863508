"""Ranking oracle: score every planned candidate of a k=1 run offline and ask which score picks
the grasps that hold, in groups of K consecutive grasps per object.

    python oracle.py RUN [--hand shadow] [--objects /work/shared/objects-real] [--k 4]
"""
import argparse, csv, sys
from pathlib import Path
import numpy as np, torch
from scipy.optimize import nnls
from goag.eval.benchmark import resolve_objects, object_labels
from goag.plan.objects import load_object
from goag.plan.planner import GraspPlanner, PlannerConfig
from goag.plan.grasps import Grasps
from goag.plan.ranking import touching_points, opposition
from goag.plan.force_closure import FrictionConfig
from goag.models.links_mapper import ContactSelection
from goag.plan.planner import ObjectEncoding
from dataclasses import replace

ap = argparse.ArgumentParser()
ap.add_argument("run"); ap.add_argument("--hand", default="shadow")
ap.add_argument("--objects", default="/work/shared/objects-real"); ap.add_argument("--variant", default="goag")
ap.add_argument("--k", type=int, default=4)
a = ap.parse_args()
torch.set_num_threads(1)
planner = GraspPlanner.from_pretrained(a.hand, PlannerConfig(candidates=1))
L = len(planner.gripper.link_names)
frictions = {"fc06": FrictionConfig(mu=0.6), "fc06t": FrictionConfig(mu=0.6, torsional_friction=0.005),
             "fc3t": FrictionConfig(mu=3.0, torsional_friction=0.005)}
variants = {k: planner.with_config(replace(planner.cfg, friction=f)) for k, f in frictions.items()}
def realised_fc(pl, prep, T, touch):
    sel = ContactSelection(touch.points, torch.full_like(touch.links, -1), touch.near, touch.near.float(), touch.links)
    enc = ObjectEncoding(torch.empty(len(touch.points), 0), T)
    r = pl.check_force_closure(prep, enc, sel, touch.links)
    return r.passed, r.margin
entries = resolve_objects(Path(a.objects))
feats = {}
for label, entry in zip(object_labels(entries), entries):
    f = Path(a.run) / "grasps" / a.hand / a.variant / f"{label}.npz"
    if not f.exists():
        continue
    g = Grasps.load(f)
    obj = load_object(entry.path, name=label)
    prep = planner.prepare(obj)
    T = torch.as_tensor(g.T_object_palm, dtype=torch.float32); q = torch.as_tensor(g.q, dtype=torch.float32)
    pen = torch.as_tensor(g.max_penetration, dtype=torch.float32)
    score = planner.rank(prep, T, q, pen)
    touch = touching_points(planner.gripper, prep.obj, T, q)
    opp = opposition(prep.obj, T, touch, L)
    extra = {k: realised_fc(v, prep, T, touch) for k, v in variants.items()}
    # per-link mean normals, for the balance measure
    batch, point = touch.near.nonzero(as_tuple=True)
    x = touch.points[batch, point]
    xo = (x[:, None, :] @ T[batch, :3, :3].transpose(1, 2))[:, 0] + T[batch, :3, 3]
    _, grad = prep.obj.signed_distance_and_gradient(xo)
    n = torch.nn.functional.normalize(grad.float(), dim=-1)
    per = torch.zeros(len(q) * L, 3).index_add_(0, batch * L + touch.links[batch, point], n).reshape(len(q), L, 3)
    cnt = torch.zeros(len(q) * L).index_add_(0, batch * L + touch.links[batch, point], torch.ones(len(batch))).reshape(len(q), L)
    for i in range(len(q)):
        present = per[i].norm(dim=-1) > 0
        N = torch.nn.functional.normalize(per[i][present], dim=-1).numpy().T  # 3 x m
        m = N.shape[1]
        if m == 0:
            bal = 1.0
        else:
            c = 10.0
            A = np.vstack([N, c * np.ones((1, m))]); b = np.r_[0, 0, 0, c]
            w, _ = nnls(A, b)
            w = w / max(w.sum(), 1e-12)
            bal = float(np.linalg.norm(N @ w))
        feats[(label, str(i))] = dict(score=float(score[i]), opp=float(opp[i]), balance=bal,
            links=int(present.sum()), fc=float(score[i]) >= 4, pen=float(pen[i]),
            valid=(float(score[i]) % 4) >= 2, **{k: bool(v[0][i]) for k, v in extra.items()}, **{k + '_m': float(v[1][i]) for k, v in extra.items()})
    print(label, len(q), file=sys.stderr)
rows = list(csv.DictReader(open(Path(a.run) / "grasps.csv")))
protocols = sorted({r["protocol"] for r in rows})
ok = {(r["protocol"], r["object"], r["grasp"]): r["strict_success"] == "1" for r in rows if r["variant"] == a.variant}
out = Path(a.run) / f"oracle_features2_{a.variant}.csv"
with open(out, "w") as fh:
    w = csv.writer(fh); keys = ["score", "opp", "balance", "links", "fc", "valid", "pen"] + list(frictions) + [k + "_m" for k in frictions]
    w.writerow(["object", "grasp"] + keys + protocols)
    for (o, i), d in feats.items():
        w.writerow([o, i] + [d[k] for k in keys] + [int(ok[(p, o, i)]) for p in protocols])
print("features:", out)
