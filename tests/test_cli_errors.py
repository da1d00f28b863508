"""Bad input through the real ``goag`` CLI and ``launch_workbench.py``: exit status 2, one line on
stderr (``error: ...``) that names the input and what was expected, no traceback, and nothing
planned or written.

Every command runs in its own Python process, three at a time in a module fixture (most of each
one's time is importing torch and the rest). The corrupt OBJ goes through ``goag plan`` and the
garbage one through the launcher; the other choice fields and OBJ faults are tested on the library
(tests/test_planner.py, tests/test_objects.py).
"""

from __future__ import annotations

import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from goag.cli import main

REPO = Path(__file__).resolve().parent.parent
GOAG = [sys.executable, "-m", "goag.cli"]
LAUNCHER = [sys.executable, str(REPO / "launch_workbench.py"), "--port", "8397"]
TIMEOUT_S = 120
"""Per command; a case that does not fail early (plans, or serves the workbench) runs into it."""
CORRUPT_OBJ = "v 0 0 0\nv 0.05 0 0\nv 0 0.05 0\nf 1 2 9\n"
"""A face that refers to vertex 9 of 3 (line 4)."""


def _plan(tmp: Path, *extra: str, obj: str = "mug") -> list[str]:
    return [*GOAG, "plan", "--gripper", "allegro", "--object", obj, "--out", str(tmp / "g.npz"), *extra]


def _cases(tmp: Path) -> dict[str, tuple[list[str], list[str]]]:
    """Name → (command, the parts its error message must contain), with the input files in ``tmp``
    (written by `_write_inputs`)."""
    corrupt, garbage = tmp / "corrupt.obj", tmp / "garbage.obj"
    missing_dir = tmp / "no_such_dir" / "x.npz"
    return {
        "num_zero": (_plan(tmp, "--num", "0"), ["--num must be >= 1", "got 0"]),
        "num_negative": (_plan(tmp, "--num", "-5"), ["--num must be >= 1", "got -5"]),
        "planner_type": (
            _plan(tmp, "--planner.tau", "banana"),
            ["--planner.tau: expected FLOAT", "'banana'"],
        ),
        "planner_range": (_plan(tmp, "--planner.tau", "-1"), ["tau must be in [0, 1]", "got -1.0"]),
        "planner_unknown": (
            _plan(tmp, "--planner.optimizer.iters", "4"),
            ["--planner.optimizer.iters", "did you mean --planner.optimizer.iterations?"],
        ),
        "planner_choice": (
            _plan(tmp, "--planner.contact-source", "randm"),
            ["contact_source must be one of 'cvae', 'random'", "got 'randm'"],
        ),
        "demo_typo": (
            _plan(tmp, obj="mugg"),
            ["'mugg'", "no demo object or file of that name", "did you mean 'mug'", "sphere, box"],
        ),
        "corrupt_obj": (
            _plan(tmp, obj=str(corrupt)),
            [f"{corrupt} line 4: face refers to vertex 9, but only 3 vertices are defined"],
        ),
        "out_folder": (
            [*_plan(tmp)[:-2], "--out", str(missing_dir)],
            [f"--out {missing_dir}", f"the folder {missing_dir.parent} does not exist"],
        ),
        "device_choice": (
            _plan(tmp, "--device", "gpu"),
            ["--device 'gpu'", "expected one of auto, cpu, cuda, cuda:N"],
        ),
        "device_cuda_without_cuda": (
            _plan(tmp, "--device", "cuda"),
            ["--device cuda: CUDA is not available"],
        ),
        "dataset_grasps": (
            [*GOAG, "dataset", "--grasps", "0", "--out", str(tmp / "ds")],
            ["--grasps must be >= 1, got 0"],
        ),
        "dataset_grasp_type": (
            [
                *GOAG,
                "dataset",
                "--grasp-type",
                "f99",
                "--objects",
                "objects/sphere.obj",
                "--out",
                str(tmp / "ds"),
            ],
            ["--grasp-type f99: not a type of allegro's planner", "c1, c6"],
        ),
        "gripper_check_unknown": (
            [*GOAG, "gripper", "check", "nosuch"],
            ["unknown gripper 'nosuch'", "available: allegro, barrett", "or give a .urdf file"],
        ),
        "workbench_missing_file": (
            [*LAUNCHER, "--object", "/no/such/file.obj"],
            ["/no/such/file.obj: no such file (it does not exist)", "expected an existing mesh"],
        ),
        "workbench_planner": (
            [*LAUNCHER, "--planner.optimizer.iterations", "-3"],
            ["OptimizeConfig: iterations must be >= 0, got -3"],
        ),
        "workbench_garbage_obj": (
            [*LAUNCHER, "--object", str(garbage)],
            [f"{garbage} line 1: expected a Wavefront OBJ statement", "got 'this is not a mesh'"],
        ),
    }


def _write_inputs(tmp: Path) -> None:
    (tmp / "corrupt.obj").write_text(CORRUPT_OBJ)
    (tmp / "garbage.obj").write_text("this is not a mesh\n")


def _run(command: list[str]) -> subprocess.CompletedProcess[str]:
    # No case needs a GPU; hiding it makes `--device cuda` fail as on a CPU-only torch.
    env = {**os.environ, "OMP_NUM_THREADS": "1", "CUDA_VISIBLE_DEVICES": ""}
    try:
        return subprocess.run(command, capture_output=True, text=True, cwd=REPO, env=env, timeout=TIMEOUT_S)
    except subprocess.TimeoutExpired as timeout:  # only this case fails
        return subprocess.CompletedProcess(command, -1, str(timeout.stdout), f"timed out: {timeout}")


@pytest.fixture(scope="module")
def runs(
    tmp_path_factory: pytest.TempPathFactory,
) -> dict[str, tuple[subprocess.CompletedProcess[str], Path]]:
    tmp = tmp_path_factory.mktemp("cli_errors")
    _write_inputs(tmp)
    cases = _cases(tmp)
    commands = {name: command for name, (command, _) in cases.items()}
    with ThreadPoolExecutor(max_workers=3) as pool:
        done = dict(zip(commands, pool.map(_run, commands.values()), strict=True))
    return {name: (run, tmp) for name, run in done.items()}


CASES = tuple(_cases(Path("unused")))


@pytest.mark.parametrize("case", CASES)
def test_bad_input_exits_2_with_one_line_naming_it(case: str, runs) -> None:
    run, tmp = runs[case]
    _, expected = _cases(tmp)[case]
    assert "Traceback" not in run.stderr, run.stderr[-3000:]
    assert run.returncode == 2, (run.returncode, run.stderr[-3000:])
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), run.stderr
    for part in expected:
        assert part in lines[0], (part, lines[0])
    assert "saved" not in run.stdout and not (tmp / "g.npz").exists()  # nothing was planned
    assert not (tmp / "no_such_dir").exists()


def test_gripper_list_reports_the_shipped_weights(capsys: pytest.CaptureFixture[str]) -> None:
    main(["gripper", "list"])
    rows = {line.split()[0]: line for line in capsys.readouterr().out.splitlines()[1:] if line.strip()}
    for name in ("allegro", "barrett", "shadow"):  # grippers/<name>/weights/, typed or not
        assert rows[name].endswith(("cvae, links_mapper", "cvae (typed), links_mapper")), rows[name]


def test_plan_help_names_each_flag_once(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as done:
        main(["plan", "--help"])
    assert done.value.code == 0
    text = capsys.readouterr().out
    assert "--planner.no-force-closure" in text and "--planner.force-closure" not in text
    assert "no-no-" not in text and "--planner.optimizer.iterations" in text
