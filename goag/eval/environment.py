"""Where a run happened: the git revision of the source tree and a description of the machine,
recorded next to every benchmark report so that its numbers can be traced and compared."""

from __future__ import annotations

import os
import platform
import subprocess
from pathlib import Path
from typing import Any

import torch

__all__ = ["cpu_name", "git_state", "hardware"]


def git_state(root: Path) -> dict[str, Any]:
    """``{"revision": HEAD or None, "dirty": uncommitted changes to tracked files or None}`` of the
    git checkout at ``root`` (None where ``root`` is not a checkout or git is missing)."""

    def git(*args: str) -> str | None:
        try:
            out = subprocess.run(["git", "-C", str(root), *args], capture_output=True, text=True, timeout=10)
        except (OSError, subprocess.SubprocessError):
            return None
        return out.stdout.strip() if out.returncode == 0 else None

    status = git("status", "--porcelain", "--untracked-files=no")
    return {"revision": git("rev-parse", "HEAD"), "dirty": None if status is None else bool(status)}


def cpu_name() -> str:
    """The CPU model name (from /proc/cpuinfo on Linux, else what :mod:`platform` knows)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def hardware(devices: dict[str, str]) -> dict[str, Any]:
    """Platform, CPU, usable cores, load, torch / CUDA / MuJoCo versions and ``devices`` (gripper →
    the device its planner ran on)."""
    import mujoco

    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return {
        "platform": platform.platform(),
        "python": platform.python_version(),
        "cpu": cpu_name(),
        "cpu_count": os.cpu_count(),
        "usable_cores": cores,
        "load_average": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
        "torch": torch.__version__,
        "torch_threads": torch.get_num_threads(),
        "cuda": torch.cuda.get_device_name() if torch.cuda.is_available() else None,
        "mujoco": mujoco.__version__,
        "planner_devices": devices,
    }
