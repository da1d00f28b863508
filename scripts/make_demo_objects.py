"""Build the shipped demo objects (``objects/*.obj``) and their set list (``objects/demo.txt``).

Every object is a closed (watertight) triangle mesh of a few hundred to a few thousand faces, sized to
fit in a hand (2-20 cm), in metres, z up, centred on its bounding box. The output is deterministic:
running the script again rewrites identical files. Composite shapes (mug, hammer) are boolean unions
and differences computed with manifold3d (trimesh's "manifold" engine).

Run from the repository root::

    python scripts/make_demo_objects.py            # writes objects/
    python scripts/make_demo_objects.py --out DIR  # elsewhere
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable
from pathlib import Path

import numpy as np
import trimesh

CIRCLE_SECTIONS = 48
"""Facets around every round shape (a 48-gon deviates from its circle by 0.2 % of the radius)."""


def _rotation(axis: tuple[float, float, float], angle: float) -> np.ndarray:
    return trimesh.transformations.rotation_matrix(angle, axis)


def _translation(x: float, y: float, z: float) -> np.ndarray:
    return trimesh.transformations.translation_matrix((x, y, z))


def sphere() -> trimesh.Trimesh:
    """A ball 7 cm across (a baseball-like size)."""
    return trimesh.creation.icosphere(subdivisions=3, radius=0.035)


def box() -> trimesh.Trimesh:
    """A 6 x 4 x 9 cm box (a juice carton)."""
    return trimesh.creation.box(extents=(0.06, 0.04, 0.09))


def cylinder() -> trimesh.Trimesh:
    """A can, 6.6 cm across and 10 cm tall."""
    return trimesh.creation.cylinder(radius=0.033, height=0.10, sections=CIRCLE_SECTIONS)


def torus() -> trimesh.Trimesh:
    """A ring lying flat, 10.4 cm across, 2.4 cm thick."""
    return trimesh.creation.torus(major_radius=0.04, minor_radius=0.012, major_sections=48, minor_sections=24)


def cone() -> trimesh.Trimesh:
    """A cone 7 cm across at the base and 8 cm tall."""
    return trimesh.creation.cone(radius=0.035, height=0.08, sections=CIRCLE_SECTIONS)


def capsule() -> trimesh.Trimesh:
    """A capsule 4 cm across and 12 cm long."""
    return trimesh.creation.capsule(height=0.08, radius=0.02, count=(CIRCLE_SECTIONS, 24))


def mug() -> trimesh.Trimesh:
    """A hollow mug 8 cm across and 9.5 cm tall, 4 mm walls, with a ring handle on +x."""
    height, radius, wall = 0.095, 0.04, 0.004
    body = trimesh.creation.cylinder(radius=radius, height=height, sections=64)
    handle = trimesh.creation.torus(
        major_radius=0.026,
        minor_radius=0.006,
        major_sections=40,
        minor_sections=16,
        transform=_translation(radius + 0.002, 0.0, 0.0) @ _rotation((1, 0, 0), math.pi / 2),
    )
    cavity = trimesh.creation.cylinder(
        radius=radius - wall, height=height, sections=64, transform=_translation(0.0, 0.0, wall)
    )
    return trimesh.boolean.difference(
        [trimesh.boolean.union([body, handle], engine="manifold"), cavity], engine="manifold"
    )


def bottle() -> trimesh.Trimesh:
    """A water bottle 6.6 cm across and 19 cm tall: body, shoulder, neck and cap."""
    profile = [
        (0.0, 0.0),
        (0.030, 0.0),
        (0.033, 0.004),
        (0.033, 0.115),
        (0.029, 0.135),
        (0.020, 0.150),
        (0.013, 0.160),
        (0.012, 0.172),
        (0.0135, 0.173),
        (0.0135, 0.190),
        (0.0, 0.190),
    ]
    return trimesh.creation.revolve(np.array(profile), sections=CIRCLE_SECTIONS)


def pear() -> trimesh.Trimesh:
    """A pear 6.4 cm across and 10 cm tall (a surface of revolution)."""
    s = (1 - np.cos(np.linspace(0.0, math.pi, 33))) / 2
    narrowing = np.clip((s - 0.2) / 0.6, 0.0, 1.0)
    radius = 2 * np.sqrt(s * (1 - s)) * (0.019 + 0.017 * (1 - (3 * narrowing**2 - 2 * narrowing**3)))
    radius[0] = radius[-1] = 0.0
    return trimesh.creation.revolve(np.stack([radius, 0.10 * s], axis=1), sections=CIRCLE_SECTIONS)


def hammer() -> trimesh.Trimesh:
    """A hammer-like tool 18 cm tall: a 2.6 cm handle and a 10 x 2.8 x 2.8 cm head."""
    handle = trimesh.creation.cylinder(
        radius=0.013, height=0.16, sections=32, transform=_translation(0.0, 0.0, 0.08)
    )
    head = trimesh.creation.box(extents=(0.10, 0.028, 0.028), transform=_translation(0.01, 0.0, 0.166))
    return trimesh.boolean.union([handle, head], engine="manifold")


def banana() -> trimesh.Trimesh:
    """A banana-like bent tube 19 cm long, 4.2 cm at its thickest, tapered ends."""
    t = np.linspace(0.0, 1.0, 41)[1:-1]
    angle = np.deg2rad(-50.0 + 100.0 * t)
    bend = 0.12
    centres = np.stack([bend * np.sin(angle), np.zeros_like(angle), -bend * np.cos(angle)], axis=1)
    radius = 0.018 * np.sin(math.pi * t) ** 0.6 + 0.003
    ends = (
        np.array([bend * math.sin(np.deg2rad(-52.0)), 0.0, -bend * math.cos(np.deg2rad(-52.0))]),
        np.array([bend * math.sin(np.deg2rad(52.0)), 0.0, -bend * math.cos(np.deg2rad(52.0))]),
    )
    normal = np.stack([np.sin(angle), np.zeros_like(angle), -np.cos(angle)], axis=1)
    return _tube(centres, normal, np.array([0.0, 1.0, 0.0]), radius, ends)


def ellipsoid() -> trimesh.Trimesh:
    """An ellipsoid 9 x 6 x 5 cm (an egg-like, non-round shape)."""
    mesh = trimesh.creation.icosphere(subdivisions=3, radius=1.0)
    mesh.apply_scale((0.045, 0.030, 0.025))
    return mesh


def small_cube() -> trimesh.Trimesh:
    """A 3 cm cube (a die; the smallest object)."""
    return trimesh.creation.box(extents=(0.03, 0.03, 0.03))


def plate() -> trimesh.Trimesh:
    """A flat plate 12 x 8 x 1 cm (a phone- or book-like slab)."""
    return trimesh.creation.box(extents=(0.12, 0.08, 0.01))


def _tube(
    centres: np.ndarray,
    normal: np.ndarray,
    binormal: np.ndarray,
    radius: np.ndarray,
    ends: tuple[np.ndarray, np.ndarray],
) -> trimesh.Trimesh:
    """A closed tube: rings (S, 3) centres, in-plane normals (S, 3), one binormal (3,), radii (S,)."""
    theta = np.linspace(0.0, 2 * math.pi, CIRCLE_SECTIONS, endpoint=False)
    rings = (
        centres[:, None]
        + radius[:, None, None] * np.cos(theta)[None, :, None] * normal[:, None]
        + radius[:, None, None] * np.sin(theta)[None, :, None] * binormal[None, None]
    )
    count, sections = rings.shape[:2]
    vertices = np.concatenate([rings.reshape(-1, 3), ends[0][None], ends[1][None]])
    first_pole, last_pole = count * sections, count * sections + 1
    faces = []
    for ring in range(count - 1):
        for k in range(sections):
            a, b = ring * sections + k, ring * sections + (k + 1) % sections
            faces += [(a, b, b + sections), (a, b + sections, a + sections)]
    for k in range(sections):
        faces.append((first_pole, (k + 1) % sections, k))
        last = (count - 1) * sections
        faces.append((last_pole, last + k, last + (k + 1) % sections))
    mesh = trimesh.Trimesh(vertices, np.array(faces), process=True)
    if mesh.volume < 0:
        mesh.invert()
    return mesh


DEMO_OBJECTS: dict[str, Callable[[], trimesh.Trimesh]] = {
    "sphere": sphere,
    "box": box,
    "cylinder": cylinder,
    "torus": torus,
    "cone": cone,
    "capsule": capsule,
    "mug": mug,
    "bottle": bottle,
    "pear": pear,
    "hammer": hammer,
    "banana": banana,
    "ellipsoid": ellipsoid,
    "small_cube": small_cube,
    "plate": plate,
}
"""Name -> builder of every demo object, in the order of ``objects/demo.txt``."""


def build(name: str) -> trimesh.Trimesh:
    """The demo object ``name``, processed, outward-wound and centred on its bounding box."""
    mesh = DEMO_OBJECTS[name]()
    mesh = trimesh.Trimesh(mesh.vertices, mesh.faces, process=True)
    mesh.apply_translation(-mesh.bounds.mean(axis=0))
    if not mesh.is_watertight:
        raise RuntimeError(f"demo object {name} is not watertight")
    if mesh.volume < 0:
        mesh.invert()
    return mesh


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=Path(__file__).resolve().parent.parent / "objects")
    args = parser.parse_args()
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    print("| name | size x × y × z [cm] | faces | builder |")
    print("|---|---|---|---|")
    for name in DEMO_OBJECTS:
        mesh = build(name)
        text = trimesh.exchange.obj.export_obj(
            mesh, include_normals=False, digits=6, header=f"goag demo object {name}"
        )
        (out / f"{name}.obj").write_text(text, encoding="utf-8")
        size = " × ".join(f"{100 * e:.1f}" for e in mesh.extents)
        print(f"| {name} | {size} | {len(mesh.faces)} | {(DEMO_OBJECTS[name].__doc__ or '').strip()} |")
    lines = [
        "# goag demo objects (written by scripts/make_demo_objects.py); one path per line, relative to this file"
    ]
    lines += [f"{name}.obj" for name in DEMO_OBJECTS]
    (out / "demo.txt").write_text("\n".join(lines) + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
