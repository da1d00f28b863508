"""Paired comparison of two `goag benchmark` runs of the same grasps (same objects, seeds, counts).

    python benchmarks/compare_runs.py runs/before runs/after
    python benchmarks/compare_runs.py runs/a runs/b --variants goag random   # variant vs variant
    python benchmarks/compare_runs.py runs/a runs/b --protocol goag-mj-close  # one protocol only

Both runs plan grasp i of object o from the same palm pose and latent seeds, so their outcomes pair
up. For each physics protocol both runs simulated (``grasps.csv``'s protocol column; a run written
before that column counts as its one protocol), and for each gripper (and all together), it prints
the success rates and the grasps that succeeded in only one of the runs, with the exact McNemar
test (:func:`goag.eval.metrics.mcnemar_exact`, a two-sided binomial test on those discordant pairs): a
small p says the difference is not the luck of the draw. ``--variants A B`` pairs variant A of the
first run with variant B of the second (every variant plans from the same palm poses), e.g. the
planner against the random-contact baseline; ``--protocol`` keeps only the protocols named.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from _shared import grasp_rows, protocols_in

from goag.eval.metrics import mcnemar_exact

Key = tuple[str, str, str, str, str]
"""(protocol, gripper, variant, object, grasp); in a run by grasp type (``--grasp-types``) the
object is named with the type, ``mug [f34]``, since each type plans its own grasp i."""


def _object(row: dict[str, str]) -> str:
    return f"{row['object']} [{row['grasp_type']}]" if row.get("grasp_type") else row["object"]


def _load(
    folder: Path, variant: str | None = None, protocols: list[str] | None = None
) -> dict[Key, dict[str, str]]:
    """Rows keyed by (protocol, gripper, variant, object, grasp); with ``variant``, only its rows,
    keyed by (protocol, gripper, "", object, grasp) so that another variant's rows pair with them;
    with ``protocols``, only theirs."""
    rows = grasp_rows(folder)
    if protocols is not None:
        missing = [p for p in protocols if p not in protocols_in(rows)]
        if missing:
            raise SystemExit(
                f"error: {folder / 'grasps.csv'} has no protocol {', '.join(missing)}; it has "
                f"{', '.join(protocols_in(rows))}"
            )
        rows = [r for r in rows if r["protocol"] in protocols]
    if variant is None:
        return {(r["protocol"], r["gripper"], r["variant"], _object(r), r["grasp"]): r for r in rows}
    found = sorted({r["variant"] for r in rows})
    if variant not in found:
        raise SystemExit(
            f"error: {folder / 'grasps.csv'} has no variant {variant!r}; it has {', '.join(found)}"
        )
    return {
        (r["protocol"], r["gripper"], "", _object(r), r["grasp"]): r for r in rows if r["variant"] == variant
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("before", type=Path)
    parser.add_argument("after", type=Path)
    parser.add_argument(
        "--variants", nargs=2, metavar=("BEFORE", "AFTER"), help="pair this variant of each run"
    )
    parser.add_argument("--protocol", nargs="+", metavar="NAME", help="compare only these protocols")
    args = parser.parse_args(argv)
    variants = args.variants or (None, None)
    before = _load(args.before, variants[0], args.protocol)
    after = _load(args.after, variants[1], args.protocol)
    common = set(before) & set(after)
    shared = sorted(common)
    if not shared:
        raise SystemExit(
            "error: the two runs share no grasp (same protocols, grippers, variants, objects and counts?)"
        )
    print(f"{len(shared)} paired grasps ({len(before)} and {len(after)} in the runs)")
    for protocol in dict.fromkeys(k[0] for k in before if k in common):
        mine = [k for k in shared if k[0] == protocol]
        print(f"protocol {protocol}: {len(mine)} paired grasps")
        for gripper in sorted({k[1] for k in mine}) + [None]:
            keys = [k for k in mine if gripper is None or k[1] == gripper]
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
