"""Share of returned grasps whose candidate changed between two runs (same poses and seeds)."""
import sys, numpy as np
from pathlib import Path
from goag.plan.grasps import Grasps
a, b = Path(sys.argv[1]), Path(sys.argv[2])
for hand_dir in sorted((a / "grasps").iterdir()):
    for vdir in sorted(hand_dir.iterdir()):
        same = total = 0
        for f in sorted(vdir.glob("*.npz")):
            ga, gb = Grasps.load(f), Grasps.load(b / "grasps" / hand_dir.name / vdir.name / f.name)
            d = np.abs(ga.T_object_palm - gb.T_object_palm).reshape(len(ga), -1).max(1)
            same += int((d < 1e-6).sum()); total += len(ga)
        print(f"{hand_dir.name} {vdir.name}: {total - same} of {total} returned grasps changed ({100*(total-same)/total:.1f} %)")
