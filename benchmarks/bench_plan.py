"""Planning speed: seconds per grasp and a per-stage breakdown at 1, 10, 100 and 1000 grasps.

    python benchmarks/bench_plan.py --gripper allegro --object mug --sizes 1 10 100 1000
    python benchmarks/bench_plan.py --sizes 100 --planner.optimizer.iterations 75 --planner.max-tries 10

Times are wall-clock on this machine, generation only (pose sampling, encoding, contact
prediction with force-closure resampling, joint optimisation, closing the hand, which also has a
column of its own); the object's field grid is built
once per object and reported separately, as the workbench and benchmarks reuse it. Each size is
run ``--repeats`` times (same seed, same grasps); the best run is shown with the median beside it,
and the share of CPU time the hypervisor took from this machine during the runs ("steal", from
/proc/stat on Linux) says how far a shared VM's timings can be trusted.
"""

from __future__ import annotations

import resource
import statistics
import time
from dataclasses import dataclass, field
from pathlib import Path

import torch

from goag.plan.objects import load_object, resolve_object
from goag.plan.planner import GraspPlanner, PlannerConfig
from goag.settings import changed_settings, format_changes, settings_from_args


@dataclass(frozen=True)
class Args:
    """Planning speed: seconds per grasp and a per-stage breakdown."""

    gripper: str = "allegro"
    object: str = "mug"
    """Demo object name or mesh path."""
    sizes: tuple[int, ...] = (1, 10, 100, 1000)
    """Grasps per run."""
    device: str = "auto"
    repeats: int = 3
    """Runs per size; the best is shown."""
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    """Planner settings, as ``goag plan`` takes them (``--planner.no-force-closure``)."""


def main() -> None:
    args = settings_from_args(Args)
    cfg = args.planner
    planner = GraspPlanner.from_pretrained(args.gripper, cfg, device=args.device)
    obj = load_object(resolve_object(args.object))
    start = time.perf_counter()
    prepared = planner.prepare(obj)
    changed = format_changes(changed_settings(cfg, PlannerConfig()))
    changes = f", planner {' '.join(changed)}" if changed else ""
    print(
        f"{args.gripper} on {obj.name}, device {planner.device}, torch threads {torch.get_num_threads()}{changes}"
    )
    print(f"object preparation (once per object): {time.perf_counter() - start:.2f} s")
    planner.plan(prepared, num_grasps=2, seed=123)  # warm-up
    header = (
        f"{'grasps':>7} {'best s':>8} {'median':>8} {'s/grasp':>8} {'closing':>8}  stages of the best run (s)"
    )
    print(header)
    steal_start = _cpu_steal()
    for n in args.sizes:
        runs = [planner.plan(prepared, num_grasps=n, seed=0).timings for _ in range(max(1, args.repeats))]
        t = min(runs, key=lambda r: r["total"])
        median = statistics.median(r["total"] for r in runs)
        stages = ", ".join(f"{k} {v:.3f}" for k, v in t.items() if k != "total")
        closing = t.get("closing", 0.0)
        print(f"{n:>7} {t['total']:>8.3f} {median:>8.3f} {t['total'] / n:>8.4f} {closing:>8.3f}  {stages}")
    steal_end = _cpu_steal()
    if steal_start is not None and steal_end is not None:
        busy = steal_end[1] - steal_start[1]
        print(
            f"CPU steal during the runs: {100 * (steal_end[0] - steal_start[0]) / max(busy, 1):.0f} % of CPU time"
        )
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"peak memory (max RSS): {peak:.0f} MB")


def _cpu_steal() -> tuple[int, int] | None:
    """(steal, total) jiffies of all CPUs since boot, or None where /proc/stat is missing."""
    stat = Path("/proc/stat")
    if not stat.is_file():
        return None
    fields = [int(v) for v in stat.read_text().split("\n", 1)[0].split()[1:]]
    return (fields[7] if len(fields) > 7 else 0), sum(fields)


if __name__ == "__main__":
    main()
