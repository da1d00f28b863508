"""Digit shares of the links mapper's labels on GOAG and random contacts, Shadow, a few objects."""
import collections, sys, glob
import numpy as np, torch, trimesh
from goag.plan.objects import load_object, resolve_object, GraspObject
from goag.plan.planner import GraspPlanner, PlannerConfig
from goag.plan.closing import link_distances
names = sys.argv[1].split(",")
n = int(sys.argv[2]) if len(sys.argv) > 2 else 20
gate = float(sys.argv[3]) if len(sys.argv) > 3 else 0.05
sources = sys.argv[4].split(",") if len(sys.argv) > 4 else ["cvae", "random"]
out = {}
for source in sources:
    planner = GraspPlanner.from_pretrained("shadow", PlannerConfig(contact_source=source, candidates=1, surface_gate=gate))
    L = planner.gripper.link_names
    digit = lambda i: L[i][:2] if L[i][:2] in ("ff","mf","rf","lf","th") else "palm"
    for name in names:
        try:
            obj = load_object(resolve_object(name))
        except Exception:
            path = glob.glob(f"/work/shared/objects-real/*{name}*/*.obj") + glob.glob(f"/work/shared/objects-real/*{name}*")
            obj = load_object(resolve_object(path[0]))
        prep = planner.prepare(obj)
        g = planner.plan(prep, num_grasps=n, seed=0)
        c = collections.Counter()
        for b in range(len(g.q)):
            for l, v in zip(g.contact_links[b], g.contact_valid[b]):
                if v: c[digit(int(l))] += 1
        tot = sum(c.values())
        d = link_distances(planner.gripper, prep.obj, torch.as_tensor(g.T_object_palm), torch.as_tensor(g.q)).numpy()
        touch = collections.Counter()
        for b in range(len(d)):
            for dg in {digit(j) for j in np.nonzero(d[b] < 0.005)[0]}: touch[dg] += 1
        print(f"{name:12s} {source:6s} labels %:", {k: round(100*v/tot) for k, v in sorted(c.items())},
              "| touching % of grasps:", {k: round(100*v/len(d)) for k, v in sorted(touch.items())}, flush=True)
