"""A planner with random weights, for exercising the workbench without trained weights.

Its predictions mean nothing, but every stage has the shapes and the cost of the real one (with the
default network sizes), which is what the workbench's tests and latency measurements need::

    Workbench(config, planner_loader=untrained_planner_loader())
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

import torch

from goag.hand.gripper import Gripper
from goag.hand.workspace import Workspace
from goag.models.cvae import CVAE, CVAEConfig
from goag.models.links_mapper import LinksMapper, LinksMapperConfig
from goag.plan.planner import GraspPlanner, PlannerConfig


def untrained_planner_loader(
    cvae: CVAEConfig = CVAEConfig(),
    links_mapper: LinksMapperConfig = LinksMapperConfig(point_features=1),
    planner: PlannerConfig = PlannerConfig(),
    seed: int = 0,
) -> Callable[[Gripper], GraspPlanner]:
    """A ``planner_loader`` building a :class:`GraspPlanner` with randomly initialised networks
    (``num_basis`` and ``num_links`` are taken from the gripper)."""

    def load(gripper: Gripper) -> GraspPlanner:
        workspace = Workspace.for_gripper(gripper, progress=False)
        torch.manual_seed(seed)
        cvae_net = CVAE(replace(cvae, num_basis=workspace.num_points))
        mapper = LinksMapper(replace(links_mapper, num_links=len(gripper.link_names)))
        return GraspPlanner(gripper, workspace, cvae_net, mapper, planner)

    return load
