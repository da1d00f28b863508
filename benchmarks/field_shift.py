"""How far the object fields the CVAE decoder sees at inference lie from the hand fields it was
trained on, and where its points above τ fall.

    python benchmarks/field_shift.py --gripper shadow [--cvae path/to/cvae] [--objects sphere mug]

For each object, 20 palm poses of the planner's own sampler, one latent sample each:

* ``|z| median``: the median over basis points of |F_O − mean| / std, with the mean and std the
  decoder's input normalisation learned on the training fields (BatchNorm running statistics);
  ``|z| > 5``: the share of basis points beyond five of those standard deviations;
* ``above τ``: the share of basis points with ĉ > τ (no surface gate);
* ``in gate``: the share of those that lie in the planner's surface gate (the lowest
  ``surface_gate`` quantile of F_O, where the object is);
* ``poses ≥ 8``: poses with at least ``min_contacts`` points above τ inside the gate (the others
  fall back to the top k).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch

from goag.models.checkpoint import default_weights
from goag.plan.objects import load_object, resolve_object
from goag.plan.planner import GraspPlanner, PlannerConfig, _near_object

DEFAULT_OBJECTS = ["sphere", "box", "cylinder", "mug", "pear", "bottle"]


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--gripper", default="allegro")
    parser.add_argument(
        "--cvae", type=Path, default=None, help="checkpoint stem or .safetensors (default: shipped)"
    )
    parser.add_argument("--objects", nargs="*", default=DEFAULT_OBJECTS)
    parser.add_argument("--poses", type=int, default=20)
    args = parser.parse_args()
    weights = default_weights(args.gripper)
    if args.cvae is not None:
        weights = {**weights, "cvae": args.cvae.with_suffix("")}
    planner = GraspPlanner.from_pretrained(
        args.gripper, cfg=PlannerConfig(surface_gate=None), device="cpu", weights=weights
    )
    norm = planner.cvae.decoder_field_norm
    if not isinstance(norm, torch.nn.BatchNorm1d):
        raise SystemExit("this CVAE normalises each sample on its own (norm='layer'): no training statistics")
    mean, std = norm.running_mean, torch.sqrt(norm.running_var + norm.eps)
    gate = PlannerConfig().surface_gate
    print(f"{args.gripper} CVAE {weights['cvae']}")
    print(f"training fields: per-point mean (median) {mean.median():.2f}, std (median) {std.median():.3f}")
    print(f"{'object':<12}{'|z| median':>11}{'|z| > 5':>9}{'above τ':>9}{'in gate':>9}{'poses ≥ 8':>11}")
    generator = torch.Generator().manual_seed(0)
    with torch.no_grad():
        for name in args.objects:
            obj = load_object(resolve_object(name))
            T = planner.sample_poses(obj, args.poses, seed=1)
            enc = planner.encode(planner.prepare(obj), T)
            field = enc.field
            z = ((field - mean) / std).abs()
            contact = planner.predict_contacts(enc, generator).contact
            above = contact > planner.cfg.tau
            inside = above & _near_object(field, gate)
            share = inside.sum() / above.sum().clamp(min=1)
            poses = int((inside.sum(1) >= planner.cfg.min_contacts).sum())
            print(
                f"{name:<12}{z.median():>11.1f}{(z > 5).float().mean():>9.2f}{above.float().mean():>9.4f}"
                f"{share:>9.2f}{poses:>8d}/{args.poses}"
            )


if __name__ == "__main__":
    main()
