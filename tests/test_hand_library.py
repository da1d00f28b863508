"""The configuration library (goag/hand/library.py) and the planner stages that use it."""

import dataclasses

import numpy as np
import pytest
import torch
import trimesh

from goag.errors import GoagError
from goag.hand.gripper import Gripper
from goag.hand.library import ConfigurationLibrary, LibraryConfig
from goag.hand.workspace import Workspace
from goag.models.cvae import CVAE, CVAEConfig
from goag.models.links_mapper import LinksMapper, LinksMapperConfig
from goag.plan.objects import GraspObject
from goag.plan.optimize import OptimizeConfig
from goag.plan.planner import GraspPlanner, PlannerConfig

SMALL = LibraryConfig(num_configs=40, surface_points=64, candidates=4)


@pytest.fixture(scope="module")
def hand(tiny_hand_folder_module):
    return Gripper.load(tiny_hand_folder_module)


@pytest.fixture(scope="module")
def basis(hand):
    torch.manual_seed(0)
    return Workspace.build(hand, num_points=256, num_configs=30, progress=False).points


@pytest.fixture(scope="module")
def library(hand, basis):
    return ConfigurationLibrary.build(hand, basis, SMALL, progress=False)


def far_ball() -> GraspObject:
    mesh = trimesh.creation.icosphere(radius=0.01)
    mesh.apply_translation([1.0, 0.0, 0.0])
    return GraspObject.from_mesh(mesh, name="far", num_points=256, cache_dir=None)


def test_table_holds_the_capped_distance_to_each_handprint(hand, basis, library):
    M, N = len(basis), SMALL.num_configs
    assert library.distance.shape == (M, N) and library.q.shape == (N, hand.num_joints)
    assert library.surface.shape == (N, SMALL.surface_points, 3)
    assert not hand.self_collision(library.q).any()
    for j in (0, 17, N - 1):
        points, _ = hand.handprint_at(library.q[j : j + 1])
        distance, nearest = (basis[:, None] - points[0][None]).norm(dim=-1).min(dim=1)
        assert torch.allclose(library.distance[:, j], distance.clamp(max=SMALL.cap), atol=1e-6)
        agree = library.links[:, j] == hand.handprint.link_index[nearest]
        assert agree.float().mean() > 0.99  # up to ties between equidistant points


def test_match_finds_the_configuration_whose_handprint_touches_the_points(hand, basis, library):
    j = 23
    near = (library.distance[:, j] < 0.004).nonzero().squeeze(1)[:12]
    assert len(near) >= 4
    index = near[None]
    valid = torch.ones_like(index, dtype=torch.bool)
    match = library.match(far_ball(), torch.eye(4)[None], index, valid)
    assert match.penetration.item() == 0.0
    # The chosen one covers the points at least as well as configuration j, which covers them within 4 mm.
    assert match.coverage.item() <= library.distance[near, j].mean().item() + 1e-6
    hand_points, _ = hand.handprint_at(match.q)
    nearest = (basis[index][0][:, None] - hand_points[0][None]).norm(dim=-1).argmin(-1)
    assert torch.equal(match.links[0], hand.handprint.link_index[nearest])


def test_match_weighs_only_valid_points(basis, library):
    index = torch.tensor([[3, 5, 7, 9]])
    padded = torch.tensor([[3, 5, 7, 9, 100, 200]])
    obj, T = far_ball(), torch.eye(4)[None]
    a = library.match(obj, T, index, torch.ones(1, 4, dtype=torch.bool))
    b = library.match(obj, T, padded, torch.tensor([[True] * 4 + [False] * 2]))
    assert torch.equal(a.config, b.config) and torch.allclose(a.coverage, b.coverage)


def test_match_avoids_configurations_inside_the_object(hand, basis, library):
    """A box filling the space of the best-covering hand pushes the choice to one outside it."""
    index = (library.distance[:, 5] < 0.004).nonzero().squeeze(1)[:12][None]
    valid = torch.ones_like(index, dtype=torch.bool)
    free = library.match(far_ball(), torch.eye(4)[None], index, valid)
    surface, _ = hand.surface_at(free.q)
    lo, hi = surface[0].min(0).values.numpy(), surface[0].max(0).values.numpy()
    box = trimesh.creation.box(extents=hi - lo)
    box.apply_translation((hi + lo) / 2)
    obj = GraspObject.from_mesh(box, name="box", num_points=512, cache_dir=None).with_sdf_grid()
    blocked = library.match(obj, torch.eye(4)[None], index, valid)
    assert blocked.penetration.item() < 0.5 * float(np.min(hi - lo))
    unweighted = library.searched_with(dataclasses.replace(SMALL, penetration_weight=0.0))
    assert unweighted.match(obj, torch.eye(4)[None], index, valid).penetration.item() > 0.0


def test_library_is_cached_by_what_it_depends_on(hand, basis, tmp_path):
    cfg = dataclasses.replace(SMALL, num_configs=8)
    built = ConfigurationLibrary.for_gripper(hand, basis, cfg, cache_dir=tmp_path, progress=False)
    files = list(tmp_path.glob("library_*.npz"))
    assert len(files) == 1
    loaded = ConfigurationLibrary.for_gripper(hand, basis, cfg, cache_dir=tmp_path, progress=False)
    assert torch.equal(loaded.q, built.q)
    assert torch.allclose(loaded.distance, built.distance, atol=1e-4)  # stored as float16
    other = dataclasses.replace(cfg, seed=1)
    assert ConfigurationLibrary.cache_key(hand, basis, other) != ConfigurationLibrary.cache_key(
        hand, basis, cfg
    )
    files[0].write_bytes(b"not an npz")
    with pytest.warns(UserWarning, match="unreadable"):
        ConfigurationLibrary.for_gripper(hand, basis, cfg, cache_dir=tmp_path, progress=False)


def test_bad_library_settings_are_refused():
    with pytest.raises(GoagError, match="num_configs"):
        LibraryConfig(num_configs=0)
    with pytest.raises(GoagError, match="cap"):
        LibraryConfig(cap=0.0)


@pytest.fixture
def planner(hand, basis, library):
    torch.manual_seed(0)
    ws = Workspace(basis, hand.geometry_hash, 0)
    cvae = CVAE(CVAEConfig(num_basis=len(basis), latent_dim=8, hidden_dim=32))
    lm = LinksMapper(LinksMapperConfig(num_links=len(hand.link_names), point_features=1, num_points=32))
    cfg = PlannerConfig(
        max_contacts=32,
        top_k=16,
        max_tries=3,
        optimizer=OptimizeConfig(iterations=3),
        link_assignment="configurations",
        library=SMALL,
    )
    planner = GraspPlanner(hand, ws, cvae, lm, cfg)
    planner._library[SMALL.tables] = library
    return planner


def test_planner_takes_links_and_start_from_the_library(planner, library):
    ball = GraspObject.from_mesh(
        trimesh.creation.icosphere(radius=0.03), name="ball", num_points=512, cache_dir=None
    )
    T = planner.sample_poses(ball, 3, seed=0)
    enc = planner.encode(ball, T)
    sel = planner.select_contacts(planner.predict_contacts(enc, torch.Generator().manual_seed(0)))
    assignment = planner.assign_links(ball, enc, sel)
    match = library.match(ball, enc.T_object_palm, sel.index, sel.valid)
    assert torch.equal(assignment.links, match.links) and torch.equal(assignment.q_init, match.q)
    proposal = planner.propose(ball, enc, torch.Generator().manual_seed(1))
    assert proposal.q_init is not None and proposal.q_init.shape == (3, planner.gripper.num_joints)
    # Each accepted start is a library configuration.
    assert all((library.q == q).all(1).any() for q in proposal.q_init)
    grasps = planner.plan(ball, 3, seed=0)
    assert len(grasps) == 3
    # The links mapper's way has no start of its own.
    paper = planner.with_config(dataclasses.replace(planner.cfg, link_assignment="links_mapper"))
    assert paper.assign_links(ball, enc, sel).q_init is None


def test_inside_gate_drops_contacts_deep_inside_the_object(planner):
    ball = GraspObject.from_mesh(
        trimesh.creation.icosphere(radius=0.05), name="ball", num_points=512, cache_dir=None
    ).with_sdf_grid()
    gated = planner.with_config(dataclasses.replace(planner.cfg, inside_gate=0.002))
    T = gated.sample_poses(ball, 4, seed=0)
    enc = gated.encode(ball, T)
    assert enc.inside is not None and enc.inside.any()
    x = gated.basis @ T[:, :3, :3].transpose(1, 2) + T[:, None, :3, 3]
    assert torch.equal(enc.inside, ball.signed_distance(x) < -0.002)
    pred = gated.predict_contacts(enc, torch.Generator().manual_seed(0))
    assert (pred.contact[enc.inside] == 0).all()
    random = gated.with_config(dataclasses.replace(gated.cfg, contact_source="random"))
    assert (random.predict_contacts(enc, torch.Generator().manual_seed(0)).contact[enc.inside] == 0).all()
    assert planner.encode(ball, T).inside is None  # off by default


def test_planners_with_other_search_settings_share_the_tables(planner, library):
    other = planner.with_config(
        dataclasses.replace(planner.cfg, library=dataclasses.replace(SMALL, candidates=2, start="open"))
    )
    assert other.library.distance is library.distance and other.library.cfg.candidates == 2
    assert planner.library is library
    with pytest.raises(GoagError, match="other tables"):
        library.searched_with(dataclasses.replace(SMALL, seed=1))
