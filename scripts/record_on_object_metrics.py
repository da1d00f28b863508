"""Write a benchmark's paired on-object results into the shipped CVAE model cards.

    python scripts/record_on_object_metrics.py runs/demo [runs/real-scans ...] [--grippers allegro barrett]

Sets ``on_objects`` of ``grippers/<name>/weights/cvae.json`` to one entry per benchmark run given:
per protocol, GOAG's and random contacts' strict success on the same grasps and the exact McNemar
p, with the benchmark's command, objects and git revision, so the card holds the on-object numbers
beside the held-out ones.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from goag.files import atomic_write
from goag.models.checkpoint import default_weights


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "runs", type=Path, nargs="+", help="goag benchmark output folders (their results.json)"
    )
    parser.add_argument("--grippers", nargs="*", default=None, help="default: every gripper of the run")
    args = parser.parse_args()
    reports = [(run, json.loads((run / "results.json").read_text())) for run in args.runs]
    grippers = args.grippers or reports[0][1]["grippers"]
    for gripper in grippers:
        card_path = default_weights(gripper)["cvae"].with_suffix(".json")
        card = json.loads(card_path.read_text())
        entries = []
        for run, report in reports:
            per_protocol = {}
            for name, block in report["protocols"].items():
                paired = block.get("paired_goag_vs_random", {}).get(gripper)
                if paired is None:
                    raise SystemExit(f"error: {run} has no GOAG/random pairs for {gripper} under {name}")
                per_protocol[name] = paired
            entries.append(
                {
                    "objects": [o["name"] for o in report["objects"]],
                    "grasps_per_object": report["config"]["grasps"],
                    "command": report["command"],
                    "git": report["git"],
                    "strict_success_paired_with_random_contacts": per_protocol,
                }
            )
        card["on_objects"] = entries
        atomic_write(card_path, lambda f, c=card: f.write(json.dumps(c, indent=2) + "\n"), binary=False)
        print(f"{card_path}: on_objects from {', '.join(str(r) for r in args.runs)}")


if __name__ == "__main__":
    main()
