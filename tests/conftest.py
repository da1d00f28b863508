"""Shared fixtures: tiny inline URDFs and the shipped grippers."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import pytest

from goag.hand.gripper import Gripper, available_grippers
from goag.hand.taxonomy import Taxonomy
from goag.hand.topology import default_taxonomy

if TYPE_CHECKING:
    from goag.plan.planner import GraspPlanner


def _finger(prefix: str, origin: str, mimic: str = "") -> str:
    """Two box phalanges and a sphere tip; the phalanges flex about their y axis, which curls the
    finger from its link z axis towards its link x axis."""
    return f"""
  <joint name="{prefix}_j1" type="revolute">
    <parent link="palm"/><child link="{prefix}_proximal"/>
    {origin}<axis xyz="0 1 0"/><limit lower="0" upper="1.5" effort="1" velocity="1"/>
  </joint>
  <link name="{prefix}_proximal">
    <collision><origin xyz="0 0 0.015"/><geometry><box size="0.016 0.016 0.03"/></geometry></collision>
  </link>
  <joint name="{prefix}_j2" type="revolute">
    <parent link="{prefix}_proximal"/><child link="{prefix}_distal"/>
    <origin xyz="0 0 0.03"/><axis xyz="0 1 0"/><limit lower="0" upper="1.5" effort="1" velocity="1"/>{mimic}
  </joint>
  <link name="{prefix}_distal">
    <collision><origin xyz="0 0 0.0125"/><geometry><box size="0.016 0.016 0.025"/></geometry></collision>
  </link>
  <joint name="{prefix}_tip_joint" type="fixed">
    <parent link="{prefix}_distal"/><child link="{prefix}_tip"/><origin xyz="0 0 0.025"/>
  </joint>
  <link name="{prefix}_tip">
    <collision><geometry><sphere radius="0.008"/></geometry></collision>
  </link>"""


TINY_HAND_URDF = f"""<?xml version="1.0"?>
<robot name="tiny_hand">
  <!-- A palm plate facing +x, two fingers pointing +z (at y = +-0.025) and a thumb pointing +y
       from the side of the palm; every digit curls towards +x, so the palm normal is +x.
       finger2's distal joint follows its proximal joint at x0.5 (a URDF mimic tag). -->
  <link name="palm">
    <collision><geometry><box size="0.02 0.08 0.08"/></geometry></collision>
  </link>
  <link name="mount"/>
  <joint name="mount_joint" type="fixed">
    <parent link="palm"/><child link="mount"/><origin xyz="-0.02 0 -0.04"/>
  </joint>
  {_finger("finger1", '<origin xyz="0 0.025 0.04"/>')}
  {_finger("finger2", '<origin xyz="0 -0.025 0.04"/>', '<mimic joint="finger2_j1" multiplier="0.5"/>')}
  {_finger("thumb", '<origin xyz="0 0.05 -0.02" rpy="-1.5707963267948966 0 0"/>')}
</robot>
"""
"""A 3-digit test hand (5 optimised joints of 6) whose palm faces +x."""

TINY_HAND_TOML = """urdf = "tiny_hand.urdf"
palm_link = "palm"
palm_normal = [1.0, 0.0, 0.0]
handprint_threshold = 0.2
handprint_points = 512
surface_points = 256
"""


@pytest.fixture
def write_urdf(tmp_path: Path) -> Callable[[str, str], Path]:
    """Write URDF text into ``tmp_path/<name>`` and return its path."""

    def write(text: str, name: str = "robot.urdf") -> Path:
        path = tmp_path / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
        return path

    return write


@pytest.fixture
def tiny_hand_urdf(tmp_path: Path) -> Path:
    """The tiny hand as a bare URDF file."""
    path = tmp_path / "bare" / "tiny_hand.urdf"
    path.parent.mkdir(parents=True)
    path.write_text(TINY_HAND_URDF)
    return path


@pytest.fixture
def tiny_hand_folder(tmp_path: Path) -> Path:
    """A gripper folder for the tiny hand (URDF + gripper.toml, no taxonomy)."""
    folder = tmp_path / "grippers" / "tiny_hand"
    folder.mkdir(parents=True)
    (folder / "tiny_hand.urdf").write_text(TINY_HAND_URDF)
    (folder / "gripper.toml").write_text(TINY_HAND_TOML)
    return folder


@pytest.fixture(scope="module")
def tiny_hand_folder_module(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The tiny hand's folder, shared by one test module (treat as read-only)."""
    folder = tmp_path_factory.mktemp("grippers") / "tiny_hand"
    folder.mkdir()
    (folder / "tiny_hand.urdf").write_text(TINY_HAND_URDF)
    (folder / "gripper.toml").write_text(TINY_HAND_TOML)
    return folder


def write_tiny_hand(root: Path) -> Path:
    """The tiny hand as the workbench loads a gripper, in the grippers folder ``root``: its folder
    with the default taxonomy saved (the Taxonomy tab edits that file) and a 256-point workspace (a
    planner for it builds in a second); returns the folder."""
    folder = root / "tiny_hand"
    folder.mkdir(parents=True)
    (folder / "tiny_hand.urdf").write_text(TINY_HAND_URDF)
    (folder / "gripper.toml").write_text(TINY_HAND_TOML + "workspace_points = 256\nworkspace_configs = 30\n")
    default_taxonomy(Gripper.load(folder)).save(folder / "taxonomy.json")
    return folder


@pytest.fixture(scope="session")
def add_tiny_hand() -> Callable[[Path], Path]:
    """:func:`write_tiny_hand`, for module-scoped fixtures that build a grippers folder."""
    return write_tiny_hand


@pytest.fixture
def tiny_hand(tiny_hand_folder: Path) -> Gripper:
    """The tiny hand, loaded."""
    return Gripper.load(tiny_hand_folder)


WRISTED_URDF = """<robot name="wristed">
  <link name="base"><collision><geometry><box size="0.03 0.03 0.01"/></geometry></collision></link>
  <link name="palm"><collision><geometry><box size="0.05 0.05 0.01"/></geometry></collision></link>
  <link name="finger"><collision><geometry><box size="0.01 0.01 0.04"/></geometry></collision></link>
  <joint name="wrist" type="revolute"><parent link="base"/><child link="palm"/><axis xyz="1 0 0"/>
    <origin xyz="0 0 0.01"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
  <joint name="knuckle" type="revolute"><parent link="palm"/><child link="finger"/><axis xyz="0 1 0"/>
    <origin xyz="0 0 0.02"/><limit lower="0" upper="1.5" effort="1" velocity="1"/></joint>
</robot>"""
"""A hand whose driven wrist turns its palm link: in the palm frame it turns the base the other way."""


@pytest.fixture
def wristed_hand(tmp_path: Path) -> Gripper:
    """The wristed hand (`WRISTED_URDF`), palm link ``palm``, loaded from a bare URDF."""
    path = tmp_path / "wristed" / "wristed.urdf"
    path.parent.mkdir(parents=True)
    path.write_text(WRISTED_URDF)
    return Gripper.from_urdf(path, palm_link="palm", handprint_threshold=-1.0)


@pytest.fixture
def tiny_taxonomy(tiny_hand: Gripper) -> Taxonomy:
    """The default taxonomy of the tiny hand."""
    return default_taxonomy(tiny_hand)


def typed_tiny_planner(hand: Gripper) -> GraspPlanner:
    """A small untrained planner of the tiny hand whose CVAE is conditioned on its default
    taxonomy's grasp types: enough to plan (and benchmark) grasps of a type in seconds."""
    import torch

    from goag.hand.workspace import Workspace
    from goag.models.cvae import CVAE, CVAEConfig
    from goag.models.links_mapper import LinksMapper, LinksMapperConfig
    from goag.plan.optimize import OptimizeConfig
    from goag.plan.planner import GraspPlanner, PlannerConfig

    torch.manual_seed(0)
    taxonomy = default_taxonomy(hand)
    ws = Workspace.build(hand, num_points=256, num_configs=30, progress=False)
    types = taxonomy.grasp_type_names
    cvae = CVAE(CVAEConfig(num_basis=256, latent_dim=8, hidden_dim=32, num_types=len(types)))
    lm = LinksMapper(LinksMapperConfig(num_links=len(hand.link_names), point_features=1, num_points=32))
    cfg = PlannerConfig(
        max_contacts=32, top_k=16, max_tries=3, optimizer=OptimizeConfig(iterations=5), candidates=1
    )
    return GraspPlanner(hand, ws, cvae, lm, cfg, taxonomy, {"cvae": {"grasp_types": types}})


def untrained_allegro(name: str) -> GraspPlanner:
    """An untrained Allegro planner with few optimiser steps and a coarse object field: the
    bookkeeping of a benchmark or a dataset in seconds, no weights needed. A module-level function,
    so that it pickles into worker processes; any other gripper is skipped as one without weights."""
    import torch

    from goag.errors import GoagError
    from goag.hand.workspace import Workspace
    from goag.models.cvae import CVAE, CVAEConfig
    from goag.models.links_mapper import LinksMapper, LinksMapperConfig
    from goag.plan.object_field import ObjectFieldConfig
    from goag.plan.optimize import OptimizeConfig
    from goag.plan.planner import GraspPlanner, PlannerConfig

    if name != "allegro":
        raise GoagError(f"no trained weights for gripper '{name}'")
    gripper = Gripper.from_name(name)
    torch.manual_seed(0)
    cfg = PlannerConfig(
        optimizer=OptimizeConfig(iterations=5),
        object_field=ObjectFieldConfig(fine_spacing=0.01, coarse_spacing=0.04),
    )
    return GraspPlanner(
        gripper,
        Workspace.for_gripper(gripper),
        CVAE(CVAEConfig()),
        LinksMapper(LinksMapperConfig(num_links=len(gripper.link_names), point_features=1)),
        cfg,
    )


SHIPPED = ("allegro", "barrett", "shadow")
"""The grippers shipped in ``grippers/`` with fact sheets and default taxonomies."""

_cache: dict[str, Gripper] = {}


def shipped_gripper(name: str) -> Gripper:
    """A shipped or registered gripper, loaded once per test session (treat as read-only)."""
    if name not in _cache:
        _cache[name] = Gripper.from_name(name)
    return _cache[name]


@pytest.fixture(scope="session")
def load_gripper() -> Callable[[str], Gripper]:
    """Load a registered gripper by name, once per session (treat the result as read-only)."""
    return shipped_gripper


@pytest.fixture(params=SHIPPED)
def shipped(request: pytest.FixtureRequest) -> Gripper:
    """Each shipped gripper in turn."""
    return shipped_gripper(request.param)


@pytest.fixture(params=available_grippers())
def registered(request: pytest.FixtureRequest) -> Gripper:
    """Each registered gripper (every folder of grippers/ with a gripper.toml) in turn."""
    return shipped_gripper(request.param)
