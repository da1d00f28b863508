"""``goag plan``: plan grasps of one object with a pretrained gripper and save them (NPZ + JSON)."""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import GoagError
from ..plan.objects import load_object, resolve_object
from ..plan.planner import GraspPlanner, PlannerConfig
from ..settings import check_device, settings_from_args


@dataclass(frozen=True)
class PlanCommand:
    """Plan grasps of one object and save them (NPZ + JSON)."""

    object: Path
    """Mesh or point cloud (OBJ, STL, PLY, OFF, GLB, NPY/NPZ, XYZ), or a demo object name."""
    gripper: str = "allegro"
    """Registered gripper name."""
    num: int = 100
    """Number of grasps."""
    out: Path = Path("grasps.npz")
    """Output file (a ``.json`` with the metadata is written beside it)."""
    seed: int = 0
    """Seed of the palm poses and the latent samples."""
    grasp_type: str | None = None
    """Grasp type of the gripper's taxonomy to plan (``goag gripper check <name>`` lists them, e.g.
    ``f34``); None: the mixture of all types."""
    device: str = "auto"
    """``cpu``, ``cuda`` or ``auto`` (CUDA when present)."""
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    """Planner settings, each a flag as ``goag benchmark`` takes them: ``--planner.tau 0.7
    --planner.optimizer.iterations 300``; ``--planner.no-force-closure`` skips the force-closure
    check (the paper's "w/o FC" ablation) and ``planner.closing:none`` the closing."""


def check_plan_command(cmd: PlanCommand) -> Path:
    """The object file of ``goag plan``, after checking what can be checked before anything is
    loaded: ``--num``, the ``--out`` folder and ``--object`` (a :class:`GoagError` names the first
    bad one; the planner settings checked themselves when the command was built)."""
    if cmd.num < 1:
        raise GoagError(f"--num must be >= 1 (the number of grasps to plan), got {cmd.num}")
    out = cmd.out.with_suffix(".npz")
    if cmd.out.is_dir() or out.is_dir():
        raise GoagError(
            f"--out {cmd.out}: is a folder; expected a file path such as {cmd.out / 'grasps.npz'}"
        )
    if not out.parent.is_dir():
        raise GoagError(
            f"--out {cmd.out}: the folder {out.parent} does not exist; expected the path of a file in an "
            "existing folder (create the folder first)"
        )
    if not os.access(out.parent, os.W_OK):
        raise GoagError(
            f"--out {cmd.out}: the folder {out.parent} is not writable; expected a folder you can write to"
        )
    return resolve_object(cmd.object)


def run_plan_command(cmd: PlanCommand) -> None:
    """Plan the grasps ``cmd`` asks for, save them and print their summary."""
    obj = load_object(check_plan_command(cmd))
    planner = GraspPlanner.from_pretrained(cmd.gripper, cmd.planner, device=cmd.device)
    if cmd.grasp_type is not None and cmd.grasp_type not in planner.grasp_types:
        raise GoagError(
            f"--grasp-type {cmd.grasp_type}: {cmd.gripper} has no such grasp type; expected one of "
            f"{', '.join(planner.grasp_types)}"
        )
    grasps = planner.plan(obj, cmd.num, seed=cmd.seed, grasp_type=cmd.grasp_type)
    grasps.save(cmd.out)
    print(grasps.summary())
    print(f"saved {cmd.out} and {cmd.out.with_suffix('.json')}")


def run(args: list[str]) -> None:
    """``goag plan`` with the arguments after ``plan``."""
    cmd = settings_from_args(PlanCommand, args, prog="goag plan")
    check_device(cmd.device, "--device")
    run_plan_command(cmd)
