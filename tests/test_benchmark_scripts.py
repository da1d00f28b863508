"""Every script in benchmarks/ still imports and parses its arguments (``--help``).

The scripts are run by hand, so an import of a module or name that a refactoring removed would
otherwise go unnoticed until someone needs the script.
"""

from __future__ import annotations

import runpy
import sys
from pathlib import Path

import pytest

BENCHMARKS = Path(__file__).parents[1] / "benchmarks"
SCRIPTS = sorted(p for p in BENCHMARKS.glob("*.py") if not p.name.startswith("_"))


def test_the_kept_scripts_are_found() -> None:
    assert {p.name for p in SCRIPTS} >= {"bench_plan.py", "compare_runs.py", "plan_fingerprint.py"}


@pytest.mark.parametrize("script", SCRIPTS, ids=lambda p: p.stem)
def test_script_runs_help(script: Path, monkeypatch: pytest.MonkeyPatch, capsys) -> None:
    # As `python benchmarks/<script>.py --help` runs it: its folder first on sys.path.
    monkeypatch.syspath_prepend(str(BENCHMARKS))
    monkeypatch.setattr(sys, "argv", [str(script), "--help"])
    with pytest.raises(SystemExit) as exit_info:
        runpy.run_path(str(script), run_name="__main__")
    assert exit_info.value.code == 0
    assert "usage:" in capsys.readouterr().out
