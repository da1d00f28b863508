"""The package layout: importing the planner imports no training module, and the library does not
import the command line."""

import ast
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent

PROBE = """
import sys
from goag import GraspPlanner
loaded = sorted(m for m in sys.modules if m == "goag.learn" or m.startswith("goag.learn."))
assert not loaded, f"importing GraspPlanner imported training modules: {loaded}"
import goag
from goag.learn.recipe import TrainingRecipe
assert goag.TrainingRecipe is TrainingRecipe
print("ok")
"""


def test_planner_import_loads_no_training_module():
    result = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "ok"


def test_training_names_still_resolve_from_goag():
    import goag

    for name in ("TrainingRecipe", "train_gripper", "DataConfig", "SampleGenerator"):
        assert getattr(goag, name).__module__.startswith("goag.learn.")
        assert name in dir(goag)


def test_unknown_attribute_raises_attribute_error():
    import goag

    try:
        goag.no_such_name  # noqa: B018
    except AttributeError as error:
        assert "no_such_name" in str(error)
    else:
        raise AssertionError("goag.no_such_name resolved")


def _imported_modules(path: Path) -> set[str]:
    """The goag modules a source file imports (relative imports resolved)."""
    package = path.parent.relative_to(REPO).parts
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = list(package[: len(package) - node.level + 1]) if node.level else []
            module = ".".join([*base, node.module] if node.module else base)
            out.add(module)
            out.update(f"{module}.{alias.name}" for alias in node.names)
    return out


def test_the_library_does_not_import_the_command_line():
    # The CLI sits on top: goag/cli/ imports the library, never the other way round.
    for path in sorted((REPO / "goag").rglob("*.py")):
        if (REPO / "goag" / "cli") in path.parents:
            continue
        cli = sorted(m for m in _imported_modules(path) if m == "goag.cli" or m.startswith("goag.cli."))
        assert not cli, f"{path.relative_to(REPO)} imports {cli}"


def test_planning_does_not_import_the_evaluation():
    # The hand, the models and the planner come before the physics test that judges them: the
    # planner's crossed-finger test uses the hand's MuJoCo model (goag.hand.mujoco_hand), never
    # goag.eval, so that nothing it scores can reach into the protocols.
    for stage in ("hand", "models", "plan"):
        for path in sorted((REPO / "goag" / stage).rglob("*.py")):
            later = sorted(
                m for m in _imported_modules(path) if m == "goag.eval" or m.startswith("goag.eval.")
            )
            assert not later, f"{path.relative_to(REPO)} imports {later}"
