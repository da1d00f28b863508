"""The ranking's crossed-finger test: the sample pair test against MuJoCo's depth on the hulls, on planned
grasps of a benchmark run (up to 400), medians of 5 interleaved runs.

    python rank_time.py HAND RUN
"""
import glob
import sys
import time

import numpy as np
import torch

from goag.hand.gripper import Gripper
from goag.plan.grasps import Grasps

hand, run = sys.argv[1], sys.argv[2]
g = Gripper.from_name(hand)
q = np.concatenate([Grasps.load(p).q for p in sorted(glob.glob(f"{run}/grasps/{hand}/goag/*.npz"))])[:400]
qt = torch.as_tensor(q, dtype=torch.float32)
g.simulated_collisions
g.pair_penetration(qt[:2], g.collision_pairs)
a, b = [], []
for _ in range(5):
    t = time.perf_counter()
    g.pair_penetration(qt, g.collision_pairs).amax(1)
    a.append(time.perf_counter() - t)
    t = time.perf_counter()
    g.simulated_collisions.deepest(q)
    b.append(time.perf_counter() - t)
print(f"{hand}, {len(q)} grasps: sample pair test {np.median(a):.3f} s, MuJoCo {np.median(b):.3f} s")
