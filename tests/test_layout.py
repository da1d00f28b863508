"""The package layout: importing the planner imports no training module."""

import subprocess
import sys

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
