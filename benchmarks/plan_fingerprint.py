"""A fingerprint of the planner's outputs, to show that a refactoring left them unchanged.

    python benchmarks/plan_fingerprint.py --out before.npz
    python benchmarks/plan_fingerprint.py --out after.npz --compare before.npz
    python benchmarks/plan_fingerprint.py --out after.npz --compare before.npz planner.closing:none

For each shipped gripper and each object it plans ``--grasps`` grasps with the shipped weights, the
default settings and a fixed seed on the CPU, and saves per (gripper, object) the joint values
``q``, the palm poses ``T_object_palm``, the contact link labels, the indices of the selected
basis points (found from the contact points, which are basis points) and the force-closure flags
and tries. It prints per gripper a digest of those arrays and a few numbers; with ``--compare`` it
also prints, per array, whether it equals the other file's and the largest difference.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from goag.plan.objects import load_object, resolve_object
from goag.plan.planner import GraspPlanner, PlannerConfig
from goag.settings import settings_from_args

GRIPPERS = ("allegro", "barrett", "shadow")
OBJECTS = ("sphere", "mug")


def basis_indices(basis: np.ndarray, contacts: np.ndarray) -> np.ndarray:
    """(B, K) index of the basis point each contact is; exits when one is no basis point."""
    flat = contacts.reshape(-1, 3)
    distance = np.linalg.norm(flat[:, None, :] - basis[None], axis=-1)
    index = distance.argmin(1)
    if not np.array_equal(basis[index], flat):
        raise SystemExit("error: a contact point is not a basis point")
    return index.reshape(contacts.shape[:2])


def fingerprint(
    grippers: list[str], objects: list[str], grasps: int, seed: int, cfg: PlannerConfig
) -> dict[str, np.ndarray]:
    arrays: dict[str, np.ndarray] = {}
    for name in grippers:
        planner = GraspPlanner.from_pretrained(name, cfg=cfg, device="cpu")
        basis = planner.basis.cpu().numpy()
        for obj_name in objects:
            obj = load_object(resolve_object(obj_name))
            result = planner.plan(obj, grasps, seed=seed)
            key = f"{name}/{obj_name}"
            arrays[f"{key}/q"] = result.q
            arrays[f"{key}/T_object_palm"] = result.T_object_palm
            arrays[f"{key}/contact_links"] = np.where(result.contact_valid, result.contact_links, -1)
            arrays[f"{key}/contact_index"] = np.where(
                result.contact_valid, basis_indices(basis, result.contacts), -1
            )
            arrays[f"{key}/force_closure"] = result.force_closure
            arrays[f"{key}/force_closure_tries"] = result.force_closure_tries
    return arrays


def digest(arrays: dict[str, np.ndarray], prefix: str) -> str:
    h = hashlib.sha256()
    for key in sorted(k for k in arrays if k.startswith(prefix)):
        h.update(key.encode())
        h.update(np.ascontiguousarray(arrays[key]).tobytes())
    return h.hexdigest()[:16]


@dataclass(frozen=True)
class Args:
    """A fingerprint of the planner's outputs, to show that a refactoring left them unchanged."""

    out: Path
    """The .npz to write."""
    compare: Path | None = None
    """An earlier output to compare with."""
    grippers: tuple[str, ...] = GRIPPERS
    objects: tuple[str, ...] = OBJECTS
    grasps: int = 10
    seed: int = 0
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    """Planner settings, as ``goag plan`` takes them (e.g. ``planner.closing:none``)."""


def main() -> None:
    args = settings_from_args(Args)
    torch.manual_seed(0)
    cfg = args.planner
    arrays = fingerprint(list(args.grippers), list(args.objects), args.grasps, args.seed, cfg)
    np.savez(args.out, **arrays)
    print(f"{'gripper':8s} {'digest':16s} {'fc %':>5s} {'tries':>6s} {'points':>7s} {'|q| mean':>9s}")
    for name in args.grippers:
        keys = [f"{name}/{o}" for o in args.objects]
        fc = np.concatenate([arrays[f"{k}/force_closure"] for k in keys])
        tries = np.concatenate([arrays[f"{k}/force_closure_tries"] for k in keys])
        points = np.concatenate([(arrays[f"{k}/contact_index"] >= 0).sum(1) for k in keys])
        q = np.concatenate([np.abs(arrays[f"{k}/q"]).mean(1) for k in keys])
        print(
            f"{name:8s} {digest(arrays, name + '/'):16s} {100 * fc.mean():5.1f} {tries.mean():6.2f} "
            f"{points.mean():7.1f} {q.mean():9.5f}"
        )
    if args.compare is not None:
        with np.load(args.compare) as before:
            other = {k: before[k] for k in before.files}
        same = True
        for key in sorted(set(arrays) | set(other)):
            if key not in arrays or key not in other:
                print(f"{key}: only in {'--compare' if key in other else '--out'}")
                same = False
                continue
            a, b = arrays[key], other[key]
            if a.shape != b.shape:
                print(f"{key}: shape {a.shape} against {b.shape}")
                same = False
            elif not np.array_equal(a, b):
                diff = np.abs(a.astype(np.float64) - b.astype(np.float64)).max()
                print(f"{key}: differs, largest difference {diff:.3g}")
                same = False
        print("identical to --compare" if same else "differs from --compare")


if __name__ == "__main__":
    main()
