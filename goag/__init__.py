"""goag: a generative, object-agnostic dexterous grasp planner that learns from the gripper alone."""

from .data import DataConfig as DataConfig
from .data import SampleGenerator as SampleGenerator
from .errors import GoagError as GoagError
from .errors import GripperError as GripperError
from .errors import TaxonomyError as TaxonomyError
from .fields import FieldConfig as FieldConfig
from .fields import contact_field as contact_field
from .fields import distance_field as distance_field
from .force_closure import ForceClosureResult as ForceClosureResult
from .force_closure import FrictionConfig as FrictionConfig
from .force_closure import is_force_closure as is_force_closure
from .grasps import Grasps as Grasps
from .gripper import Gripper as Gripper
from .gripper import GripperConfig as GripperConfig
from .gripper import Handprint as Handprint
from .gripper import available_grippers as available_grippers
from .metrics import Diversity as Diversity
from .metrics import diversity as diversity
from .metrics import success_rate as success_rate
from .objects import GraspObject as GraspObject
from .objects import ObjectLoadError as ObjectLoadError
from .objects import load_object as load_object
from .objects import load_object_set as load_object_set
from .optimize import Energies as Energies
from .optimize import OptimizationResult as OptimizationResult
from .optimize import OptimizeConfig as OptimizeConfig
from .optimize import optimize_grasps as optimize_grasps
from .palm_poses import sample_palm_poses as sample_palm_poses
from .palm_poses import validate_palm_poses as validate_palm_poses
from .planner import GraspPlanner as GraspPlanner
from .planner import PlannerConfig as PlannerConfig
from .recipe import TrainingRecipe as TrainingRecipe
from .recipe import train_gripper as train_gripper
from .taxonomy import Taxonomy as Taxonomy
from .workspace import Workspace as Workspace

__version__ = "0.1.0"
