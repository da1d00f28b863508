"""The benchmark: Table II formatting on hand-made results, and a tiny run end to end with an
untrained planner (no weights needed)."""

from __future__ import annotations

import csv
import json
import math
from dataclasses import replace
from pathlib import Path

import pytest
import torch
import trimesh
import tyro

from goag.benchmark import (
    GRASP_COLUMNS,
    OBJECT_COLUMNS,
    BenchmarkCommand,
    BenchmarkResults,
    CellResult,
    format_object_table,
    format_paper_reference,
    format_table_ii,
    planner_changes,
    resolve_objects,
    results_json,
    run_benchmark_command,
    wilson_interval,
)
from goag.errors import GoagError
from goag.gripper import GRIPPERS_ROOT, Gripper
from goag.metrics import Diversity
from goag.models.cvae import CVAE, CVAEConfig
from goag.models.links_mapper import LinksMapper, LinksMapperConfig
from goag.object_field import ObjectFieldConfig
from goag.optimize import OptimizeConfig
from goag.planner import GraspPlanner, PlannerConfig
from goag.sim import GOAG_MJ_V1
from goag.workspace import Workspace

OBJECTS = GRIPPERS_ROOT.parent / "objects"


def _cell(
    gripper: str, variant: str, obj: str, n: int, ok: float, strict: float, t: float, d: float
) -> CellResult:
    return CellResult(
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
        grippers=["barrett", "allegro"], variants=["goag", "random"], protocol=GOAG_MJ_V1, cells=cells
    )


def test_summary_pools_objects(hand_made: BenchmarkResults) -> None:
    s = hand_made.summary("goag", "barrett")
    assert s.num_grasps == 40 and s.num_objects == 2
    assert s.success_rate == pytest.approx((0.8 * 10 + 0.6 * 30) / 40)
    assert s.strict_success_rate == pytest.approx((0.5 * 10 + 0.3 * 30) / 40)
    assert s.seconds_per_grasp == pytest.approx(6.0 / 40)
    assert s.diversity.T_m == pytest.approx(0.03)  # mean over objects
    o = hand_made.overall("goag")
    assert o["strict_success_rate"] == pytest.approx((0.35 + 0.9) / 2)  # mean over grippers
    assert o["diversity"].R_rad == pytest.approx((0.3 + 0.5) / 2)
    assert (
        hand_made.summary("random", "barrett").diversity.T_m
        != hand_made.summary("random", "barrett").diversity.T_m
    )


def test_table_ii_layout(hand_made: BenchmarkResults) -> None:
    text = format_table_ii(hand_made)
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
    md = format_table_ii(hand_made, markdown=True)
    assert md.startswith("| method | Barrett % | Allegro % | Avg. % | Barrett s/grasp |")
    assert "| GOAG | 35.0 (65.0) | 90.0 (100.0) | 62.5 (82.5) |" in md
    assert "93.20" not in md and "Isaac" not in md  # the paper's numbers never mix into ours


def test_object_table_and_paper_block(hand_made: BenchmarkResults) -> None:
    text = format_object_table(hand_made)
    row = next(line for line in text.splitlines() if line.startswith("barrett") and " box " in line)
    assert "30.0 (60.0)" in row and "0.0 (0.0)" in row
    paper = format_paper_reference()
    assert "| GOAG | 87.40 | 93.20 | 77.90 | 86.93 | 0.18 / 0.19 / 0.20 |" in paper
    assert "DRO-Grasp" in paper and "GenDexGrasp" in paper


def test_json_has_rates_and_reference_apart(hand_made: BenchmarkResults) -> None:
    report = results_json(hand_made, argv=["goag", "benchmark"])
    allegro = report["variants"]["goag"]["grippers"]["allegro"]
    assert allegro["success_rate"] == 1.0 and allegro["strict_success_rate"] == 0.9
    assert report["variants"]["random"]["grippers"]["barrett"]["diversity"]["T_m"] is None  # NaN -> null
    assert report["protocol"]["name"] == "goag-mj-v1" and "2 cm" in report["protocol"]["description"]
    assert report["paper_reference_isaac_gym_multidex"]["GOAG"]["success_percent"]["allegro"] == 93.20
    json.dumps(report, allow_nan=False)


def test_wilson_interval() -> None:
    lo, hi = wilson_interval(0.5, 100)
    assert lo == pytest.approx(0.4038, abs=1e-4) and hi == pytest.approx(0.5962, abs=1e-4)
    assert wilson_interval(0.0, 20)[0] == 0.0 and 0.1 < wilson_interval(0.0, 20)[1] < 0.2
    assert all(math.isnan(x) for x in wilson_interval(0.5, 0))


def test_cli_parses_the_documented_flags() -> None:
    cmd = tyro.cli(
        BenchmarkCommand,
        args=[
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
    assert (cmd.grasps, cmd.workers, cmd.protocol) == (3, 1, "goag-mj-v1")
    assert cmd.objects == OBJECTS / "demo.txt"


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


def _untrained_factory(name: str) -> GraspPlanner:
    if name != "allegro":
        raise GoagError(f"no trained weights for gripper '{name}'")
    gripper = Gripper.from_name(name)
    torch.manual_seed(0)
    cfg = PlannerConfig(
        optimizer=OptimizeConfig(iterations=5),
        object_field=ObjectFieldConfig(fine_spacing=0.01, coarse_spacing=0.04),
    )
    return GraspPlanner(
        gripper,
        Workspace.for_gripper(gripper),
        CVAE(CVAEConfig()),
        LinksMapper(LinksMapperConfig(num_links=len(gripper.link_names), point_features=1)),
        cfg,
    )


def test_planner_changes_set_nested_fields_and_name_mistakes() -> None:
    cmd = tyro.cli(
        BenchmarkCommand,
        args=[
            "--planner",
            "optimizer.penetration_margin=0.001",
            "optimizer.penetration_points=collision",
            "tau=0.7",
        ],
    )
    cfg = planner_changes(cmd.planner, PlannerConfig())
    assert cfg.optimizer.penetration_margin == 0.001 and cfg.optimizer.penetration_points == "collision"
    assert cfg.tau == 0.7 and cfg.optimizer.lr == OptimizeConfig().lr
    with pytest.raises(GoagError, match="no field 'penetration_margn'.*penetration_margin"):
        planner_changes(["optimizer.penetration_margn=0.001"], PlannerConfig())
    with pytest.raises(GoagError, match="'tau' is not a settings section"):
        planner_changes(["tau.x=1"], PlannerConfig())
    with pytest.raises(GoagError, match="penetration_margin must be >= 0"):
        planner_changes(["optimizer.penetration_margin=-1"], PlannerConfig())
    with pytest.raises(GoagError, match="expects field=value"):
        planner_changes(["optimizer.lr"], PlannerConfig())


def test_benchmark_end_to_end(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    torch.set_num_threads(1)
    broken = tmp_path / "broken.obj"
    broken.write_text("this is not a mesh\n")
    lst = tmp_path / "set.txt"
    lst.write_text(f"{OBJECTS / 'sphere.obj'}\nbroken.obj\n")
    out = tmp_path / "bench"
    cmd = replace(
        BenchmarkCommand(),
        grippers=("allegro", "barrett"),
        objects=lst,
        grasps=3,
        batch_size=2,
        variants=("no-fc",),
        workers=1,
        out=out,
        progress=False,
        planner=("optimizer.iterations=20",),
    )
    results = run_benchmark_command(
        cmd, planner_factory=_untrained_factory, argv=["goag", "benchmark", "(test)"]
    )
    printed = capsys.readouterr().out
    assert "goag-mj-v1 (MuJoCo)" in printed and "GOAG w/o FC" in printed
    assert "planner changes: optimizer.iterations=20" in printed
    assert "skipped gripper barrett" in printed and "skipped object broken" in printed
    assert results.grippers == ["allegro"] and "barrett" in results.skipped_grippers

    with open(out / "grasps.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 3
    assert list(rows[0])[: len(GRASP_COLUMNS)] == list(GRASP_COLUMNS)
    assert list(rows[0])[len(GRASP_COLUMNS) :] == [
        f"displacement_{d}_m" for d in ("+x", "+y", "+z", "-x", "-y", "-z")
    ]
    assert {r["object"] for r in rows} == {"sphere"} and {r["variant"] for r in rows} == {"no-fc"}
    assert sorted(int(r["grasp"]) for r in rows) == [0, 1, 2]
    with open(out / "objects.csv") as f:
        cells = list(csv.DictReader(f))
    assert len(cells) == 1 and list(cells[0]) == list(OBJECT_COLUMNS)

    report = json.loads((out / "results.json").read_text())
    allegro = report["variants"]["no-fc"]["grippers"]["allegro"]
    assert 0.0 <= allegro["strict_success_rate"] <= allegro["success_rate"] <= 1.0
    assert allegro["num_grasps"] == 3 and allegro["seconds_per_grasp"] > 0
    lo, hi = allegro["strict_success_ci95"]
    assert lo <= allegro["strict_success_rate"] <= hi
    assert report["variants"]["no-fc"]["overall"]["strict_success_rate"] == allegro["strict_success_rate"]
    assert report["protocol"]["constants"]["strict_penetration"] == 0.005
    assert "barrett" in report["skipped_grippers"] and "broken" in report["failed_objects"]
    assert report["command"] == ["goag", "benchmark", "(test)"] and "revision" in report["git"]
    assert report["hardware"]["planner_devices"] == {"allegro": "cpu"}
    assert report["config"]["planner"] == ["optimizer.iterations=20"]

    md = (out / "results.md").read_text()
    assert "protocol `goag-mj-v1`" in md and "| GOAG w/o FC |" in md
    assert md.index("## Paper (Isaac Gym, MultiDex)") > md.index("## Per object")
    assert (out / "success.png").read_bytes()[:4] == b"\x89PNG"
    assert (out / "grasps" / "allegro" / "no-fc" / "sphere.npz").is_file()
