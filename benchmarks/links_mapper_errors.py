"""Where the links mapper goes wrong: accuracy on held-out configurations, the share of its errors
that fall on a link adjacent to the right one (sharing a joint with it), and the commonest confusions.

    python benchmarks/links_mapper_errors.py --gripper allegro [--weights PATH_STEM]

Reads the validation cache ``data/val`` that ``goag train`` builds in the gripper's work folder
(:func:`goag.learn.recipe.work_dir`; configurations of another seed than the training data) and
selects the inputs as validation during training does.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch
import yourdfpy
from torch.utils.data import DataLoader

from goag.hand.gripper import Gripper
from goag.hand.workspace import Workspace
from goag.learn.data import CachedDataset
from goag.learn.recipe import work_dir
from goag.learn.train import _links_mapper_forward
from goag.models.checkpoint import basis_meta, default_weights, load_links_mapper


def adjacent_links(gripper: Gripper) -> np.ndarray:
    """(L, L) bool: the same link, or two links joined by one joint (links without geometry skipped)."""
    robot = yourdfpy.URDF.load(str(gripper.urdf_path), load_meshes=False, build_scene_graph=False)
    parent = {j.child: j.parent for j in robot.robot.joints}
    names = list(gripper.link_names)
    adjacent = np.eye(len(names), dtype=bool)
    for i, name in enumerate(names):
        up = parent.get(name)
        while up is not None and up not in names:
            up = parent.get(up)
        if up is not None:
            adjacent[i, names.index(up)] = adjacent[names.index(up), i] = True
    return adjacent


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--gripper", default="allegro")
    parser.add_argument("--weights", type=Path, default=None, help="links-mapper stem (default: shipped)")
    parser.add_argument(
        "--work-dir", type=Path, default=None, help="goag train's --work-dir, if one was given"
    )
    parser.add_argument("--batches", type=int, default=30, help="validation batches of 64 samples")
    args = parser.parse_args()
    gripper = Gripper.from_name(args.gripper)
    workspace = Workspace.for_gripper(gripper)
    stem = args.weights or default_weights(gripper.name)["links_mapper"]
    model, _ = load_links_mapper(stem, basis_meta(gripper, workspace))
    model.eval()
    val_dir = work_dir(gripper, args.work_dir) / "data" / "val"
    if not val_dir.is_dir():
        raise SystemExit(
            f"error: no validation cache {val_dir}; `goag train --gripper {gripper.name}` builds it"
        )
    loader = DataLoader(CachedDataset(val_dir).only("contact", "labels"), batch_size=64)
    generator = torch.Generator().manual_seed(0)
    L = len(gripper.link_names)
    confusion = np.zeros((L, L), dtype=np.int64)
    with torch.no_grad():
        for i, batch in enumerate(loader):
            if i >= args.batches:
                break
            logits, sel = _links_mapper_forward(model, batch, workspace.points, "cpu", generator)
            mask = sel.valid & (sel.labels >= 0)
            np.add.at(confusion, (sel.labels[mask].numpy(), logits.argmax(-1)[mask].numpy()), 1)
    total = confusion.sum()
    right = np.trace(confusion)
    adjacent = adjacent_links(gripper)
    near_miss = int(confusion[adjacent].sum() - right)
    print(f"{gripper.name} links mapper {stem.name}: {total} held-out points")
    print(
        f"  accuracy {100 * right / total:.1f} %; right or an adjacent link {100 * (right + near_miss) / total:.1f} %"
    )
    print(
        f"  {100 * near_miss / max(total - right, 1):.0f} % of the errors are on a link adjacent to the right one"
    )
    errors = confusion * ~np.eye(L, dtype=bool)
    names = gripper.link_names
    print("  commonest confusions (true -> predicted, share of all points):")
    for flat in np.argsort(-errors, axis=None)[:8]:
        a, b = np.unravel_index(flat, errors.shape)
        tag = "adjacent" if adjacent[a, b] else ""
        print(f"    {names[a]:>16} -> {names[b]:<16} {100 * errors[a, b] / total:5.2f} %  {tag}")


if __name__ == "__main__":
    main()
