"""``goag benchmark``: the command line of :mod:`goag.eval.benchmark`, whose
:class:`~goag.eval.benchmark.BenchmarkCommand` the benchmark itself runs on."""

from __future__ import annotations

from ..eval.benchmark import BenchmarkCommand, run_benchmark_command
from ..settings import check_device, settings_from_args


def run(args: list[str]) -> None:
    """``goag benchmark`` with the arguments after ``benchmark``."""
    cmd = settings_from_args(BenchmarkCommand, args, prog="goag benchmark")
    check_device(cmd.device, "--device")
    run_benchmark_command(cmd)
