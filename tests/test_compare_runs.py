"""benchmarks/compare_runs.py: paired success counts and the exact McNemar test, per protocol."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parents[1] / "benchmarks"))
import compare_runs  # noqa: E402

SCRIPT = Path(__file__).parents[1] / "benchmarks" / "compare_runs.py"
FIELDS = ["protocol", "gripper", "variant", "object", "grasp", "success", "strict_success"]


def _run_folder(folder: Path, rows: list[tuple[str | int, ...]], fields: list[str] = FIELDS) -> Path:
    folder.mkdir()
    with (folder / "grasps.csv").open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(fields)
        writer.writerows(rows)
    return folder


def _compare(capsys: pytest.CaptureFixture[str], *args: str) -> str:
    """What the script prints (in this process: each run of the script would import goag anew)."""
    compare_runs.main(list(args))
    return capsys.readouterr().out


def test_counts_won_and_lost_grasps_of_the_same_variant(tmp_path):
    """Run as a script, as the README shows it."""
    # 10 grasps: before succeeds on 0-5, after on 3-9 -> 4 won (6-9), 3 lost (0-2).
    before = _run_folder(
        tmp_path / "a", [("goag-mj-v1", "hand", "goag", "mug", i, int(i < 6), int(i < 6)) for i in range(10)]
    )
    after = _run_folder(
        tmp_path / "b",
        [("goag-mj-v1", "hand", "goag", "mug", i, int(i >= 3), int(i >= 3)) for i in range(10)],
    )
    out = subprocess.run(
        [sys.executable, str(SCRIPT), str(before), str(after)], capture_output=True, text=True, timeout=120
    )
    assert out.returncode == 0, out.stderr
    assert "10 paired grasps" in out.stdout and "protocol goag-mj-v1: 10 paired grasps" in out.stdout
    assert "60.0 % ->  70.0 %  (4 won, 3 lost; McNemar p = 1.000)" in out.stdout


def test_pairs_one_variant_against_another(tmp_path, capsys):
    rows = [("goag-mj-v1", "hand", "goag", "mug", i, 0, 0) for i in range(8)]
    rows += [("goag-mj-v1", "hand", "random", "mug", i, 1, 1) for i in range(8)]
    run = _run_folder(tmp_path / "a", rows)
    out = _compare(capsys, str(run), str(run), "--variants", "goag", "random")
    # All 8 discordant pairs go one way: p = 2 * 0.5**8.
    assert "(8 won, 0 lost; McNemar p = 0.008)" in out
    with pytest.raises(SystemExit, match="no variant 'nofc'"):
        _compare(capsys, str(run), str(run), "--variants", "goag", "nofc")


def test_compares_each_protocol_apart_and_filters(tmp_path, capsys):
    # Under goag-mj-v1 random holds all 8 grasps GOAG drops; under goag-mj-close 2 of 8 each way.
    rows = [("goag-mj-v1", "hand", "goag", "mug", i, 0, 0) for i in range(8)]
    rows += [("goag-mj-v1", "hand", "random", "mug", i, 1, 1) for i in range(8)]
    rows += [("goag-mj-close", "hand", "goag", "mug", i, int(i < 2), int(i < 2)) for i in range(8)]
    rows += [("goag-mj-close", "hand", "random", "mug", i, int(i >= 6), int(i >= 6)) for i in range(8)]
    run = _run_folder(tmp_path / "a", rows)
    out = _compare(capsys, str(run), str(run), "--variants", "goag", "random")
    assert "16 paired grasps" in out
    v1, close = out.split("protocol goag-mj-v1: 8 paired grasps")[1].split(
        "protocol goag-mj-close: 8 paired grasps"
    )
    assert "(8 won, 0 lost; McNemar p = 0.008)" in v1 and "(8 won" not in close
    assert "25.0 % ->  25.0 %  (2 won, 2 lost; McNemar p = 1.000)" in close
    only = _compare(capsys, str(run), str(run), "--variants", "goag", "random", "--protocol", "goag-mj-close")
    assert "8 paired grasps" in only and "goag-mj-v1" not in only
    with pytest.raises(SystemExit, match="no protocol goag-mj-v1-rest; it has goag-mj-v1, goag-mj-close"):
        _compare(capsys, str(run), str(run), "--protocol", "goag-mj-v1-rest")


def test_a_run_without_the_protocol_column_is_its_one_protocol(tmp_path, capsys):
    # Written before the column: the protocol named in its results.json (schema 1), else goag-mj-v1.
    old_fields = FIELDS[1:]
    old = _run_folder(tmp_path / "old", [("hand", "goag", "mug", i, 1, 1) for i in range(4)], old_fields)
    new = _run_folder(
        tmp_path / "new",
        [(p, "hand", "goag", "mug", i, 0, 0) for p in ("goag-mj-v1", "goag-mj-close") for i in range(4)],
    )
    out = _compare(capsys, str(old), str(new))
    assert "4 paired grasps" in out and "protocol goag-mj-v1: 4 paired grasps" in out
    assert "(0 won, 4 lost; McNemar p = 0.125)" in out
    (old / "results.json").write_text(
        json.dumps({"schema": "goag-benchmark/1", "protocol": {"name": "goag-mj-close"}})
    )
    out = _compare(capsys, str(old), str(new))
    assert "protocol goag-mj-close: 4 paired grasps" in out and "goag-mj-v1" not in out


def test_grasps_of_different_types_pair_apart(tmp_path, capsys):
    """A run by grasp type plans grasp i once per type: each type's grasp i is its own pair."""
    fields = [*FIELDS, "grasp_type"]
    rows = [("goag-mj-close", "hand", "goag", "mug", i, 1, 1, t) for t in ("c1", "f34") for i in range(4)]
    rows += [("goag-mj-close", "hand", "random", "mug", i, 0, 0, t) for t in ("c1", "f34") for i in range(4)]
    run = _run_folder(tmp_path / "a", rows, fields)
    out = _compare(capsys, str(run), str(run), "--variants", "goag", "random")
    assert "8 paired grasps" in out and "(0 won, 8 lost" in out
