import torch, time, sys
from goag.plan.planner import GraspPlanner, PlannerConfig
torch.set_num_threads(1)
hand = sys.argv[1]
p = GraspPlanner.from_pretrained(hand, PlannerConfig()); G = p.gripper
calls = torch.load(f"/work/exp/s26/calls_{hand}.pt")["witness"]
def old(samples, planes, local_rows):
    pass
def side_old(local, pl):
    signed = local @ pl[..., :3].transpose(1, 2) - pl[:, None, :, 3]
    binding = signed.max(dim=2); deepest = (-binding.values).max(dim=1)
    index = torch.arange(len(local)); return deepest.values, deepest.indices, binding.indices[index, deepest.indices]
def side_new(local, pl):
    signed = local @ pl[..., :3].transpose(1, 2) - pl[:, None, :, 3]
    deepest = (-signed.amax(dim=2)).max(dim=1)
    index = torch.arange(len(local)); return deepest.values, deepest.indices, signed[index, deepest.indices].argmax(dim=1)
inputs = []
for (a, k) in calls:
    pose_a, pose_b, la, lb = a[:4]; coarse = a[4] if len(a) > 4 else k.get("coarse", False)
    samples, planes = G._coarse_collision_geometry if coarse else G._collision_geometry
    n = min(len(la), 4000)
    R = pose_b[:n, :3, :3].transpose(1, 2) @ pose_a[:n, :3, :3]
    t = ((pose_a[:n, :3, 3] - pose_b[:n, :3, 3])[:, None] @ pose_b[:n, :3, :3]).squeeze(1)
    inputs.append((samples[la[:n]] @ R.transpose(1, 2) + t[:, None], planes[lb[:n]]))
    if len(inputs) >= 60: break
same = all(all(torch.equal(x, y) for x, y in zip(side_old(*i), side_new(*i))) for i in inputs)
print("identical:", same)
for rep in range(4):
    for name, f in (("old", side_old), ("new", side_new)):
        t = time.perf_counter()
        for i in inputs: f(*i)
        print(name, round(time.perf_counter() - t, 3), end="  ")
    print()
