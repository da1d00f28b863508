"""Capture the inputs of hot functions during a k4 Allegro mug plan, then time them."""
import pickle, torch, time, sys
from goag.plan.objects import load_object, resolve_object
from goag.plan.planner import GraspPlanner, PlannerConfig
from goag.hand import gripper as gm
torch.set_num_threads(1)
hand = sys.argv[1] if len(sys.argv) > 1 else "allegro"
p = GraspPlanner.from_pretrained(hand, PlannerConfig())
obj = load_object(resolve_object("mug"))
prep = p.prepare(obj)
calls = {"witness": [], "hull": []}
orig_w, orig_h = gm.Gripper.pair_penetration_witness, gm.Gripper.hull_clearance
def w(self, *a, **k):
    calls["witness"].append((a, k)); return orig_w(self, *a, **k)
def h(self, *a, **k):
    calls["hull"].append((a, k)); return orig_h(self, *a, **k)
gm.Gripper.pair_penetration_witness = w; gm.Gripper.hull_clearance = h
g = p.plan(prep, num_grasps=100, seed=0)
print({k: round(v, 3) for k, v in g.timings.items()})
torch.save(calls, f"/work/exp/s26/calls_{hand}.pt")
print({k: len(v) for k, v in calls.items()})
print("witness n:", sorted(len(a[0]) for a, k in calls["witness"])[-10:], "coarse", sum(k.get("coarse", False) or (len(a) > 4 and a[4]) for a, k in calls["witness"]))
print("hull points:", [len(a[2]) for a, k in calls["hull"]][:10])
