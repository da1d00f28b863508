"""Paired comparison of two `goag benchmark` runs of the same grasps (same objects, seeds, counts).

    python benchmarks/compare_runs.py runs/before runs/after
    python benchmarks/compare_runs.py runs/a runs/b --variants goag random   # variant vs variant

Both runs plan grasp i of object o from the same palm pose and latent seeds, so their outcomes pair
up. For each gripper (and all together) it prints the success rates and the grasps that succeeded
in only one of the runs, with the exact McNemar test (a two-sided binomial test on those
discordant pairs): a small p says the difference is not the luck of the draw. ``--variants A B``
pairs variant A of the first run with variant B of the second (every variant plans from the same
palm poses), e.g. the planner against the random-contact baseline.
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

from goag.metrics import mcnemar_exact


def _load(folder: Path, variant: str | None = None) -> dict[tuple[str, str, str, str], dict[str, str]]:
    """Rows keyed by (gripper, variant, object, grasp); with ``variant``, only its rows, keyed by
    (gripper, "", object, grasp) so that another variant's rows pair with them."""
    path = folder / "grasps.csv"
    if not path.is_file():
        raise SystemExit(f"error: {path} does not exist; pass the --out folder of a `goag benchmark` run")
    with path.open() as f:
        rows = list(csv.DictReader(f))
    if variant is None:
        return {(r["gripper"], r["variant"], r["object"], r["grasp"]): r for r in rows}
    found = sorted({r["variant"] for r in rows})
    if variant not in found:
        raise SystemExit(f"error: {path} has no variant {variant!r}; it has {', '.join(found)}")
    return {(r["gripper"], "", r["object"], r["grasp"]): r for r in rows if r["variant"] == variant}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("before", type=Path)
    parser.add_argument("after", type=Path)
    parser.add_argument(
        "--variants", nargs=2, metavar=("BEFORE", "AFTER"), help="pair this variant of each run"
    )
    args = parser.parse_args()
    variants = args.variants or (None, None)
    before, after = _load(args.before, variants[0]), _load(args.after, variants[1])
    shared = sorted(set(before) & set(after))
    if not shared:
        raise SystemExit("error: the two runs share no grasp (same grippers, variants, objects and counts?)")
    print(f"{len(shared)} paired grasps ({len(before)} and {len(after)} in the runs)")
    groups = sorted({k[0] for k in shared}) + [None]
    for gripper in groups:
        keys = [k for k in shared if gripper is None or k[0] == gripper]
        for column, name in (("strict_success", "strict"), ("success", "plain")):
            old = [before[k][column] == "1" for k in keys]
            new = [after[k][column] == "1" for k in keys]
            lost = sum(o and not n for o, n in zip(old, new, strict=True))
            won = sum(n and not o for o, n in zip(old, new, strict=True))
            p = mcnemar_exact(won, lost)
            print(
                f"{gripper or 'all':>8} {name:>6}: {100 * sum(old) / len(keys):5.1f} % -> {100 * sum(new) / len(keys):5.1f} %"
                f"  ({won} won, {lost} lost; McNemar p = {p:.3f})"
            )


if __name__ == "__main__":
    main()
