"""goag: a generative, object-agnostic dexterous grasp planner that learns from the gripper alone."""

import importlib
from typing import TYPE_CHECKING, Any

from .errors import GoagError as GoagError
from .errors import GripperError as GripperError
from .errors import TaxonomyError as TaxonomyError
from .eval.metrics import Diversity as Diversity
from .eval.metrics import diversity as diversity
from .eval.metrics import success_rate as success_rate
from .hand.fields import FieldConfig as FieldConfig
from .hand.fields import contact_field as contact_field
from .hand.fields import distance_field as distance_field
from .hand.gripper import Gripper as Gripper
from .hand.gripper import GripperConfig as GripperConfig
from .hand.gripper import Handprint as Handprint
from .hand.gripper import PosedPoints as PosedPoints
from .hand.gripper import available_grippers as available_grippers
from .hand.taxonomy import Taxonomy as Taxonomy
from .hand.workspace import Workspace as Workspace
from .plan.force_closure import ForceClosureResult as ForceClosureResult
from .plan.force_closure import FrictionConfig as FrictionConfig
from .plan.force_closure import is_force_closure as is_force_closure
from .plan.grasps import Grasps as Grasps
from .plan.objects import GraspObject as GraspObject
from .plan.objects import ObjectLoadError as ObjectLoadError
from .plan.objects import load_object as load_object
from .plan.objects import load_object_set as load_object_set
from .plan.optimize import Energies as Energies
from .plan.optimize import OptimizationResult as OptimizationResult
from .plan.optimize import OptimizeConfig as OptimizeConfig
from .plan.optimize import optimize_grasps as optimize_grasps
from .plan.palm_poses import sample_palm_poses as sample_palm_poses
from .plan.palm_poses import validate_palm_poses as validate_palm_poses
from .plan.planner import GraspPlanner as GraspPlanner
from .plan.planner import PlannerConfig as PlannerConfig

__version__ = "0.1.0"

if TYPE_CHECKING:
    from .learn.data import DataConfig as DataConfig
    from .learn.data import SampleGenerator as SampleGenerator
    from .learn.recipe import TrainingRecipe as TrainingRecipe
    from .learn.recipe import train_gripper as train_gripper

# Training names load on first use, so that importing the planner never imports training (and with
# it torch.distributed and the DataLoader).
_LAZY: dict[str, str] = {
    "DataConfig": ".learn.data",
    "SampleGenerator": ".learn.data",
    "TrainingRecipe": ".learn.recipe",
    "train_gripper": ".learn.recipe",
}


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(module, __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_LAZY})
