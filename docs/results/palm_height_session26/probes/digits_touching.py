"""Per returned grasp of a Shadow run: the digits with a link within 5 mm of the object at the returned
joints, and strict success under goag-mj-close; then counts by (thumb touching, digits) and outcome.

    python digits_touching.py RUN OBJECTS_DIR sphere,mug
"""

import collections
import csv
import glob
import sys

import numpy as np
import torch
import trimesh

from goag.hand.gripper import Gripper
from goag.plan.closing import link_distances
from goag.plan.grasps import Grasps
from goag.plan.objects import GraspObject

run, objdir, names = sys.argv[1], sys.argv[2], sys.argv[3].split(",")
gripper = Gripper.from_name("shadow")
rows = [r for r in csv.DictReader(open(f"{run}/grasps.csv")) if r["protocol"] == "goag-mj-close"]
for name in names:
    path = (glob.glob(f"{objdir}/{name}.obj") + glob.glob(f"{objdir}/*{name}/*{name}.stl"))[0]
    obj = GraspObject.from_mesh(trimesh.load(path, force="mesh"), name=name)
    for variant in ["goag", "random"]:
        grasps = Grasps.load(f"{run}/grasps/shadow/{variant}/{name}.npz")
        distance = link_distances(
            gripper, obj, torch.as_tensor(grasps.T_object_palm), torch.as_tensor(grasps.q)
        ).numpy()
        held = {
            int(r["grasp"]): r["strict_success"] == "1"
            for r in rows
            if r["object"] == name and r["variant"] == variant
        }
        counts = collections.Counter()
        for i in range(len(distance)):
            digits = {gripper.link_names[j][:2] for j in np.nonzero(distance[i] < 0.005)[0]}
            counts["th" in digits, len(digits), held[i]] += 1
        print(name, variant, "(thumb touching, digits, held): grasps", dict(sorted(counts.items())))
