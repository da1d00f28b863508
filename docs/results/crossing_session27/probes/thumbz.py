"""Shadow returned grasps: per digit, where its touching points lie along the palm's z (fingers' direction)
relative to the object's centre, for held and failed grasps under goag-mj-close.

    python thumbz.py RUN OBJECTS_DIR names N
"""
import collections, csv, glob, gzip, sys
import numpy as np, torch, trimesh
from goag.hand.gripper import Gripper
from goag.plan.grasps import Grasps
from goag.plan.objects import GraspObject
from goag.plan.ranking import touching_points

run, objdir, names, n = sys.argv[1], sys.argv[2], sys.argv[3].split(","), int(sys.argv[4])
g = Gripper.from_name("shadow")
rows = list(csv.DictReader(gzip.open(f"{run}/grasps.csv.gz", "rt") if glob.glob(f"{run}/grasps.csv.gz") else open(f"{run}/grasps.csv")))
held = {(r["object"], int(r["grasp"])): r["strict_success"] == "1" for r in rows if r["protocol"] == "goag-mj-close" and r["variant"] == "goag"}
digit = lambda name: name[:2] if name[:2] in ("ff", "mf", "rf", "lf", "th") else "palm"
stats = collections.defaultdict(list)
for name in names:
    path = (glob.glob(f"{objdir}/{name}.obj") + glob.glob(f"{objdir}/*{name}/*{name}.stl"))[0]
    mesh = trimesh.load(path, force="mesh")
    obj = GraspObject.from_mesh(mesh, name=name)
    gr = Grasps.load(f"{run}/grasps/shadow/goag/{name}.npz")
    T = torch.as_tensor(gr.T_object_palm[:n], dtype=torch.float32)
    q = torch.as_tensor(gr.q[:n], dtype=torch.float32)
    tp = touching_points(g, obj, T, q, touch=0.005)
    centre = torch.as_tensor(mesh.centroid, dtype=torch.float32)
    c_palm = ((centre - T[:, :3, 3])[:, None] @ T[:, :3, :3]).squeeze(1)  # object centre, palm frame
    for b in range(len(q)):
        ok = held[(name, b)]
        near = tp.near[b]
        per = collections.defaultdict(list)
        for p, l in zip(tp.points[b][near], tp.links[b][near]):
            per[digit(g.link_names[int(l)])].append(p - c_palm[b])
        th = np.array(per["th"]) if per["th"] else None
        fingers = np.concatenate([np.array(per[d]) for d in ("ff", "mf", "rf", "lf") if per[d]]) if any(per[d] for d in ("ff", "mf", "rf", "lf")) else None
        stats[ok, "thumb z"].append(th[:, 2].mean() * 1000 if th is not None else np.nan)
        stats[ok, "fingers z"].append(fingers[:, 2].mean() * 1000 if fingers is not None else np.nan)
        stats[ok, "thumb below centre"].append(float(th[:, 2].mean() < 0) if th is not None else 0.0)
        stats[ok, "palm-y of centre"].append(float(c_palm[b, 1]) * 1000)
        stats[ok, "centre z"].append(float(c_palm[b, 2]) * 1000)
for k in sorted(stats):
    v = np.array(stats[k])
    print("held" if k[0] else "failed", k[1], "n %d, median %.1f, mean %.2f" % (len(v), np.nanmedian(v), np.nanmean(v)))
