"""The ``goag`` command line: ``goag <command> --help`` describes each command.

Commands: ``gripper list|check|add``, ``data``, ``train``, ``plan``, ``benchmark``.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, field
from pathlib import Path

import tyro

from .errors import GoagError
from .learn.data import DataConfig
from .learn.recipe import TrainingRecipe
from .settings import check_device


def gripper_list() -> None:
    """List the registered grippers."""
    from .hand.commands import list_grippers

    print(list_grippers())


def gripper_check(gripper: tyro.conf.Positional[str]) -> None:
    """Load a gripper (registered name, gripper folder or URDF path) and print what it holds,
    or every problem found (non-zero exit status on errors)."""
    from .hand.commands import check_gripper

    text, code = check_gripper(gripper)
    print(text)
    raise SystemExit(code)


def gripper_add(
    urdf: tyro.conf.Positional[Path],
    name: str,
    palm_link: str | None = None,
    no_workspace: bool = False,
) -> None:
    """Register a URDF as ``grippers/<name>/`` with a config skeleton, a guessed palm direction,
    a taxonomy template and its workspace; prints what to check and edit next."""
    from .hand.commands import add_gripper

    print(add_gripper(urdf, name, palm_link=palm_link, build_workspace=not no_workspace))


@dataclass(frozen=True)
class DataCommand:
    """Generate an offline training-data cache (sharded, resumable)."""

    gripper: str = "allegro"
    """Registered gripper name."""
    out: Path | None = None
    """Output folder; default: the training data of ``goag train`` (``data/train`` in the
    gripper's work folder under the cache root), replaced when made from other inputs. A folder
    given here that holds data from other inputs is refused."""
    num_configs: int | None = None
    """Joint configurations (each gives grasp types × sets-per-type samples); default: what
    ``goag train`` uses (the gripper's ``train_configs``)."""
    data: DataConfig = field(default_factory=lambda: TrainingRecipe().data)
    """How samples are generated; default: what ``goag train`` uses."""
    seed: int = 0
    """Seed (use another one for validation data)."""


def data(cmd: DataCommand) -> None:
    """Generate an offline training-data cache (sharded, resumable)."""
    from .hand.gripper import Gripper
    from .hand.taxonomy import Taxonomy
    from .hand.workspace import Workspace
    from .learn.data import SampleGenerator, build_cache
    from .learn.recipe import train_configs, work_dir

    g = Gripper.from_name(cmd.gripper)
    ws = Workspace.for_gripper(g)
    gen = SampleGenerator(g, Taxonomy.for_gripper(g), ws.points, cmd.data)
    configs = train_configs(cmd.num_configs, g)
    out = cmd.out if cmd.out is not None else work_dir(g) / "data" / "train"
    meta = {"workspace_hash": ws.hash}
    build_cache(gen, out, configs, seed=cmd.seed, meta=meta, replace_stale=cmd.out is None)
    print(f"wrote {configs * gen.samples_per_config} samples to {out}")


def _train(recipe: TrainingRecipe) -> None:
    from .learn.recipe import train_gripper

    train_gripper(recipe)


def main(argv: list[str] | None = None) -> None:
    """Entry point of the ``goag`` console script."""
    args = list(sys.argv[1:] if argv is None else argv)
    commands = {
        "data": lambda a: data(tyro.cli(DataCommand, args=a, prog="goag data")),
        "train": lambda a: _train(tyro.cli(TrainingRecipe, args=a, prog="goag train")),
        "plan": lambda a: _plan(a),
        "benchmark": lambda a: _benchmark(a),
    }
    try:
        if args[:1] == ["gripper"]:
            tyro.extras.subcommand_cli_from_dict(
                {"list": gripper_list, "check": gripper_check, "add": gripper_add},
                args=args[1:],
                prog="goag gripper",
            )
        elif args[:1] and args[0] in commands:
            commands[args[0]](args[1:])
        else:
            print(__doc__)
            print("usage: goag {gripper,data,train,plan,benchmark} ...")
            raise SystemExit(0 if args[:1] in ([], ["-h"], ["--help"]) else 2)
    except GoagError as exc:  # bad input: one line naming it, no traceback, exit status 2 (a usage error)
        print(f"error: {exc}", file=sys.stderr)
        raise SystemExit(2) from None


def _plan(args: list[str]) -> None:
    from .plan.planner import PlanCommand, run_plan_command

    # One flag per boolean: `--no-force-closure` alone, not also `--no-no-force-closure`.
    cmd = tyro.cli(PlanCommand, args=args, prog="goag plan", config=(tyro.conf.FlagCreatePairsOff,))
    check_device(cmd.device, "--device")
    run_plan_command(cmd)


def _benchmark(args: list[str]) -> None:
    from .eval.benchmark import BenchmarkCommand, run_benchmark_command

    cmd = tyro.cli(BenchmarkCommand, args=args, prog="goag benchmark")
    check_device(cmd.device, "--device")
    run_benchmark_command(cmd)


if __name__ == "__main__":
    main()
