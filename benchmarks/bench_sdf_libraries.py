"""A/B of the mesh SDF grid build: goag.plan.sdf against point-cloud-utils and trimesh, in one process.

    pip install point-cloud-utils   # not a goag dependency
    OMP_NUM_THREADS=1 python benchmarks/bench_sdf_libraries.py

Per demo object: build time of our 64^3 grid and of point-cloud-utils' signed distance at the same
nodes, and how often their signs agree; trimesh on 5000 nodes of one grid; and the signs on a
sphere with five faces removed (the scanned-mesh case of tests/test_objects.py). Results and the
decision: docs/results/sdf_libraries.md.
"""

import time
import warnings

import numpy as np
import point_cloud_utils as pcu
import torch
import trimesh

from goag.plan.objects import demo_objects, load_object
from goag.plan.sdf import SdfGridConfig, _build_sdf_grid


def main() -> None:
    torch.set_num_threads(1)
    cfg = SdfGridConfig()
    rows = []
    tot = {"goag": 0.0, "pcu": 0.0}
    for name, path in demo_objects().items():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            obj = load_object(path, cache_dir=None, sdf=SdfGridConfig(resolution=4))
        mesh = obj.mesh
        t = time.perf_counter()
        grid = _build_sdf_grid(mesh, cfg)
        t_goag = time.perf_counter() - t
        nodes = grid.node_positions()
        v = np.ascontiguousarray(mesh.vertices, dtype=np.float64)
        f = np.ascontiguousarray(mesh.faces, dtype=np.int64)
        t = time.perf_counter()
        d, _, _ = pcu.signed_distance_to_mesh(nodes, v, f)
        t_pcu = time.perf_counter() - t
        ours = grid.values.reshape(-1)
        sign_agree = np.mean(np.sign(d) == np.sign(ours))
        err = np.abs(np.abs(d) - np.abs(ours)).max()
        tot["goag"] += t_goag
        tot["pcu"] += t_pcu
        rows.append((name, t_goag, t_pcu, sign_agree, err, mesh.is_watertight))
        print(
            f"{name:12s} goag {t_goag:6.2f}s pcu {t_pcu:6.2f}s sign-agree {sign_agree:.5f} max|d| diff {err * 1000:.2f} mm watertight {mesh.is_watertight}",
            flush=True,
        )
    print("total", tot, "ratio pcu/goag", tot["pcu"] / tot["goag"])
    # trimesh on a subset (it is slow): 5000 nodes of the mug grid
    name, path = "mug", demo_objects()["mug"]
    obj = load_object(path, cache_dir=None, sdf=SdfGridConfig(resolution=4))
    grid = _build_sdf_grid(obj.mesh, cfg)
    nodes = grid.node_positions()
    sel = np.random.default_rng(0).choice(len(nodes), 5000, replace=False)
    t = time.perf_counter()
    dt = -trimesh.proximity.signed_distance(obj.mesh, nodes[sel])
    t_tm = time.perf_counter() - t
    t = time.perf_counter()
    _build_sdf_grid(obj.mesh, cfg)
    t_g = time.perf_counter() - t
    print(
        f"trimesh 5000 of {len(nodes)} nodes: {t_tm:.2f}s (extrapolated full grid {t_tm * len(nodes) / 5000:.1f}s) vs goag full grid {t_g:.2f}s; sign agree {np.mean(np.sign(dt) == np.sign(grid.values.reshape(-1)[sel])):.4f}"
    )

    # Scanned mesh with holes (tests/test_objects.py): signs at probes.
    mesh = trimesh.creation.icosphere(subdivisions=3, radius=0.05)
    keep = np.ones(len(mesh.faces), dtype=bool)
    keep[[3, 40, 41, 300, 777]] = False
    holed = trimesh.Trimesh(mesh.vertices, mesh.faces[keep], process=False)
    probes = np.array([[0.0, 0.0, 0.0], [0.02, 0.01, 0.0], [0.08, 0.0, 0.0], [0.0, -0.07, 0.02]])
    want = np.linalg.norm(probes, axis=1) - 0.05
    g = _build_sdf_grid(holed, cfg)
    ours = g(torch.as_tensor(probes)).numpy()
    dp, _, _ = pcu.signed_distance_to_mesh(
        probes, np.ascontiguousarray(holed.vertices), np.ascontiguousarray(holed.faces)
    )
    dtm = -trimesh.proximity.signed_distance(holed, probes)
    print(
        "holed probes want",
        np.round(want, 4),
        "goag",
        np.round(ours, 4),
        "pcu",
        np.round(dp, 4),
        "trimesh",
        np.round(dtm, 4),
    )
    # Whole-grid sign agreement with the analytic sphere on the holed mesh
    nodes = g.node_positions()
    exact = np.linalg.norm(nodes, axis=1) - 0.05
    far = np.abs(exact) > 0.002
    dpg, _, _ = pcu.signed_distance_to_mesh(
        nodes, np.ascontiguousarray(holed.vertices), np.ascontiguousarray(holed.faces)
    )
    print(
        "holed grid: wrong-sign share (|d|>2mm): goag",
        np.mean(np.sign(g.values.reshape(-1)[far]) != np.sign(exact[far])),
        "pcu",
        np.mean(np.sign(dpg[far]) != np.sign(exact[far])),
    )


if __name__ == "__main__":
    main()
