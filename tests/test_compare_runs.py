"""benchmarks/compare_runs.py: paired success counts and the exact McNemar test."""

from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

SCRIPT = Path(__file__).parents[1] / "benchmarks" / "compare_runs.py"
FIELDS = ["gripper", "variant", "object", "grasp", "success", "strict_success"]


def _run_folder(folder: Path, rows: list[tuple[str, str, str, int, int, int]]) -> Path:
    folder.mkdir()
    with (folder / "grasps.csv").open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(FIELDS)
        writer.writerows(rows)
    return folder


def _compare(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(SCRIPT), *args], capture_output=True, text=True, timeout=60)


def test_counts_won_and_lost_grasps_of_the_same_variant(tmp_path):
    # 10 grasps: before succeeds on 0-5, after on 3-9 -> 4 won (6-9), 3 lost (0-2).
    before = _run_folder(
        tmp_path / "a", [("hand", "goag", "mug", i, int(i < 6), int(i < 6)) for i in range(10)]
    )
    after = _run_folder(
        tmp_path / "b", [("hand", "goag", "mug", i, int(i >= 3), int(i >= 3)) for i in range(10)]
    )
    out = _compare(str(before), str(after))
    assert out.returncode == 0, out.stderr
    assert "10 paired grasps" in out.stdout
    assert "60.0 % ->  70.0 %  (4 won, 3 lost; McNemar p = 1.000)" in out.stdout


def test_pairs_one_variant_against_another(tmp_path):
    rows = [("hand", "goag", "mug", i, 0, 0) for i in range(8)]
    rows += [("hand", "random", "mug", i, 1, 1) for i in range(8)]
    run = _run_folder(tmp_path / "a", rows)
    out = _compare(str(run), str(run), "--variants", "goag", "random")
    assert out.returncode == 0, out.stderr
    # All 8 discordant pairs go one way: p = 2 * 0.5**8.
    assert "(8 won, 0 lost; McNemar p = 0.008)" in out.stdout
    missing = _compare(str(run), str(run), "--variants", "goag", "nofc")
    assert missing.returncode != 0 and "no variant 'nofc'" in missing.stderr
