"""Which Shadow digits touch at the returned grasp, against strict success under goag-mj-close."""
import csv, sys
from collections import defaultdict
from pathlib import Path
import torch
from goag.hand.gripper import Gripper
from goag.paths import grippers_root
from goag.plan.closing import link_distances
from goag.plan.grasps import Grasps
from goag.plan.objects import load_object

run = Path(sys.argv[1]); hand = sys.argv[2]; objdir = Path(sys.argv[3])
g = Gripper.load(grippers_root() / hand)
digits = {"th": "thumb", "ff": "first", "mf": "middle", "rf": "ring", "lf": "little"} if hand == "shadow" else None
rows = list(csv.DictReader(open(run / "grasps.csv")))
ok = {(r["variant"], r["grasp_type"], r["object"], int(r["grasp"])): r["strict_success"] == "1"
      for r in rows if r["protocol"] == "goag-mj-close"}
stats = defaultdict(lambda: [0, 0])
names = g.link_names if hasattr(g, "link_names") else None
for variant in ("goag", "random"):
    for tdir in sorted((run / "grasps" / hand / variant).iterdir()):
        for f in sorted(tdir.glob("*.npz")):
            obj = load_object(next(p for p in objdir.rglob("*") if p.is_file() and p.stem.endswith(f.stem) and p.suffix in (".stl", ".obj", ".ply")), name=f.stem)
            gr = Grasps.load(f)
            d = link_distances(g, obj, torch.as_tensor(gr.T_object_palm, dtype=torch.float32),
                               torch.as_tensor(gr.q, dtype=torch.float32))
            touch = d < 0.005
            for i in range(len(gr)):
                links = [gr.link_names[j] for j in torch.nonzero(touch[i]).flatten().tolist()]
                prefixes = {n[:2] for n in links}
                thumb = "th" in prefixes
                ndig = len(prefixes & {"th", "ff", "mf", "rf", "lf"})
                s = ok[(variant, tdir.name, f.stem, i)]
                for key in (f"{variant} thumb={thumb}", f"{variant} digits={ndig}", f"{variant} all"):
                    stats[key][0] += s; stats[key][1] += 1
for k in sorted(stats):
    s, n = stats[k]
    print(f"{k:28s} {n:5d} grasps  {100*s/n:5.1f} % strict")
