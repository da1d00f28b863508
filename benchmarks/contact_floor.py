"""How close can predicted contacts be? The floor set by the basis points and the training targets.

    python benchmarks/contact_floor.py --grippers allegro barrett shadow --configs 12

Contacts are basis points (the workspace W), so they cannot be closer to a surface than W's
spacing allows, and the training targets (c̃ > τ) sit in front of the pads, where the aligned
distance is small. For random configurations Q and contact sets of the training recipe, at the
**true** Q (no prediction, no optimisation), this prints:

- the median distance between neighbouring basis points;
- the mean distance from the target points (c̃ > τ, with a link label) to the handprint of their
  labelled link — the quantity issue 4 asks to be ≤ 5 mm after planning;
- the median distance from those points to the whole hand surface — what the object-agnostic
  on-surface check measures for predicted points.

Both distances are medians over contact sets (with the 25th and 75th percentiles).
"""

from __future__ import annotations

import argparse

import numpy as np
import torch

from goag.hand.gripper import Gripper
from goag.hand.taxonomy import Taxonomy
from goag.hand.workspace import Workspace
from goag.learn.data import SampleGenerator


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--grippers", nargs="+", default=["allegro", "barrett", "shadow"])
    parser.add_argument("--configs", type=int, default=12, help="random configurations per gripper")
    parser.add_argument("--sets", type=int, default=6, help="contact sets per configuration")
    parser.add_argument("--tau", type=float, default=0.8, help="contact threshold τ")
    parser.add_argument("--seed", type=int, default=7)
    args = parser.parse_args()
    for name in args.grippers:
        gripper = Gripper.from_name(name)
        basis = Workspace.for_gripper(gripper).points
        generator_ = SampleGenerator(gripper, Taxonomy.for_gripper(gripper), basis)
        rng = torch.Generator().manual_seed(args.seed)
        spacing = torch.cdist(basis[:2000], basis).topk(2, largest=False).values[:, 1].median()
        to_link, to_surface = [], []
        for q in generator_.sample_configurations(args.configs, rng):
            samples = generator_.config_samples(q, rng)
            handprint = gripper.handprint_at(q[None])[0][0]
            owner = gripper.handprint.link_index
            surface = gripper.surface_at(q[None])[0][0]
            for i in torch.randperm(len(samples["contact"]), generator=rng)[: args.sets].tolist():
                labels = samples["labels"][i]
                keep = (samples["contact"][i] > args.tau) & (labels >= 0)
                if not keep.any():
                    continue
                points, links = basis[keep], labels[keep]
                nearest = torch.empty(len(points))
                for link in links.unique():
                    on = links == link
                    nearest[on] = torch.cdist(points[on], handprint[owner == link]).min(1).values
                to_link.append(float(nearest.mean()))
                to_surface.append(float(torch.cdist(points, surface).min(1).values.median()))
        mm = lambda x, p: 1000 * np.percentile(x, p)  # noqa: E731
        print(
            f"{name}: basis spacing {1000 * float(spacing):.1f} mm; targets (c̃ > {args.tau:g}) at the true Q: "
            f"to their link's handprint {mm(to_link, 50):.1f} mm ({mm(to_link, 25):.1f}-{mm(to_link, 75):.1f}), "
            f"to the hand surface {mm(to_surface, 50):.1f} mm ({mm(to_surface, 25):.1f}-{mm(to_surface, 75):.1f}); "
            f"{len(to_link)} contact sets",
            flush=True,
        )


if __name__ == "__main__":
    main()
