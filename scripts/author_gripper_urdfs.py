"""Author the shipped simplified URDFs from the measured fact sheets.

The fact sheets (``../shared/gripper_facts/*.json``) hold joint tables and primitive fits of
each link. This script writes one URDF per hand: the joints exactly as measured (names,
origins, axes, limits, mimic tags) and, per link, the primitive the fact sheet marks as the
best fit (an oriented box, a cylinder, or a capsule written as a cylinder plus two spheres).

Run from the repository root::

    python scripts/author_gripper_urdfs.py --facts ../shared/gripper_facts
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from xml.sax.saxutils import quoteattr

HANDS = {
    "allegro": ("allegro_hand_right.json", "allegro_right"),
    "barrett": ("barrett_bh8_282.json", "barrett_bh8_282"),
    "shadow": ("shadow_hand_right.json", "shadow_right"),
}


def _vec(values: list[float]) -> str:
    return " ".join(repr(float(v)) for v in values)


def _origin(xyz: list[float], rpy: list[float]) -> str:
    return f'<origin xyz="{_vec(xyz)}" rpy="{_vec(rpy)}"/>'


def _geometry_elements(fit: dict) -> list[str]:
    """Geometry XML snippets (origin + shape) of a link's better-fit primitive."""
    kind = fit.get("best_including_cylinder") or fit.get("better_fit")
    if kind == "cylinder":
        cyl = fit["cylinder_extra"]
        return [
            f"{_origin(cyl['urdf_origin_xyz'], cyl['urdf_origin_rpy'])}<geometry><cylinder "
            f'radius="{float(cyl["radius"])!r}" length="{float(cyl["length"])!r}"/></geometry>'
        ]
    if kind == "box":
        box = fit["box"]
        rpy = [0.0, 0.0, 0.0] if box.get("axis_aligned") else box["rpy"]
        return [f'{_origin(box["center"], rpy)}<geometry><box size="{_vec(box["size"])}"/></geometry>']
    if kind == "capsule":
        cap = fit["capsule"]
        cyl = cap["as_urdf_cylinder_plus_2_spheres"]
        radius = repr(float(cap["radius"]))
        parts = [
            f'{_origin(cyl["origin_xyz"], cyl["origin_rpy"])}<geometry><cylinder radius="{radius}" '
            f'length="{float(cyl["cylinder_length"])!r}"/></geometry>'
        ]
        for end in (cap["p0"], cap["p1"]):
            parts.append(f'{_origin(end, [0, 0, 0])}<geometry><sphere radius="{radius}"/></geometry>')
        return parts
    return []


def author_urdf(facts: dict, robot_name: str) -> str:
    lines = ['<?xml version="1.0"?>', f"<robot name={quoteattr(robot_name)}>"]
    lines.append(
        "  <!-- Simplified model authored by goag from measured kinematic tables "
        f"({facts['source']['repository']}@{facts['source']['commit'][:7]}); "
        "primitive geometry fitted to the measured link extents. -->"
    )
    for link in facts["links_in_tree_order"]:
        fit = facts["link_geometry"].get(link, {})
        elements = _geometry_elements(fit)
        if not elements:
            lines.append(f"  <link name={quoteattr(link)}/>")
            continue
        lines.append(f"  <link name={quoteattr(link)}>")
        for tag in ("visual", "collision"):
            for element in elements:
                lines.append(f"    <{tag}>{element}</{tag}>")
        lines.append("  </link>")
    for joint in facts["joints"]:
        lines.append(f"  <joint name={quoteattr(joint['name'])} type={quoteattr(joint['type'])}>")
        lines.append(f"    <parent link={quoteattr(joint['parent'])}/>")
        lines.append(f"    <child link={quoteattr(joint['child'])}/>")
        lines.append(f"    {_origin(joint['origin_xyz'], joint['origin_rpy'])}")
        if joint["type"] != "fixed":
            lines.append(f'    <axis xyz="{_vec(joint["axis"])}"/>')
            lines.append(
                f'    <limit lower="{float(joint["lower"])!r}" upper="{float(joint["upper"])!r}" '
                'effort="10" velocity="3.14"/>'
            )
        if joint.get("mimic"):
            mimic = joint["mimic"]
            lines.append(
                f'    <mimic joint={quoteattr(mimic["joint"])} multiplier="{float(mimic["multiplier"])!r}" '
                f'offset="{float(mimic["offset"])!r}"/>'
            )
        lines.append("  </joint>")
    lines.append("</robot>")
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--facts", type=Path, default=Path("../shared/gripper_facts"))
    parser.add_argument("--out", type=Path, default=Path("grippers"))
    args = parser.parse_args()
    for name, (fact_file, robot_name) in HANDS.items():
        facts = json.loads((args.facts / fact_file).read_text())
        folder = args.out / name
        folder.mkdir(parents=True, exist_ok=True)
        (folder / f"{name}.urdf").write_text(author_urdf(facts, robot_name))
        print(f"wrote {folder / f'{name}.urdf'}")


if __name__ == "__main__":
    main()
