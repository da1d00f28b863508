"""Draw returned grasps of a benchmark run: the posed hand's surface samples and the object's vertices in
the palm frame, in three axis views (xz, yz, xy), one row per grasp.

    python render_grasps.py RUN HAND OBJECTS_DIR OBJECT VARIANT 0,1,2 out.png

RUN is a `goag benchmark --out` folder with its grasps/; OBJECTS_DIR holds OBJECT.obj or */*OBJECT.stl.
"""

import glob
import sys

import matplotlib
import numpy as np
import torch
import trimesh

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from goag.hand.gripper import Gripper  # noqa: E402
from goag.plan.grasps import Grasps  # noqa: E402

run, hand, objdir, name, variant, indices, out = sys.argv[1:8]
gripper = Gripper.from_name(hand)
grasps = Grasps.load(f"{run}/grasps/{hand}/{variant}/{name}.npz")
path = (glob.glob(f"{objdir}/{name}.obj") + glob.glob(f"{objdir}/*{name}/*{name}.stl"))[0]
mesh = trimesh.load(path, force="mesh")
rows = [int(i) for i in indices.split(",")]
fig = plt.figure(figsize=(12, 4 * len(rows)))
for row, i in enumerate(rows):
    T_palm_object = np.linalg.inv(grasps.T_object_palm[i])
    vertices = mesh.vertices @ T_palm_object[:3, :3].T + T_palm_object[:3, 3]
    hand_points = gripper.surface_at(torch.as_tensor(grasps.q[i : i + 1]))[0][0].numpy()
    for col, (a, b) in enumerate([(0, 2), (1, 2), (0, 1)]):
        ax = fig.add_subplot(len(rows), 3, row * 3 + col + 1)
        ax.scatter(vertices[:, a], vertices[:, b], s=1, c="gray", alpha=0.3)
        ax.scatter(hand_points[:, a], hand_points[:, b], s=1)
        ax.set_aspect("equal")
        ax.set_title(f"{name} {variant} {i}, palm frame {'xyz'[a]}{'xyz'[b]} [m]")
plt.tight_layout()
plt.savefig(out, dpi=70)
