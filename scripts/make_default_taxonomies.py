"""Write the default taxonomies of the shipped grippers (``grippers/<name>/taxonomy.json``).

The six default grasp types of the design (c1, c6, f27, f23, f34, f29), built by
:func:`goag.hand.topology.default_taxonomy` with the fingers named explicitly: each finger is the
chain of :func:`goag.hand.topology.finger_chains` that starts at the link named below.

Run from anywhere (rerun after changing a URDF or a ``gripper.toml``, since the upper-palm box
is measured on the handprint)::

    python scripts/make_default_taxonomies.py [--root grippers] [allegro barrett shadow]
"""

from __future__ import annotations

import argparse
from pathlib import Path

from goag.hand.gripper import GRIPPERS_ROOT, Gripper
from goag.hand.taxonomy import TAXONOMY_FILE
from goag.hand.topology import default_taxonomy, finger_chains

FINGERS: dict[str, dict[str, str]] = {
    # Allegro (right): three fingers and a thumb, no little finger.
    "allegro": {"index": "link_0.0", "middle": "link_4.0", "ring": "link_8.0", "thumb": "link_12.0"},
    # Barrett BH8-282: fingers 1 and 2 spread; finger 3 opposes them (the "thumb").
    "barrett": {"index": "bh_finger_11_link", "middle": "bh_finger_21_link", "thumb": "bh_finger_31_link"},
    # Shadow (right): ff/mf/rf/lf/th.
    "shadow": {
        "index": "ffknuckle",
        "middle": "mfknuckle",
        "ring": "rfknuckle",
        "little": "lfmetacarpal",
        "thumb": "thbase",
    },
}
"""Per shipped gripper: finger name → the palm child its chain starts at."""


def make(name: str, root: Path = GRIPPERS_ROOT) -> Path:
    """Write the default taxonomy of one shipped gripper; return the file written."""
    gripper = Gripper.from_name(name, root=root)
    chains = finger_chains(gripper)
    missing = [start for start in FINGERS[name].values() if start not in chains]
    if missing:
        raise SystemExit(f"{name}: no finger chain starts at {missing} (chains: {', '.join(chains)})")
    fingers = {finger: chains[start] for finger, start in FINGERS[name].items()}
    taxonomy = default_taxonomy(gripper, fingers=fingers, thumb="thumb")
    path = gripper.folder / TAXONOMY_FILE
    taxonomy.save(path)
    return path


def main() -> None:
    parser = argparse.ArgumentParser(description="Write the default taxonomies of the shipped grippers.")
    parser.add_argument("grippers", nargs="*", default=sorted(FINGERS), help="shipped grippers to write")
    parser.add_argument("--root", type=Path, default=GRIPPERS_ROOT, help="folder of the gripper folders")
    args = parser.parse_args()
    for name in args.grippers:
        if name not in FINGERS:
            raise SystemExit(f"unknown shipped gripper '{name}' (known: {', '.join(sorted(FINGERS))})")
        print(f"wrote {make(name, args.root)}")


if __name__ == "__main__":
    main()
