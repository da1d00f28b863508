"""A planner with random weights, for exercising the workbench without trained weights.

Its predictions mean nothing, but every stage has the shapes and the cost of the real one (with the
default network sizes), which is what the workbench's tests and latency measurements need::

    Workbench(config, planner_loader=untrained_planner_loader())
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

import torch

from goag.errors import GoagError
from goag.hand.gripper import Gripper
from goag.hand.taxonomy import TAXONOMY_FILE, Taxonomy
from goag.hand.workspace import Workspace
from goag.models.cvae import CVAE, CVAEConfig
from goag.models.links_mapper import LinksMapper, LinksMapperConfig
from goag.plan.planner import GraspPlanner, PlannerConfig


def untrained_planner_loader(
    cvae: CVAEConfig = CVAEConfig(),
    links_mapper: LinksMapperConfig = LinksMapperConfig(point_features=1),
    planner: PlannerConfig = PlannerConfig(),
    seed: int = 0,
    typed: bool = False,
) -> Callable[[Gripper], GraspPlanner]:
    """A ``planner_loader`` building a :class:`GraspPlanner` with randomly initialised networks
    (``num_basis`` and ``num_links`` are taken from the gripper).

    The planner gets the gripper's taxonomy when its folder has one, as a shipped planner does, so
    that it offers the taxonomy's grasp types. ``typed``: the CVAE is conditioned on those types
    (as ``goag train`` trains it now), so a type can be asked for; otherwise asking for one is
    refused as it is for a CVAE trained without types."""

    def load(gripper: Gripper) -> GraspPlanner:
        workspace = Workspace.for_gripper(gripper, progress=False)
        taxonomy = Taxonomy.for_gripper(gripper) if (gripper.folder / TAXONOMY_FILE).is_file() else None
        types = [] if taxonomy is None else taxonomy.grasp_type_names
        if typed and not types:
            raise GoagError(f"untrained_planner_loader(typed=True): {gripper.name} has no taxonomy file")
        torch.manual_seed(seed)
        num_types = len(types) if typed else cvae.num_types
        cvae_net = CVAE(replace(cvae, num_basis=workspace.num_points, num_types=num_types))
        mapper = LinksMapper(replace(links_mapper, num_links=len(gripper.link_names)))
        cards = {"cvae": {"grasp_types": types}} if typed else None
        return GraspPlanner(gripper, workspace, cvae_net, mapper, planner, taxonomy, cards)

    return load
