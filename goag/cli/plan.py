"""``goag plan``: plan grasps of one object with a pretrained gripper and save them (NPZ + JSON)."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import tyro

from ..errors import GoagError
from ..plan.objects import load_object, resolve_object
from ..plan.planner import GraspPlanner, PlannerConfig, planner_changes
from ..settings import check_device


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
    no_force_closure: bool = False
    """Skip the force-closure check (the paper's "w/o FC" ablation)."""
    device: str = "auto"
    """``cpu``, ``cuda`` or ``auto`` (CUDA when present)."""
    planner: tuple[str, ...] = ()
    """Planner settings changed from the defaults, as ``field=value`` of ``PlannerConfig`` or
    ``optimizer.field=value`` of its ``OptimizeConfig`` (values as Python literals, e.g.
    ``tau=0.7 optimizer.iterations=300``), as ``goag benchmark --planner`` takes them."""


def check_plan_command(cmd: PlanCommand) -> tuple[PlannerConfig, Path]:
    """The planner settings and the object file of ``goag plan``, after checking what can be
    checked before anything is loaded: ``--num``, the ``--out`` folder, ``--planner`` and
    ``--object`` (a :class:`GoagError` names the first bad one)."""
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
    cfg = planner_changes(cmd.planner, PlannerConfig(force_closure=not cmd.no_force_closure))
    return cfg, resolve_object(cmd.object)


def run_plan_command(cmd: PlanCommand) -> None:
    """Plan the grasps ``cmd`` asks for, save them and print their summary."""
    cfg, path = check_plan_command(cmd)
    obj = load_object(path)
    planner = GraspPlanner.from_pretrained(cmd.gripper, cfg, device=cmd.device)
    grasps = planner.plan(obj, cmd.num, seed=cmd.seed)
    grasps.save(cmd.out)
    print(grasps.summary())
    print(f"saved {cmd.out} and {cmd.out.with_suffix('.json')}")


def run(args: list[str]) -> None:
    """``goag plan`` with the arguments after ``plan``."""
    # One flag per boolean: `--no-force-closure` alone, not also `--no-no-force-closure`.
    cmd = tyro.cli(PlanCommand, args=args, prog="goag plan", config=(tyro.conf.FlagCreatePairsOff,))
    check_device(cmd.device, "--device")
    run_plan_command(cmd)
