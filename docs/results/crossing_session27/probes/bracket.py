"""Bracket the penetration depth of two links of a returned grasp without MuJoCo: dense surface
samples of one hull inside the other (a lower bound) and the least overlap along the face normals
and along the cross products of the edges of both hulls (separating-axis test; the least over all
of them is the depth of two convex polytopes).

    python bracket.py HAND GRASPS.npz INDEX LINK_A LINK_B
"""
import sys

import numpy as np
import torch

from goag.hand.gripper import Gripper
from goag.plan.grasps import Grasps

hand, path, index, name_a, name_b = sys.argv[1], sys.argv[2], int(sys.argv[3]), sys.argv[4], sys.argv[5]
g = Gripper.from_name(hand)
q = torch.as_tensor(Grasps.load(path).q[[index]], dtype=torch.float32)
poses = g.link_poses(q)[0].double().numpy()


def world(name):
    hull = g.link_meshes[name].convex_hull.copy()
    hull.apply_transform(poses[g.link_index(name)])
    return hull


A, B = world(name_a), world(name_b)


def sample_depth(src, dst, n=50000):
    points = np.concatenate([src.sample(n), src.vertices])
    signed = points @ dst.face_normals.T - np.einsum("fi,fi->f", dst.face_normals, dst.triangles[:, 0])
    return (-(signed.max(1))).max()


def overlap(axes):
    pa, pb = A.vertices @ axes.T, B.vertices @ axes.T
    return np.minimum(pa.max(0) - pb.min(0), pb.max(0) - pa.min(0)).min()


print("dense samples: %.3f mm (A in B), %.3f mm (B in A)" % (sample_depth(A, B) * 1e3, sample_depth(B, A) * 1e3))
print("face normals: %.3f mm" % (overlap(np.concatenate([A.face_normals, B.face_normals])) * 1e3))
ea = A.vertices[A.edges_unique[:, 1]] - A.vertices[A.edges_unique[:, 0]]
eb = B.vertices[B.edges_unique[:, 1]] - B.vertices[B.edges_unique[:, 0]]
best = np.inf
for chunk in np.array_split(ea, 20):
    c = np.cross(chunk[:, None], eb[None]).reshape(-1, 3)
    norm = np.linalg.norm(c, axis=1)
    best = min(best, overlap(c[norm > 1e-12] / norm[norm > 1e-12, None]))
print("edge cross products: %.3f mm" % (best * 1e3))
