"""Opposition of the digits' contact normals at the returned Shadow grasp against strict success."""
import csv, sys
from collections import defaultdict
from pathlib import Path
import torch
from goag.hand.gripper import Gripper
from goag.paths import grippers_root
from goag.plan.grasps import Grasps
from goag.plan.objects import load_object
from goag.plan.ranking import touching_points

run = Path(sys.argv[1]); hand = "shadow"; objdir = Path(sys.argv[2])
g = Gripper.load(grippers_root() / hand)
digit_of = torch.tensor([["th", "ff", "mf", "rf", "lf"].index(n[:2]) if n[:2] in ("th", "ff", "mf", "rf", "lf") else 5 for n in g.link_names])
rows = list(csv.DictReader(open(run / "grasps.csv")))
ok = {(r["variant"], r["grasp_type"], r["object"], int(r["grasp"])): r["strict_success"] == "1"
      for r in rows if r["protocol"] == "goag-mj-close"}
stats = defaultdict(lambda: [0, 0])
for variant in ("goag", "random"):
    for tdir in sorted((run / "grasps" / hand / variant).iterdir()):
        for f in sorted(tdir.glob("*.npz")):
            path = next(p for p in objdir.rglob("*") if p.is_file() and p.stem.endswith(f.stem) and p.suffix in (".stl", ".obj", ".ply"))
            obj = load_object(path, name=f.stem)
            gr = Grasps.load(f)
            T = torch.as_tensor(gr.T_object_palm, dtype=torch.float32); q = torch.as_tensor(gr.q, dtype=torch.float32)
            tp = touching_points(g, obj, T, q, touch=0.005)
            pts = tp.points @ T[:, :3, :3].transpose(1, 2) + T[:, None, :3, 3]
            _, grad = obj.signed_distance_and_gradient(pts)
            n = torch.nn.functional.normalize(grad, dim=-1)
            for i in range(len(gr)):
                d = digit_of[tp.links[i]]
                m = tp.near[i]
                normals = {}
                for k in range(6):  # 5 = palm and bases
                    sel = m & (d == k)
                    if sel.any():
                        normals[k] = torch.nn.functional.normalize(n[i][sel].mean(0), dim=0)
                keys = list(normals)
                opp = max([-(normals[a] @ normals[b]).item() for a in keys for b in keys if a < b], default=-1.0)
                thopp = max([-(normals[0] @ normals[b]).item() for b in keys if b != 0], default=-1.0) if 0 in normals else -1.0
                s = ok[(variant, tdir.name, f.stem, i)]
                ob = "opp<0" if opp < 0 else "opp 0-0.5" if opp < 0.5 else "opp 0.5-0.8" if opp < 0.8 else "opp>=0.8"
                tb = "thumb-opp none" if thopp <= -1 else "thumb-opp<0.5" if thopp < 0.5 else "thumb-opp>=0.5"
                for key in (f"{variant} {ob}", f"{variant} {tb}"):
                    stats[key][0] += s; stats[key][1] += 1
for k in sorted(stats):
    s, c = stats[k]
    print(f"{k:28s} {c:5d} grasps  {100*s/c:5.1f} % strict")
