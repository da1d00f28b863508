"""The benchmark: Table II formatting on hand-made results, and a tiny run end to end with an
untrained planner (no weights needed)."""

from __future__ import annotations

import csv
import json
import math
from collections import Counter
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch
import trimesh
from conftest import typed_tiny_planner, untrained_allegro

from goag.errors import GoagError
from goag.eval.benchmark import BenchmarkCommand, resolve_objects, run_benchmark_command
from goag.eval.metrics import Diversity
from goag.eval.reports import (
    GRASP_COLUMNS,
    OBJECT_COLUMNS,
    TYPE_COLUMNS,
    format_object_table,
    format_paired_table,
    format_paper_reference,
    format_table_ii,
    results_json,
    write_reports,
)
from goag.eval.results import BenchmarkResults, CellResult, GraspRecord, wilson_interval
from goag.eval.sim import GOAG_MJ_CLOSE, GOAG_MJ_REAL, GOAG_MJ_V1
from goag.hand.gripper import GRIPPERS_ROOT, Gripper
from goag.hand.topology import default_taxonomy
from goag.plan.grasps import Grasps
from goag.plan.optimize import OptimizeConfig
from goag.plan.planner import GraspPlanner, PlannerConfig, PreparedObject
from goag.settings import settings_from_args

OBJECTS = GRIPPERS_ROOT.parent / "objects"
PROTOCOL_NAMES = (GOAG_MJ_V1.name, GOAG_MJ_CLOSE.name, GOAG_MJ_REAL.name)
"""The benchmark's default protocols, in order."""


def _cell(
    gripper: str,
    variant: str,
    obj: str,
    n: int,
    ok: float,
    strict: float,
    t: float,
    d: float,
    protocol: str = "goag-mj-v1",
) -> CellResult:
    return CellResult(
        protocol=protocol,
        gripper=gripper,
        variant=variant,
        object=obj,
        source="list",
        num_grasps=n,
        plan_wall_s=t,
        success_rate=ok,
        strict_success_rate=strict,
        diversity=Diversity(d, 10 * d, 2 * d),
        diversity_plain=Diversity(d, d, d),
        mean_initial_penetration=0.002,
        force_closure_rate=math.nan,
    )


@pytest.fixture
def hand_made() -> BenchmarkResults:
    cells = [
        _cell("barrett", "goag", "sphere", 10, 0.8, 0.5, 2.0, 0.04),
        _cell("barrett", "goag", "box", 30, 0.6, 0.3, 4.0, 0.02),
        _cell("allegro", "goag", "sphere", 20, 1.0, 0.9, 1.0, 0.05),
        _cell("barrett", "random", "sphere", 10, 0.2, 0.1, 2.0, math.nan),
        _cell("barrett", "random", "box", 30, 0.0, 0.0, 4.0, math.nan),
        _cell("allegro", "random", "sphere", 20, 0.5, 0.25, 1.0, 0.01),
    ]
    return BenchmarkResults(
        grippers=["barrett", "allegro"], variants=["goag", "random"], protocols=[GOAG_MJ_V1], cells=cells
    )


V1 = GOAG_MJ_V1.name


def test_summary_pools_objects(hand_made: BenchmarkResults) -> None:
    s = hand_made.summary(V1, "goag", "barrett")
    assert s.num_grasps == 40 and s.num_objects == 2
    assert s.success_rate == pytest.approx((0.8 * 10 + 0.6 * 30) / 40)
    assert s.strict_success_rate == pytest.approx((0.5 * 10 + 0.3 * 30) / 40)
    assert s.seconds_per_grasp == pytest.approx(6.0 / 40)
    assert s.diversity.T_m == pytest.approx(0.03)  # mean over objects
    o = hand_made.overall(V1, "goag")
    assert o["strict_success_rate"] == pytest.approx((0.35 + 0.9) / 2)  # mean over grippers
    assert o["diversity"].R_rad == pytest.approx((0.3 + 0.5) / 2)
    assert (
        hand_made.summary(V1, "random", "barrett").diversity.T_m
        != hand_made.summary(V1, "random", "barrett").diversity.T_m
    )
    assert hand_made.summary(GOAG_MJ_CLOSE.name, "goag", "barrett").num_grasps == 0  # not in these results


def test_objects_simulated_as_their_hull_are_reported(hand_made: BenchmarkResults, tmp_path) -> None:
    # A mug that CoACD could not split is a solid cylinder to the physics test: every finger in
    # its cavity penetrates. The report must say which objects that was.
    hand_made.hull_objects = {"mug": "CoACD ran over 600 s"}
    write_reports(hand_made, tmp_path, argv=[])
    assert json.loads((tmp_path / "results.json").read_text())["hull_objects"] == {
        "mug": "CoACD ran over 600 s"
    }
    md = (tmp_path / "results.md").read_text()
    assert "## Simulated as their convex hull" in md and "- object mug: CoACD ran over 600 s" in md


def test_table_ii_layout(hand_made: BenchmarkResults) -> None:
    text = format_table_ii(hand_made, V1)
    lines = text.splitlines()
    assert "goag-mj-v1" in lines[0] and "strict (plain)" in lines[0]
    header = lines[1].split()
    assert header[:4] == ["method", "Barrett", "%", "Allegro"]
    goag = next(line for line in lines if line.startswith("GOAG"))
    # Barrett 35.0 (65.0), Allegro 90.0 (100.0), average 62.5 (82.5); s/grasp 0.150 / 0.050.
    for piece in (
        "35.0 (65.0)",
        "90.0 (100.0)",
        "62.5 (82.5)",
        "0.150",
        "0.050",
        "0.0400",
        "0.400",
        "0.0800",
    ):
        assert piece in goag
    random_row = next(line for line in lines if line.startswith("random contacts"))
    assert "2.5 (5.0)" in random_row and "0.0100" in random_row  # NaN diversity skipped in the means
    md = format_table_ii(hand_made, V1, markdown=True)
    assert md.startswith("| method | Barrett % | Allegro % | Avg. % | Barrett s/grasp |")
    assert "| GOAG | 35.0 (65.0) | 90.0 (100.0) | 62.5 (82.5) |" in md
    assert "93.20" not in md and "Isaac" not in md  # the paper's numbers never mix into ours


def test_object_table_and_paper_block(hand_made: BenchmarkResults) -> None:
    text = format_object_table(hand_made, V1)
    row = next(line for line in text.splitlines() if line.startswith("barrett") and " box " in line)
    assert "30.0 (60.0)" in row and "0.0 (0.0)" in row
    paper = format_paper_reference()
    assert "| GOAG | 87.40 | 93.20 | 77.90 | 86.93 | 0.18 / 0.19 / 0.20 |" in paper
    assert "DRO-Grasp" in paper and "GenDexGrasp" in paper


def test_json_has_rates_and_reference_apart(hand_made: BenchmarkResults) -> None:
    report = results_json(hand_made, argv=["goag", "benchmark"])
    assert report["schema"] == "goag-benchmark/2" and list(report["protocols"]) == ["goag-mj-v1"]
    block = report["protocols"]["goag-mj-v1"]
    allegro = block["variants"]["goag"]["grippers"]["allegro"]
    assert allegro["success_rate"] == 1.0 and allegro["strict_success_rate"] == 0.9
    assert block["variants"]["random"]["grippers"]["barrett"]["diversity"]["T_m"] is None  # NaN -> null
    assert block["name"] == "goag-mj-v1" and "2 cm" in block["description"]
    assert report["paper_reference_isaac_gym_multidex"]["GOAG"]["success_percent"]["allegro"] == 93.20
    json.dumps(report, allow_nan=False)


def test_wilson_interval() -> None:
    lo, hi = wilson_interval(0.5, 100)
    assert lo == pytest.approx(0.4038, abs=1e-4) and hi == pytest.approx(0.5962, abs=1e-4)
    assert wilson_interval(0.0, 20)[0] == 0.0 and 0.1 < wilson_interval(0.0, 20)[1] < 0.2
    assert all(math.isnan(x) for x in wilson_interval(0.5, 0))


def test_cli_parses_the_documented_flags() -> None:
    cmd = settings_from_args(
        BenchmarkCommand,
        [
            "--grippers",
            "allegro",
            "shadow",
            "--variants",
            "goag",
            "random",
            "--grasps",
            "3",
            "--workers",
            "1",
        ],
    )
    assert cmd.grippers == ("allegro", "shadow") and cmd.variants == ("goag", "random")
    assert (cmd.grasps, cmd.workers) == (3, 1)
    assert cmd.protocols == ("goag-mj-v1", "goag-mj-close", "goag-mj-real")  # the default: all three
    assert cmd.objects == OBJECTS / "demo.txt"
    one = settings_from_args(BenchmarkCommand, ["--protocol", "goag-mj-v1-rest"])
    two = settings_from_args(BenchmarkCommand, ["--protocol", "goag-mj-close", "goag-mj-v1"])
    assert one.protocols == ("goag-mj-v1-rest",) and two.protocols == ("goag-mj-close", "goag-mj-v1")


def test_unknown_protocol_lists_the_available_ones() -> None:
    for names, message in [
        (("goag-mj-v1", "isaac"), "unknown protocol.*isaac.*available: goag-mj-v1, goag-mj-close"),
        ((), "at least one"),
        (("goag-mj-v1", "goag-mj-v1"), "more than once"),
    ]:
        with pytest.raises(GoagError, match=message):
            run_benchmark_command(replace(BenchmarkCommand(), protocols=names, progress=False))


def _record(protocol: str, variant: str, obj: str, i: int, strict: bool) -> GraspRecord:
    nan = math.nan
    return GraspRecord(
        protocol=protocol,
        gripper="barrett",
        variant=variant,
        object=obj,
        source="list",
        index=i,
        success=strict,
        strict_success=strict,
        initial_penetration=0.0,
        max_displacement=nan,
        max_rotation=nan,
        settle_displacement=nan,
        settle_rotation=nan,
        displacement=(),
        stable=True,
        sim_contacts=0,
        force_closure=False,
        force_closure_tries=0,
        planner_penetration=0.0,
        contact_distance=0.0,
        energy_total=nan,
        sim_wall_s=0.0,
    )


def test_paired_table_counts_discordant_grasps() -> None:
    # Under goag-mj-v1, 2 objects x 10 grasps: GOAG holds grasps 0-5 of each object, random 4-9 of
    # the mug and none of the box: only GOAG 4 + 6, only random 4 (mug 6-9), both 2 (mug 4-5).
    # Under goag-mj-close, random holds every grasp GOAG holds and two more of the mug.
    def goag(obj: str, i: int) -> bool:
        return i < 6

    def random_v1(obj: str, i: int) -> bool:
        return obj == "mug" and i >= 4

    def random_close(obj: str, i: int) -> bool:
        return i < 6 or (obj == "mug" and i < 8)

    records = [
        _record(protocol, variant, obj, i, rule(obj, i))
        for protocol, rules in [("goag-mj-v1", (goag, random_v1)), ("goag-mj-close", (goag, random_close))]
        for variant, rule in zip(("goag", "random"), rules, strict=True)
        for obj in ("mug", "box")
        for i in range(10)
    ]
    results = BenchmarkResults(
        grippers=["barrett"],
        variants=["goag", "random"],
        protocols=[GOAG_MJ_V1, GOAG_MJ_CLOSE],
        cells=[],
        records=records,
    )
    v1 = results.paired("goag-mj-v1", "barrett", "goag", "random")
    assert v1 is not None
    assert (v1.num_pairs, v1.only_a, v1.only_b) == (20, 10, 4)
    assert (v1.strict_success_rate_a, v1.strict_success_rate_b) == (0.6, 0.3)
    assert v1.p_value == pytest.approx(2 * sum(math.comb(14, i) for i in range(5)) / 2**14)  # 0.18
    close = results.paired("goag-mj-close", "barrett", "goag", "random")
    assert close is not None and (close.only_a, close.only_b) == (0, 2)
    assert close.p_value == pytest.approx(0.5)
    text = format_paired_table(results, "goag-mj-v1")
    row = next(line for line in text.splitlines() if line.startswith("barrett")).split()
    assert row == ["barrett", "20", "60.0", "30.0", "10", "4", "0.180"]
    md = format_paired_table(results, "goag-mj-close", markdown=True)
    assert "| barrett | 20 | 60.0 | 70.0 | 0 | 2 | 0.500 |" in md and "goag-mj-close" in md
    block = results_json(results, argv=[])["protocols"]["goag-mj-v1"]["paired_goag_vs_random"]
    assert block["barrett"] == {
        "pairs": 20,
        "goag_strict_success_rate": 0.6,
        "random_strict_success_rate": 0.3,
        "only_goag": 10,
        "only_random": 4,
        "mcnemar_p": pytest.approx(v1.p_value),
    }
    without_random = replace(results, variants=["goag"])
    assert without_random.paired("goag-mj-v1", "barrett", "goag", "random") is None
    assert format_paired_table(without_random, "goag-mj-v1") == ""


def test_resolve_objects_accepts_folder_list_and_file(tmp_path: Path) -> None:
    for name in ("apple", "camera"):
        path = tmp_path / "data" / "contactdb" / name / f"{name}.stl"
        path.parent.mkdir(parents=True)
        trimesh.creation.icosphere(radius=0.03).export(path)
    lst = tmp_path / "set.txt"
    lst.write_text("contactdb/camera\n" + str(OBJECTS / "sphere.obj") + "\n")
    got = resolve_objects(lst, dataset_root=tmp_path / "data")
    assert [(o.source, o.name) for o in got] == [("contactdb", "camera"), ("list", "sphere")]
    assert [o.name for o in resolve_objects(tmp_path / "data")] == ["apple", "camera"]
    assert resolve_objects(OBJECTS / "box.obj")[0].name == "box"
    assert len(resolve_objects(Path("objects/demo.txt"))) >= 3  # relative to the repository too
    with pytest.raises(GoagError, match="no such folder or file"):
        resolve_objects(tmp_path / "nothing")


def _one_sphere(out: Path, **changes: Any) -> BenchmarkCommand:
    """A run of 2 Allegro grasps of the sphere, in this process, with ``changes``."""
    torch.set_num_threads(1)
    base = dict(grippers=("allegro",), objects=OBJECTS / "sphere.obj", grasps=2, batch_size=None)
    return replace(BenchmarkCommand(), **{**base, "workers": 1, "out": out, "progress": False, **changes})


def test_planner_settings_are_nested_flags_and_name_mistakes(capsys: pytest.CaptureFixture[str]) -> None:
    args = ["--planner.optimizer.penetration-margin", "0.001", "--planner.tau", "0.7", "planner.closing:none"]
    cmd = settings_from_args(BenchmarkCommand, args, prog="goag benchmark")
    cfg = cmd.planner
    assert cfg.optimizer.penetration_margin == 0.001 and cfg.tau == 0.7 and cfg.closing is None
    assert cfg.optimizer.lr == OptimizeConfig().lr and cmd.grasps == BenchmarkCommand().grasps
    for bad, message in {
        "--planner.optimizer.penetration-margn": "did you mean --planner.optimizer.penetration-margin?",
        "--planner.optimizer.penetration-margin": "penetration_margin must be >= 0",
    }.items():
        with pytest.raises(SystemExit) as done:
            settings_from_args(BenchmarkCommand, [bad, "-1"], prog="goag benchmark")
        err = capsys.readouterr().err.strip()
        assert done.value.code == 2 and len(err.splitlines()) == 1 and message in err, err


def test_benchmark_end_to_end(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """One run, three protocols (the default): planned once, one block per protocol in every report."""
    torch.set_num_threads(1)
    broken = tmp_path / "broken.obj"
    broken.write_text("this is not a mesh\n")
    lst = tmp_path / "set.txt"
    lst.write_text(f"{OBJECTS / 'sphere.obj'}\nbroken.obj\n")
    out = tmp_path / "bench"
    calls: list[tuple[str, int, int]] = []
    plan = GraspPlanner.plan

    def counting_plan(self: GraspPlanner, obj, num_grasps: int = 100, seed: int = 0, **kwargs):  # type: ignore[no-untyped-def]
        # The benchmark prepares each object once and plans its batches on the prepared object.
        calls.append((obj.obj.name if isinstance(obj, PreparedObject) else obj.name, num_grasps, seed))
        return plan(self, obj, num_grasps, seed=seed, **kwargs)

    monkeypatch.setattr(GraspPlanner, "plan", counting_plan)

    cmd = replace(
        BenchmarkCommand(),
        grippers=("allegro", "barrett"),
        objects=lst,
        grasps=3,
        batch_size=2,
        variants=("no-fc", "random"),
        workers=1,
        out=out,
        progress=False,
        planner=PlannerConfig(optimizer=OptimizeConfig(iterations=20)),
    )
    assert cmd.protocols == PROTOCOL_NAMES
    results = run_benchmark_command(
        cmd, planner_factory=untrained_allegro, argv=["goag", "benchmark", "(test)"]
    )
    # Planned once: one warm-up call, then 2 batches (2 + 1 grasps) per variant, whatever the protocols.
    assert len(calls) == 1 + 2 * 2 and sorted(n for _, n, _ in calls[1:]) == [1, 1, 2, 2]
    assert tuple(p.name for p in results.protocols) == PROTOCOL_NAMES
    printed = capsys.readouterr().out
    assert all(f"{p} (MuJoCo)" in printed for p in PROTOCOL_NAMES)
    assert printed.index("== goag-mj-v1 ==") < printed.index("== goag-mj-close ==")
    assert printed.index("== goag-mj-close ==") < printed.index("== goag-mj-real ==")
    assert printed.count("ours, MuJoCo protocol") == 3 and "GOAG w/o FC" in printed
    assert "planner changes: optimizer.iterations=20" in printed
    assert "skipped gripper barrett" in printed and "skipped object broken" in printed
    assert "McNemar" not in printed  # no paired table without the goag variant
    assert results.grippers == ["allegro"] and "barrett" in results.skipped_grippers

    with open(out / "grasps.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 3 * 2 * 3  # protocols x variants x grasps
    assert list(rows[0])[: len(GRASP_COLUMNS)] == list(GRASP_COLUMNS) and GRASP_COLUMNS[0] == "protocol"
    assert list(rows[0])[len(GRASP_COLUMNS) :] == [
        f"displacement_{d}_m" for d in ("+x", "+y", "+z", "-x", "-y", "-z")
    ]
    assert [r["protocol"] for r in rows] == [p for p in PROTOCOL_NAMES for _ in range(6)]
    assert all(float(r["max_rotation_rad"]) >= 0 and r["error"] == "" for r in rows)
    assert {r["object"] for r in rows} == {"sphere"} and {r["variant"] for r in rows} == {"no-fc", "random"}
    for protocol in PROTOCOL_NAMES:
        mine = [r for r in rows if r["protocol"] == protocol]
        assert sorted((r["variant"], int(r["grasp"])) for r in mine) == [
            (v, i) for v in ("no-fc", "random") for i in range(3)
        ]
    # The same grasps under both protocols: the planner's numbers of each grasp are equal.
    by_protocol = {
        p: [
            (r["variant"], r["grasp"], r["planner_penetration_m"], r["energy_total"])
            for r in rows
            if r["protocol"] == p
        ]
        for p in PROTOCOL_NAMES
    }
    assert by_protocol["goag-mj-v1"] == by_protocol["goag-mj-close"] == by_protocol["goag-mj-real"]
    with open(out / "objects.csv") as f:
        cells = list(csv.DictReader(f))
    assert list(cells[0]) == list(OBJECT_COLUMNS) and OBJECT_COLUMNS[0] == "protocol"
    assert [(c["protocol"], c["variant"]) for c in cells] == [
        (p, v) for p in PROTOCOL_NAMES for v in ("no-fc", "random")
    ]
    assert {c["sim_errors"] for c in cells} == {"0"}
    assert cells[0]["plan_wall_s"] == cells[2]["plan_wall_s"]  # one planning, reported in both blocks

    report = json.loads((out / "results.json").read_text())
    assert report["schema"] == "goag-benchmark/2"
    assert tuple(report["protocols"]) == PROTOCOL_NAMES
    assert report["variants"] == ["no-fc", "random"] and report["grippers"] == ["allegro"]
    for name, block in report["protocols"].items():
        assert block["name"] == name and block["description"].startswith(f"{name} (MuJoCo)")
        assert block["constants"]["name"] == name and block["paired_goag_vs_random"] is None
        allegro = block["variants"]["no-fc"]["grippers"]["allegro"]
        assert 0.0 <= allegro["strict_success_rate"] <= allegro["success_rate"] <= 1.0
        assert allegro["num_grasps"] == 3 and allegro["seconds_per_grasp"] > 0 and allegro["num_errors"] == 0
        lo, hi = allegro["strict_success_ci95"]
        assert lo <= allegro["strict_success_rate"] <= hi
        overall = block["variants"]["no-fc"]["overall"]["strict_success_rate"]
        assert overall == allegro["strict_success_rate"]
        strict = [
            r["strict_success"] == "1" for r in rows if r["protocol"] == name and r["variant"] == "no-fc"
        ]
        assert allegro["strict_success_rate"] == pytest.approx(sum(strict) / 3)
    v1, close, real = (report["protocols"][p]["constants"] for p in PROTOCOL_NAMES)
    assert v1["strict_penetration"] == 0.005 and (v1["close_outer"], close["close_outer"]) == (0.0, 0.25)
    assert (v1["max_rotation"], real["friction"], real["max_rotation"]) == (
        None,
        0.6,
        pytest.approx(0.2618, abs=1e-4),
    )
    assert "barrett" in report["skipped_grippers"] and "broken" in report["failed_objects"]
    assert report["command"] == ["goag", "benchmark", "(test)"] and "revision" in report["git"]
    assert report["hardware"]["planner_devices"] == {"allegro": "cpu"}
    assert report["config"]["planner"] == ["optimizer.iterations=20"]
    assert tuple(report["config"]["protocols"]) == PROTOCOL_NAMES
    # The report names the weights its numbers belong to.
    assert report["config"]["weights"]["allegro"]["folder"].endswith("weights")

    md = (out / "results.md").read_text()
    ours = md[: md.index("## Paper (Isaac Gym, MultiDex)")]
    assert (
        "protocols `goag-mj-v1`, `goag-mj-close`, `goag-mj-real`" in md and ours.count("| GOAG w/o FC |") == 3
    )
    v1_at, close_at = md.index("## Results: `goag-mj-v1`"), md.index("## Results: `goag-mj-close`")
    assert v1_at < md.index("### Per object: `goag-mj-v1`") < close_at
    assert close_at < md.index("### Per object: `goag-mj-close`") < md.index("## Results: `goag-mj-real`")
    assert md.index("### Per object: `goag-mj-real`") < md.index("## Paper (Isaac Gym, MultiDex)")
    assert "paired" not in md
    assert "- weights, allegro: `" in md
    assert (out / "success.png").read_bytes()[:4] == b"\x89PNG"
    assert (out / "grasps" / "allegro" / "no-fc" / "sphere.npz").is_file()


def test_paired_table_in_every_report(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """goag and random both run: the paired table is printed and in results.md and results.json,
    its counts those of grasps.csv."""
    cmd = _one_sphere(
        tmp_path, variants=("goag", "random"), protocols=("goag-mj-v1",), planner=PlannerConfig(max_tries=1)
    )
    results = run_benchmark_command(cmd, planner_factory=untrained_allegro, argv=["goag", "benchmark"])
    with open(tmp_path / "grasps.csv") as f:
        rows = list(csv.DictReader(f))
    strict = {(r["variant"], r["grasp"]): r["strict_success"] == "1" for r in rows}
    only_goag = sum(strict[("goag", i)] and not strict[("random", i)] for i in ("0", "1"))
    only_random = sum(strict[("random", i)] and not strict[("goag", i)] for i in ("0", "1"))
    block = json.loads((tmp_path / "results.json").read_text())["protocols"]["goag-mj-v1"]
    paired = block["paired_goag_vs_random"]["allegro"]
    assert (paired["pairs"], paired["only_goag"], paired["only_random"]) == (2, only_goag, only_random)
    md = (tmp_path / "results.md").read_text()
    assert "### GOAG against random contacts, paired: `goag-mj-v1`" in md
    assert "| allegro | 2 | " in md and "McNemar" in md
    assert format_paired_table(results, "goag-mj-v1") in capsys.readouterr().out


def test_simulator_errors_are_counted_not_raised(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """A MuJoCo FatalError in every grasp's run: the benchmark ends normally, every grasp fails with
    its error in grasps.csv, and the tables and JSON count them."""
    from goag.eval.sim import physics

    def step(m, d, nstep=1):  # type: ignore[no-untyped-def]
        raise physics.mujoco.FatalError("mj_makeFrame: xaxis of contact frame undefined")

    monkeypatch.setattr(physics.mujoco, "mj_step", step)
    cmd = _one_sphere(tmp_path, variants=("no-fc",), protocols=("goag-mj-close",))
    results = run_benchmark_command(cmd, planner_factory=untrained_allegro, argv=["goag", "benchmark"])
    printed = capsys.readouterr().out
    assert "Traceback" not in printed
    assert "simulator errors (counted as failures): GOAG w/o FC allegro 2" in printed
    assert results.summary("goag-mj-close", "no-fc", "allegro").num_errors == 2
    with open(tmp_path / "grasps.csv") as f:
        rows = list(csv.DictReader(f))
    assert [r["error"] for r in rows] == ["FatalError: mj_makeFrame: xaxis of contact frame undefined"] * 2
    assert all(r["success"] == "0" and r["stable"] == "0" for r in rows)
    with open(tmp_path / "objects.csv") as f:
        assert [c["sim_errors"] for c in csv.DictReader(f)] == ["2"]
    block = json.loads((tmp_path / "results.json").read_text())["protocols"]["goag-mj-close"]
    assert block["variants"]["no-fc"]["grippers"]["allegro"]["num_errors"] == 2
    assert "| sphere | 0.0 (0.0) |" in (tmp_path / "results.md").read_text()


def test_crossed_fingers_are_counted_from_the_simulators_self_penetration(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """grasps.csv carries MuJoCo's link-link penetration at the planned grasp, and objects.csv and
    the JSON count the grasps above 2 mm."""
    from goag.eval.sim import physics

    depths = iter([0.003, 0.001])
    original = physics.GraspSimulator.hand_self_contacts
    calls: list[float] = []

    def contacts(self):  # type: ignore[no-untyped-def]
        original(self)
        calls.append(next(depths, 0.0))
        return np.array([-calls[-1]])

    monkeypatch.setattr(physics.GraspSimulator, "hand_self_contacts", contacts)
    cmd = _one_sphere(tmp_path, variants=("no-fc",), protocols=("goag-mj-v1",))
    results = run_benchmark_command(cmd, planner_factory=untrained_allegro, argv=["goag", "benchmark"])
    assert results.summary("goag-mj-v1", "no-fc", "allegro").num_crossed == 1
    with open(tmp_path / "grasps.csv") as f:
        rows = list(csv.DictReader(f))
    assert [float(r["initial_self_penetration_m"]) for r in rows] == pytest.approx([0.003, 0.001])
    with open(tmp_path / "objects.csv") as f:
        assert [c["crossed_fingers"] for c in csv.DictReader(f)] == ["1"]
    block = json.loads((tmp_path / "results.json").read_text())["protocols"]["goag-mj-v1"]
    assert block["variants"]["no-fc"]["grippers"]["allegro"]["num_crossed"] == 1


def test_grasp_types_are_parsed_and_an_unknown_one_names_the_grippers_types(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, tiny_hand_folder: Path
) -> None:
    assert settings_from_args(BenchmarkCommand, []).grasp_types == ()
    assert settings_from_args(BenchmarkCommand, ["--grasp-types", "c1", "f34"]).grasp_types == ("c1", "f34")
    assert settings_from_args(BenchmarkCommand, ["--grasp-types", "all"]).grasp_types == ("all",)
    cmd = settings_from_args(BenchmarkCommand, ["--conformity.touch", "0.003"])
    assert cmd.conformity.touch == 0.003 and cmd.conformity.beta == 0.2
    from goag.eval import benchmark

    monkeypatch.setattr(benchmark, "available_grippers", lambda: ["tiny_hand"])
    hand = Gripper.load(tiny_hand_folder)
    cmd = _one_sphere(tmp_path, grippers=("tiny_hand",), grasp_types=("c1", "f99"))
    with pytest.raises(
        GoagError, match=r"unknown grasp type\(s\) f99 for tiny_hand; its types are c1, c6, f27"
    ) as e:
        run_benchmark_command(cmd, planner_factory=lambda _: typed_tiny_planner(hand))
    assert "\n" not in str(e.value)


def test_typed_benchmark_end_to_end(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
    tiny_hand_folder: Path,
) -> None:
    """Two types x two grasps x GOAG and random on the tiny hand under goag-mj-close: its per-type
    closing runs too, grasps.csv carries the type columns, and the per-type tables of every report
    are those of grasps.csv."""
    from goag.eval import benchmark

    monkeypatch.setattr(benchmark, "available_grippers", lambda: ["tiny_hand"])
    hand = Gripper.load(tiny_hand_folder)
    cmd = _one_sphere(
        tmp_path,
        grippers=("tiny_hand",),
        variants=("goag", "random"),
        protocols=("goag-mj-close",),
        grasp_types=("c1", "f34"),
    )
    results = run_benchmark_command(
        cmd, planner_factory=lambda _: typed_tiny_planner(hand), argv=["goag", "benchmark", "(test)"]
    )
    protocols = ("goag-mj-close", "goag-mj-close-type")
    assert tuple(p.name for p in results.protocols) == protocols
    type_names = default_taxonomy(hand).grasp_type_names
    assert results.grasp_types == {"tiny_hand": ["c1", "f34"]}

    with open(tmp_path / "grasps.csv") as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0])[: len(GRASP_COLUMNS) + 4] == [*GRASP_COLUMNS, *TYPE_COLUMNS]
    assert len(rows) == 2 * 2 * 2 * 2  # protocols x variants x types x grasps
    keys = sorted((r["protocol"], r["variant"], r["grasp_type"], r["grasp"]) for r in rows)
    assert keys == sorted(
        (p, v, t, i) for p in protocols for v in ("goag", "random") for t in ("c1", "f34") for i in "01"
    )
    for r in rows:
        assert 0.0 <= float(r["tversky"]) <= 1.0 and r["conforms"] == str(int(float(r["tversky"]) >= 0.5))
        assert r["reached_type"] in {"", *type_names}
    # The same planned grasps (and so the same conformity) under both protocols.
    planned = {
        p: sorted(
            (
                r["variant"],
                r["grasp_type"],
                r["grasp"],
                r["planner_penetration_m"],
                r["tversky"],
                r["reached_type"],
            )
            for r in rows
            if r["protocol"] == p
        )
        for p in protocols
    }
    assert planned["goag-mj-close"] == planned["goag-mj-close-type"]

    report = json.loads((tmp_path / "results.json").read_text())
    assert report["grasp_types"] == {"tiny_hand": ["c1", "f34"]} and report["conformity"]["beta"] == 0.2
    md = (tmp_path / "results.md").read_text()
    printed = capsys.readouterr().out
    for p in protocols:
        block = report["protocols"][p]["grasp_types"]["tiny_hand"]
        assert f"### Per grasp type: `{p}`" in md and f"protocol {p}, per grasp type" in printed
        for t in ("c1", "f34"):
            mine = {
                v: [r for r in rows if (r["protocol"], r["variant"], r["grasp_type"]) == (p, v, t)]
                for v in ("goag", "random")
            }
            for v, own in mine.items():
                x = block[t]["variants"][v]
                strict = [r for r in own if r["strict_success"] == "1"]
                assert x["num_grasps"] == 2
                assert x["strict_success_rate"] == pytest.approx(len(strict) / 2)
                assert x["conforming_rate"] == pytest.approx(sum(r["conforms"] == "1" for r in own) / 2)
                if strict:
                    share = sum(r["conforms"] == "1" for r in strict) / len(strict)
                    assert x["conforming_success_rate"] == pytest.approx(share)
                else:
                    assert x["conforming_success_rate"] is None
                assert x["reached_types"] == Counter(r["reached_type"] or "none" for r in own)
            held = {v: {r["grasp"]: r["strict_success"] == "1" for r in own} for v, own in mine.items()}
            paired = block[t]["paired_goag_vs_random"]
            assert paired["pairs"] == 2
            assert paired["only_goag"] == sum(held["goag"][i] and not held["random"][i] for i in "01")
            assert paired["only_random"] == sum(held["random"][i] and not held["goag"][i] for i in "01")
            table = md[md.index(f"### Per grasp type: `{p}`") :].splitlines()
            row = next(line for line in table if line.startswith(f"| tiny_hand | {t} | 2/2 |"))
            cells = [c.strip() for c in row.strip("|").split("|")]
            rates = [
                f"{100 * block[t]['variants'][v]['strict_success_rate']:.1f}" for v in ("goag", "random")
            ]
            assert [c.split()[0] for c in cells[3:5]] == rates
            assert cells[5:7] == [str(paired["only_goag"]), str(paired["only_random"])]
    assert "## Grasp types reached (the planned grasps)" in md and "reached types" in printed
    # Table II pools the types: 4 grasps per variant and object.
    with open(tmp_path / "objects.csv") as f:
        assert [(c["protocol"], c["variant"], c["grasps"]) for c in csv.DictReader(f)] == [
            (p, v, "4") for p in protocols for v in ("goag", "random")
        ]
    saved = Grasps.load(tmp_path / "grasps" / "tiny_hand" / "random" / "f34" / "sphere.npz")
    assert saved.grasp_type == "f34" and len(saved) == 2
