"""Where the object goes in the Shadow's failed grasps under goag-mj-close: its displacement at the
first moment it has moved 2 cm, in the palm frame (x: towards the thumb, -y: out of the palm, z: towards
the fingertips), for the returned grasps of a benchmark run.

    python eject.py RUN OBJECTS_DIR mug,cracker_box 20
"""
import collections, csv, glob, gzip, sys
import numpy as np, trimesh
from goag.hand.gripper import Gripper
from goag.plan.grasps import Grasps
from goag.eval.sim import GOAG_MJ_CLOSE, GraspSimulator, hand_spec, object_spec

run, objdir, names, n = sys.argv[1], sys.argv[2], sys.argv[3].split(","), int(sys.argv[4])
variant = sys.argv[5] if len(sys.argv) > 5 else "goag"
gripper = Gripper.from_name("shadow")
spec = hand_spec(gripper)
total = collections.Counter()
for name in names:
    path = (glob.glob(f"{objdir}/{name}.obj") + glob.glob(f"{objdir}/*{name}/*{name}.stl"))[0]
    mesh = trimesh.load(path, force="mesh")
    sim = GraspSimulator(spec, object_spec(mesh, GOAG_MJ_CLOSE), GOAG_MJ_CLOSE)
    grasps = Grasps.load(f"{run}/grasps/shadow/{variant}/{name}.npz")
    c = collections.Counter()
    for i in range(min(n, len(grasps.q))):
        T = grasps.T_object_palm[i]
        r = sim.simulate(T, grasps.q[i], record=True)
        if r.strict_success if hasattr(r, "strict_success") else r.success:
            c["held"] += 1
            continue
        tr = r.trajectory
        d = tr.object_position - tr.object_position[0]
        k = int(np.argmax(np.linalg.norm(d, axis=1) > 0.02)) if (np.linalg.norm(d, axis=1) > 0.02).any() else len(d) - 1
        local = T[:3, :3].T @ d[k]
        axis = int(np.argmax(np.abs(local)))
        label = ["+x thumb" if local[0] > 0 else "-x little", "-y out of palm" if local[1] < 0 else "+y into palm", "+z fingertips" if local[2] > 0 else "-z wrist"][axis]
        c[label] += 1
        c["t<0.3s" if tr.time[k] < 0.3 else "t>=0.3s"] += 1
    total.update(c)
    print(name, dict(c), flush=True)
print("all", dict(total))
