"""``goag dataset``: the command line of :mod:`goag.eval.grasp_dataset`."""

from __future__ import annotations

from ..eval.grasp_dataset import DatasetCommand, run_dataset_command
from ..settings import check_device, settings_from_args


def run(args: list[str]) -> None:
    """``goag dataset`` with the arguments after ``dataset``."""
    cmd = settings_from_args(DatasetCommand, args, prog="goag dataset")
    check_device(cmd.device, "--device")
    run_dataset_command(cmd)
