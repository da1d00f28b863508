"""Does the learned prior tell good palm poses from bad ones?

    python benchmarks/pose_evidence.py --gripper allegro --poses 40 --draws 8

Under ``goag-mj-close`` the palm pose decides most grasps (``contact_headroom.py``), and both
contact sources plan from the same poses. A prior that knows which poses admit a grasp could
choose among candidate poses, which random contacts cannot. For every demo object this samples
``--poses`` palm poses, scores each one before any optimisation, then plans one grasp per pose
with each contact source and simulates it under both protocols. Scores:

* prior (decoder only, ``--draws`` latent samples per pose): ``fc_rate`` the share of draws whose
  contacts pass force closure, ``links`` the mean links they reach, ``above_tau`` the mean points
  above τ in the surface gate, ``mean_c`` the mean ĉ on the gate;
* geometry (no learning; what a random-contact planner could use too): ``near_10mm`` the basis
  points within 10 mm of the object, ``gate_field`` the mean F_O on the gate (negated, so that
  higher is closer);
* the planned grasp itself (each source's own, after optimisation and closing; a planner could
  rank its output by them whatever its contacts): ``touch_links`` the links with at least 3
  collision points within 2 mm of the object, ``real_fc`` force closure of those links
  (``force_closure_vs_success.py``), ``shallow`` the planned penetration (negated), ``close_to_c``
  the mean distance of the links to their targets (negated).

It prints each score's AUC against strict success per source and protocol (0.5: no information;
only poses of one object are compared), and the rate of the pose a score would choose from
consecutive groups of ``--group`` poses, beside the groups' mean rate (what a planner that does not
choose gets).
"""

from __future__ import annotations

import argparse

import numpy as np
import torch
from _shared import planners_by_source
from force_closure_vs_success import realised_force_closure, touching_points
from scipy.spatial import cKDTree

from goag.eval.sim import GOAG_MJ_CLOSE, GOAG_MJ_V1, simulate_many
from goag.plan.objects import demo_objects, load_object
from goag.plan.planner import GraspPlanner


def auc(scores: list[np.ndarray], held: list[np.ndarray]) -> float:
    """Probability that a held grasp's pose scores above a failed one's of the same object (ties
    count half): only poses of one object are compared, as a planner chooses among those."""
    wins = pairs = 0.0
    for score, ok in zip(scores, held, strict=True):
        pos, neg = score[ok], score[~ok]
        wins += (pos[:, None] > neg[None]).sum() + 0.5 * (pos[:, None] == neg[None]).sum()
        pairs += len(pos) * len(neg)
    return float(wins / pairs) if pairs else float("nan")


def prior_scores(planner: GraspPlanner, prepared, enc, draws: int, seed: int) -> dict[str, np.ndarray]:
    generator = torch.Generator().manual_seed(seed)
    near = planner._near(enc.field)
    fc, links, above, mean_c = [], [], [], []
    for _ in range(draws):
        p = planner.draw(prepared, enc, generator)
        assert p.force_closure is not None
        fc.append(p.force_closure.passed.float().numpy())
        links.append(p.force_closure.num_links.float().numpy())
        c = p.prediction.contact
        above.append(((c > planner.cfg.tau) & near).sum(1).float().numpy())
        mean_c.append(((c * near).sum(1) / near.sum(1)).numpy())
    return {
        "fc_rate": np.mean(fc, 0),
        "links": np.mean(links, 0),
        "above_tau": np.mean(above, 0),
        "mean_c": np.mean(mean_c, 0),
    }


def geometry_scores(planner: GraspPlanner, obj, enc) -> dict[str, np.ndarray]:
    T = enc.T_object_palm.numpy().astype(np.float64)
    basis = planner.basis.numpy().astype(np.float64)
    tree = cKDTree(obj.points)
    near = []
    for Tb in T:
        d, _ = tree.query(basis @ Tb[:3, :3].T + Tb[:3, 3])
        near.append((d < 0.01).sum())
    gate = planner._near(enc.field)
    gate_field = -(enc.field * gate).sum(1) / gate.sum(1)
    return {"near_10mm": np.asarray(near, dtype=float), "gate_field": gate_field.numpy()}


def plan_scores(planner: GraspPlanner, obj, grasps) -> dict[str, np.ndarray]:
    """Scores of the planned grasps themselves (any contact source has them)."""
    touching = touching_points(planner, obj, grasps.T_object_palm, grasps.q, 0.002)
    _, near, link = touching
    per_link = torch.zeros(len(near), len(planner.gripper.link_names)).scatter_add_(1, link, near.float())
    return {
        "touch_links": (per_link >= 3).sum(1).float().numpy(),
        "real_fc": realised_force_closure(planner, obj, grasps.T_object_palm, touching).astype(float),
        "shallow": -grasps.max_penetration,
        "close_to_c": -np.nan_to_num(grasps.contact_distance, nan=1.0),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--gripper", default="allegro")
    parser.add_argument("--poses", type=int, default=40, help="palm poses per object")
    parser.add_argument("--draws", type=int, default=8, help="latent samples per pose for the prior's scores")
    parser.add_argument("--group", type=int, default=4, help="candidate poses a planner would choose from")
    parser.add_argument("--objects", nargs="*", default=None, help="demo object names (default: all)")
    args = parser.parse_args()
    base, sources = planners_by_source(args.gripper)
    demo = demo_objects()
    names = args.objects or list(demo)
    scores: dict[str, list[np.ndarray]] = {}
    held: dict[tuple[str, str], list[np.ndarray]] = {}
    planned: dict[str, dict[str, list[np.ndarray]]] = {}
    for name in names:
        obj = load_object(demo[name])
        poses = base.sample_poses(obj, args.poses, seed=0)
        prepared = base.prepare(obj)
        enc = base.encode(prepared, poses)
        found = prior_scores(base, prepared, enc, args.draws, seed=7) | geometry_scores(base, obj, enc)
        for key, value in found.items():
            scores.setdefault(key, []).append(value)
        for source, planner in sources.items():
            g = planner.plan(prepared, palm_poses=poses, seed=1000)
            for key, value in plan_scores(planner, obj, g).items():
                planned.setdefault(source, {}).setdefault(key, []).append(value)
            for protocol in (GOAG_MJ_V1, GOAG_MJ_CLOSE):
                results = simulate_many(
                    planner.gripper, obj.mesh, (g.T_object_palm, g.q), protocol, progress=False
                )
                ok = np.array([r.strict_success for r in results], dtype=bool)
                held.setdefault((protocol.name, source), []).append(ok)
        print(f"{name}: done", flush=True)

    print(f"\n{args.gripper}, {len(names)} objects x {args.poses} poses, strict success")
    keys = list(scores)
    report_auc(held, lambda source: scores, keys, "each pose score (poses compared within each object)")
    report_choice(held, lambda source: scores, keys, args.group)
    plan_keys = list(next(iter(planned.values())))
    report_auc(held, lambda source: planned[source], plan_keys, "the planned grasps' own scores")
    report_choice(held, lambda source: planned[source], plan_keys, args.group)


def report_auc(held, scores_of, keys: list[str], what: str) -> None:
    """AUC of every score against strict success, per protocol and contact source."""
    print(f"\nAUC of {what} against success")
    print(f"{'protocol':15s} {'source':7s} {'rate %':>6s} " + " ".join(f"{k:>10s}" for k in keys))
    for (protocol, source), parts in held.items():
        scores = scores_of(source)
        row = " ".join(f"{auc(scores[k], parts):10.3f}" for k in keys)
        print(f"{protocol:15s} {source:7s} {100 * np.concatenate(parts).mean():6.1f} {row}")


def report_choice(held, scores_of, keys: list[str], g: int) -> None:
    """Rate of the best-scored pose of each group of ``g`` consecutive poses of an object."""
    print(f"\nRate % of the best-scored pose of each group of {g} (ties: the first), against the group mean")
    print(f"{'protocol':15s} {'source':7s} {'mean':>6s} " + " ".join(f"{k:>10s}" for k in keys))
    for (protocol, source), parts in held.items():
        scores = scores_of(source)
        chosen: dict[str, list[np.ndarray]] = {k: [] for k in keys}
        mean = []
        for i, ok in enumerate(parts):
            n = len(ok) // g * g
            okg = ok[:n].reshape(-1, g)
            mean.append(okg.mean(1))
            for k in keys:
                s = scores[k][i][:n].reshape(-1, g)
                chosen[k].append(okg[np.arange(len(okg)), s.argmax(1)])
        row = " ".join(f"{100 * np.concatenate(chosen[k]).mean():10.1f}" for k in keys)
        print(f"{protocol:15s} {source:7s} {100 * np.concatenate(mean).mean():6.1f} {row}")


if __name__ == "__main__":
    main()
