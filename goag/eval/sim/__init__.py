"""The MuJoCo physics success test (protocols ``goag-mj-v1``, ``goag-mj-close``, ``goag-mj-real``,
and the last two closing only a grasp type's fingers, ``goag-mj-close-type``, ``goag-mj-real-type``)
and its building blocks."""

from ...hand.mujoco_hand import GripperLike as GripperLike
from ...hand.mujoco_hand import HandSpec as HandSpec
from ...hand.mujoco_hand import hand_spec as hand_spec
from ...hand.mujoco_hand import self_penetration as self_penetration
from .controller import closing_signs as closing_signs
from .decomposition import ConvexDecomposition as ConvexDecomposition
from .decomposition import convex_decomposition as convex_decomposition
from .mjcf import ObjectSpec as ObjectSpec
from .mjcf import build_mjcf as build_mjcf
from .mjcf import object_spec as object_spec
from .parallel import simulate_many as simulate_many
from .physics import GraspSimulator as GraspSimulator
from .physics import PhysicsResult as PhysicsResult
from .physics import SimulationError as SimulationError
from .physics import Trajectory as Trajectory
from .physics import simulate_grasp as simulate_grasp
from .protocol import GOAG_MJ_CLOSE as GOAG_MJ_CLOSE
from .protocol import GOAG_MJ_CLOSE_TYPE as GOAG_MJ_CLOSE_TYPE
from .protocol import GOAG_MJ_REAL as GOAG_MJ_REAL
from .protocol import GOAG_MJ_REAL_TYPE as GOAG_MJ_REAL_TYPE
from .protocol import GOAG_MJ_V1 as GOAG_MJ_V1
from .protocol import GOAG_MJ_V1_NOSELF as GOAG_MJ_V1_NOSELF
from .protocol import GOAG_MJ_V1_REST as GOAG_MJ_V1_REST
from .protocol import PROTOCOLS as PROTOCOLS
from .protocol import PhysicsProtocol as PhysicsProtocol
