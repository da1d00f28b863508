"""`goag plan`: plans and saves, takes the benchmark's --planner.* settings, names a bad one."""

from __future__ import annotations

import pytest

from goag.cli import main
from goag.models.checkpoint import default_weights
from goag.plan.grasps import Grasps

pytestmark = pytest.mark.skipif(
    not default_weights("allegro")["cvae"].with_suffix(".safetensors").is_file(), reason="no shipped weights"
)


def test_plan_saves_grasps_with_planner_settings(tmp_path, capsys):
    out = tmp_path / "grasps.npz"
    args = ["plan", "--object", "sphere", "--num", "3", "--out", str(out), "--device", "cpu"]
    main([*args, "--planner.max-tries", "1", "--planner.optimizer.iterations", "4", "planner.closing:none"])
    grasps = Grasps.load(out)
    assert grasps.q.shape == (3, 16) and grasps.object_name == "sphere"
    assert (grasps.force_closure_tries == 1).all()  # --planner.max-tries 1 took effect
    assert "saved" in capsys.readouterr().out


def test_plan_names_an_unknown_planner_setting(tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(
            ["plan", "--object", "sphere", "--out", str(tmp_path / "g.npz"), "--planner.optimizer.iters", "4"]
        )
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert "--planner.optimizer.iters 4" in err and "did you mean --planner.optimizer.iterations?" in err
    assert not (tmp_path / "g.npz").exists()
