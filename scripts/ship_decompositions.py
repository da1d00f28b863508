"""Write the demo objects' convex decompositions (``objects/decompositions/``), which goag reads
before running CoACD, so that the first physics test of a demo object is fast on every machine.

Convex objects need none (they are their own single part). Run from the repository root after
changing a demo object or the protocol's CoACD settings::

    python scripts/ship_decompositions.py
"""

from __future__ import annotations

import time

from goag.eval.sim import GOAG_MJ_V1, convex_decomposition
from goag.eval.sim.decomposition import SHIPPED_DIR, ship_decompositions
from goag.paths import OBJECTS_ROOT
from goag.plan.objects import load_object, load_object_set


def main() -> None:
    p = GOAG_MJ_V1
    meshes = {}
    for path in load_object_set(OBJECTS_ROOT / "demo.txt"):
        mesh = load_object(path).mesh
        assert mesh is not None
        if not (mesh.is_watertight and mesh.is_convex):
            meshes[path.stem] = mesh
    SHIPPED_DIR.mkdir(parents=True, exist_ok=True)
    for stale in SHIPPED_DIR.glob("*.npz"):
        stale.unlink()
    for name, mesh in meshes.items():
        start = time.perf_counter()
        (path,) = ship_decompositions(
            {name: mesh}, threshold=p.coacd_threshold, max_parts=p.coacd_max_parts
        ).values()
        dec = convex_decomposition(mesh, threshold=p.coacd_threshold, max_parts=p.coacd_max_parts)
        print(
            f"{name}: {len(dec)} parts, {time.perf_counter() - start:.1f} s, "
            f"{path.stat().st_size / 1024:.0f} KiB -> {path.relative_to(OBJECTS_ROOT.parent)}"
        )


if __name__ == "__main__":
    main()
