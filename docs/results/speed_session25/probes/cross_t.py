import torch, time, sys
from goag.plan.planner import GraspPlanner, PlannerConfig
torch.set_num_threads(1)
hand = sys.argv[1]
G = GraspPlanner.from_pretrained(hand, PlannerConfig()).gripper
calls = [c for c in torch.load(f"/work/exp/s26/calls_{hand}.pt")["witness"] if (c[0][4] if len(c[0]) > 4 else c[1].get("coarse"))]
for po in (False, True, False, True):
    t = time.perf_counter(); same = True
    for a, k in calls:
        w = G.pair_penetration_witness(*a[:4], coarse=True, positive_only=po)
    print("positive_only", po, round(time.perf_counter() - t, 2))
bad = 0
for a, k in calls[:60]:
    x = G.pair_penetration_witness(*a[:4], coarse=True); y = G.pair_penetration_witness(*a[:4], coarse=True, positive_only=True)
    pos = x.depth > 0
    bad += int((not torch.equal(x.depth.clamp(min=0), y.depth.clamp(min=0))) or not torch.equal(x.point[pos], y.point[pos]) or not torch.equal(x.plane[pos], y.plane[pos]))
print("calls differing on positive depths:", bad)

tot = surv = pos = 0
for a, k in calls:
    pa, pb, la, lb = a[:4]
    b = G._screened_depth(pa, pb, la, lb, True); x = G.pair_penetration_witness(*a[:4], coarse=True).depth
    tot += len(b); surv += int((b > 0).sum()); pos += int((x > 0).sum())
print(f"survive {100*surv/tot:.1f}%  positive {100*pos/tot:.1f}%")
