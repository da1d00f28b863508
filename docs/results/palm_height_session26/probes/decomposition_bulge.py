"""How far each object's MuJoCo collision geometry (its CoACD convex decomposition, the protocols'
settings) lies outside the mesh the planner plans on: samples of the parts' surfaces, read by the
planner's signed distance (positive outside).

    python decomposition_bulge.py ../shared/objects-real/*/*.stl objects/*.obj
"""

import sys

import numpy as np
import torch
import trimesh

from goag.eval.sim.decomposition import convex_decomposition
from goag.plan.objects import GraspObject

for path in sys.argv[1:]:
    mesh = trimesh.load(path, force="mesh")
    decomposition = convex_decomposition(mesh)
    obj = GraspObject.from_mesh(mesh, name="probe")
    samples = []
    for vertices, faces in decomposition.parts:
        part = trimesh.Trimesh(vertices, faces)
        samples.append(part.sample(4000 * max(1, int(part.area / mesh.area * 16)), seed=0))
    outside = obj.signed_distance(torch.as_tensor(np.concatenate(samples), dtype=torch.float32)).numpy()
    p50, p90, p99, top = 1000 * np.percentile(outside, [50, 90, 99, 100])
    print(
        f"{path.split('/')[-1]} {decomposition.method} {len(decomposition)} parts, outside the mesh: "
        f"p50 {p50:.1f} p90 {p90:.1f} p99 {p99:.1f} max {top:.1f} mm, share > 3 mm {(outside > 0.003).mean():.3f}"
    )
