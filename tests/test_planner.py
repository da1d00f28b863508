"""The inference pipeline, stage by stage, with small untrained networks (the trained ones are
checked in tests/test_pretrained.py)."""

import dataclasses

import numpy as np
import pytest
import torch
import trimesh

from goag.errors import GoagError
from goag.hand.fields import FieldConfig, distance_field
from goag.hand.gripper import Gripper
from goag.hand.workspace import Workspace
from goag.models.cvae import CVAE, CVAEConfig
from goag.models.links_mapper import LinksMapper, LinksMapperConfig
from goag.plan.contact_sources import CONTACT_SOURCES, ContactSource, RandomContacts, register_contact_source
from goag.plan.grasps import Grasps
from goag.plan.objects import GraspObject
from goag.plan.optimize import OptimizeConfig
from goag.plan.planner import (
    ContactPrediction,
    GraspPlanner,
    PlannerConfig,
    _near_object,
)
from goag.settings import settings_from_args


@pytest.fixture
def planner(tiny_hand_folder):
    torch.manual_seed(0)
    g = Gripper.load(tiny_hand_folder)
    ws = Workspace.build(g, num_points=256, num_configs=30, progress=False)
    cvae = CVAE(CVAEConfig(num_basis=256, latent_dim=8, hidden_dim=32))
    lm = LinksMapper(LinksMapperConfig(num_links=len(g.link_names), point_features=1, num_points=32))
    cfg = PlannerConfig(max_contacts=32, top_k=16, max_tries=3, optimizer=OptimizeConfig(iterations=5))
    return GraspPlanner(g, ws, cvae, lm, cfg)


@pytest.fixture(scope="module")
def sphere():
    return GraspObject.from_mesh(
        trimesh.creation.icosphere(radius=0.03), name="sphere", num_points=512, cache_dir=None
    )


def test_stages_have_the_documented_shapes(planner, sphere):
    T = planner.sample_poses(sphere, 4, seed=0)
    assert T.shape == (4, 4, 4)
    prepared = planner.prepare(sphere)
    enc = planner.encode(prepared, T)
    assert enc.field.shape == (4, 256) and torch.isfinite(enc.field).all()
    pred = planner.predict_contacts(enc, torch.Generator().manual_seed(0))
    assert pred.contact.shape == (4, 256) and pred.z.shape == (4, 8)
    sel = planner.select_contacts(pred, torch.Generator().manual_seed(0))
    assert sel.points.shape == (4, 32, 3) and sel.valid.shape == (4, 32)
    links = planner.map_links(sel)
    assert links.shape == (4, 32) and (links >= 0).all() and (links < len(planner.gripper.link_names)).all()
    fc = planner.check_force_closure(prepared, enc, sel, links)
    assert fc.passed.shape == (4,) and fc.num_links.shape == (4,)
    drawn = planner.draw(prepared, enc, torch.Generator().manual_seed(0))
    assert drawn.force_closure is not None and drawn.force_closure.passed.shape == (4,)
    assert drawn.selection.points.shape == (4, 32, 3) and (drawn.tries == 1).all()
    without = planner.with_config(dataclasses.replace(planner.cfg, force_closure=False))
    unchecked = without.draw(prepared, enc, torch.Generator().manual_seed(0))
    assert unchecked.force_closure is None and torch.equal(unchecked.links, drawn.links)


def test_a_contact_source_registered_in_one_place_plans_and_is_a_variant(planner, sphere):
    from goag.eval.results import VARIANTS

    @register_contact_source
    class Everywhere(ContactSource):
        name = "everywhere"
        label = "contacts everywhere"
        description = "ĉ = 1 on every basis point the surface gate keeps"

        def predict(self, planner, enc, z, grasp_type, generator):
            return torch.ones_like(enc.field)

    try:
        cfg = settings_from_args(PlannerConfig, ["--contact-source", "everywhere"], default=planner.cfg)
        everywhere = planner.with_config(cfg)
        prepared = planner.prepare(sphere)
        enc = everywhere.encode(prepared, everywhere.sample_poses(sphere, 3, seed=1))
        proposal = everywhere.draw(prepared, enc, torch.Generator().manual_seed(0))
        near = _near_object(enc.field, cfg.surface_gate)
        assert torch.equal(proposal.prediction.contact, near.float())
        selected = proposal.selection
        assert near.gather(1, selected.index)[selected.valid].all()
        grasps = everywhere.plan(sphere, num_grasps=2, seed=0)
        assert len(grasps) == 2
        assert VARIANTS["everywhere"].overrides == {"contact_source": "everywhere"}
        assert list(VARIANTS)[-1] == "everywhere"
    finally:
        del CONTACT_SOURCES["everywhere"]
    assert "everywhere" not in VARIANTS
    with pytest.raises(GoagError, match="contact_source must be one of 'cvae', 'random'; got 'everywhere'"):
        PlannerConfig(contact_source="everywhere")


def test_random_contacts_keep_their_own_surface_gate(planner, sphere):
    ungated = planner.with_config(
        dataclasses.replace(planner.cfg, contact_source="random", surface_gate=None)
    )
    enc = ungated.encode(ungated.prepare(sphere), ungated.sample_poses(sphere, 3, seed=2))
    contact = ungated.predict_contacts(enc, torch.Generator().manual_seed(0)).contact
    near = _near_object(enc.field, RandomContacts.gate)
    assert (contact[~near] == 0).all() and (contact[near] > 0).all()


def test_surface_gate_keeps_contacts_only_near_the_object(planner, sphere):
    enc = planner.encode(planner.prepare(sphere), planner.sample_poses(sphere, 3, seed=2))
    z = torch.randn(3, 8, generator=torch.Generator().manual_seed(1))
    ungated_cfg = dataclasses.replace(planner.cfg, surface_gate=None)
    ungated = GraspPlanner(
        planner.gripper, planner.workspace, planner.cvae, planner.links_mapper, ungated_cfg
    )
    free = ungated.predict_contacts(enc, z=z).contact
    assert PlannerConfig().surface_gate == 0.05 and (free > 0).all()
    gated_cfg = dataclasses.replace(planner.cfg, surface_gate=0.1)
    gated = GraspPlanner(planner.gripper, planner.workspace, planner.cvae, planner.links_mapper, gated_cfg)
    contact = gated.predict_contacts(enc, z=z).contact
    near = enc.field < enc.field.quantile(0.1, dim=1, keepdim=True)
    assert torch.equal(contact[near], free[near]) and (contact[~near] == 0).all()
    assert 0 < near.sum(1).min() and near.sum(1).max() <= 0.1 * enc.field.shape[1] + 1
    with pytest.raises(GoagError, match="surface_gate"):
        PlannerConfig(surface_gate=0.0)


@pytest.mark.parametrize("size", [7, 1000, 8192])
@pytest.mark.parametrize("quantile", [0.05, 1 / 6, 0.5, 1.0])
def test_near_object_mask_equals_the_quantile_test(size, quantile):
    field = torch.rand(20, size, generator=torch.Generator().manual_seed(size))
    expected = field < field.quantile(quantile, dim=1, keepdim=True)
    assert torch.equal(_near_object(field, quantile), expected)


def test_palm_centre_is_put_on_the_dilated_hull(planner, sphere):
    # The sphere's hull has radius ~0.03 m: palm_center lands on it scaled by hull_dilation.
    for dilation in (1.0, 1.1):
        T = planner.with_config(dataclasses.replace(planner.cfg, hull_dilation=dilation)).sample_poses(
            sphere, 16, seed=1
        )
        centre = torch.tensor(planner.gripper.config.palm_center)
        on_hull = T[:, :3, :3] @ centre + T[:, :3, 3]
        assert torch.allclose(on_hull.norm(dim=1), torch.full((16,), 0.030 * dilation), atol=1.5e-3)


def _exact_field(planner: GraspPlanner, obj: GraspObject, T: torch.Tensor) -> torch.Tensor:
    """F_O (B, M) the naive way: every object point moved into each palm frame, normals negated, and
    the minimum over all of them at every basis point (M × P per pose)."""
    Rt = T[:, :3, :3].transpose(1, 2)
    p_palm = (torch.as_tensor(obj.points)[None] - T[:, None, :3, 3]) @ Rt.transpose(1, 2)
    n_palm = torch.as_tensor(obj.normals)[None] @ Rt.transpose(1, 2)
    return distance_field(p_palm, -n_palm, planner.basis, planner.cfg.fields)


def test_grid_field_matches_the_exact_field(planner, sphere):
    T = planner.sample_poses(sphere, 3, seed=2)
    grid = planner.encode(planner.prepare(sphere), T).field
    exact = _exact_field(planner, sphere, T)
    rel = ((grid - exact).abs() / exact).flatten()
    assert rel.median() < 0.02


def test_threshold_selection_and_top_k_fallback(planner):
    contact = torch.zeros(2, 256)
    contact[0, :20] = 0.9  # 20 points above tau
    contact[1, :3] = 0.9  # too few: falls back to the top k
    pred = ContactPrediction(contact, torch.zeros(2, 8), torch.full((2,), -1))
    sel = planner.select_contacts(pred, torch.Generator().manual_seed(0))
    assert int(sel.valid[0].sum()) == 20 and set(sel.index[0][sel.valid[0]].tolist()) == set(range(20))
    assert int(sel.valid[1].sum()) == planner.cfg.top_k


def test_resampling_counts_tries_and_only_replaces_failures(planner, sphere):
    T = planner.sample_poses(sphere, 5, seed=3)
    prepared = planner.prepare(sphere)
    enc = planner.encode(prepared, T)
    pred, sel, links, fc, tries = planner.propose(prepared, enc, torch.Generator().manual_seed(0))
    assert fc is not None
    assert ((tries >= 1) & (tries <= planner.cfg.max_tries)).all()
    # A grasp that passed stopped resampling; one that never passed used every try.
    assert (tries[~fc.passed] == planner.cfg.max_tries).all()


def test_plan_returns_grasps_that_round_trip(planner, sphere, tmp_path):
    grasps = planner.plan(sphere, num_grasps=3, seed=0)
    assert len(grasps) == 3 and grasps.q.shape == (3, planner.gripper.num_joints)
    lower, upper = planner.gripper.lower.numpy(), planner.gripper.upper.numpy()
    assert (grasps.q >= lower - 1e-6).all() and (grasps.q <= upper + 1e-6).all()
    assert set(grasps.energies) == {"total", "dist", "pen", "spen", "joints", "cross"}
    assert {"encode", "optimize", "total"} <= set(grasps.timings)
    grasps.save(tmp_path / "g.npz")
    back = Grasps.load(tmp_path / "g.npz")
    assert np.array_equal(back.q, grasps.q) and back.joint_names == grasps.joint_names
    assert back.joint_values(0) == grasps.joint_values(0)
    with open(tmp_path / "g.npz", "rb") as f:
        assert b"pickle" not in f.read(200)


def test_plan_with_imposed_poses_keeps_them(planner, sphere):
    T = planner.sample_poses(sphere, 2, seed=4)
    grasps = planner.plan(sphere, palm_poses=T, seed=0)
    assert np.allclose(grasps.T_object_palm, T.numpy(), atol=1e-6)
    with pytest.raises(ValueError):
        planner.plan(sphere, palm_poses=torch.zeros(2, 4, 4))


def test_plan_refuses_no_grasps(planner, sphere):
    for n in (0, -5):
        with pytest.raises(GoagError, match=f"num_grasps must be >= 1, got {n}"):
            planner.plan(sphere, num_grasps=n)
    with pytest.raises(GoagError, match="palm_poses is empty"):
        planner.plan(sphere, palm_poses=torch.zeros(0, 4, 4))


@pytest.mark.parametrize(
    ("settings", "message"),
    [
        (
            {"contact_source": "noise"},
            "PlannerConfig.contact_source must be one of 'cvae', 'random'; got 'noise'",
        ),
        (
            {"fields": FieldConfig(distance="exact")},
            r"PlannerConfig.fields.distance must be one of 'release', 'paper'",
        ),
    ],
)
def test_planner_config_refuses_an_unknown_choice(settings, message):
    with pytest.raises(GoagError, match=message):
        PlannerConfig(**settings)


@pytest.mark.parametrize("tau", [-0.1, 1.5])
def test_planner_config_refuses_a_threshold_outside_the_contact_range(tau):
    with pytest.raises(GoagError, match=rf"tau must be in \[0, 1\].*got {tau}"):
        PlannerConfig(tau=tau)


def test_without_force_closure_nothing_is_resampled(planner, sphere):
    planner.cfg = PlannerConfig(
        force_closure=False, max_contacts=32, top_k=16, optimizer=OptimizeConfig(iterations=2)
    )
    grasps = planner.plan(sphere, num_grasps=2)
    assert not grasps.force_closure_checked and (grasps.force_closure_tries == 1).all()


def test_missing_weights_say_how_to_train(tiny_hand_folder):
    with pytest.raises(GoagError, match="goag train --gripper tiny_hand"):
        GraspPlanner.from_pretrained("tiny_hand", root=tiny_hand_folder.parent)


def test_encoding_is_pose_equivariant(planner, sphere):
    """Moving the object and the palm pose together leaves the field unchanged."""
    T = planner.sample_poses(sphere, 2, seed=5)
    shift = torch.eye(4)
    shift[:3, 3] = torch.tensor([0.01, -0.02, 0.005])
    moved = sphere.transformed(shift.numpy())
    encoding = planner.encode(planner.prepare(sphere), T)
    a = encoding.field
    b = planner.encode(planner.prepare(moved), shift @ T).field
    assert torch.allclose(a, b, rtol=0.05, atol=0.02)
    # The later stages read the palm pose from the encoding: it is the pose the field was taken at.
    assert torch.equal(encoding.T_object_palm, T)


def test_with_config_keeps_the_planner_and_its_state(planner, sphere):
    class Marked(GraspPlanner):
        mark = "subclass state"

    marked = Marked(planner.gripper, planner.workspace, planner.cvae, planner.links_mapper, planner.cfg)
    marked.extra = [1, 2]
    changed = marked.with_config(dataclasses.replace(planner.cfg, force_closure=False))
    assert isinstance(changed, Marked) and changed.extra is marked.extra and changed.mark == "subclass state"
    assert not changed.cfg.force_closure and marked.cfg.force_closure
    # The benchmark's variants are built this way, so a planner factory's subclass is what runs.
    from goag.eval.benchmark import _with_config

    assert isinstance(_with_config(marked, {"contact_source": "random"}), Marked)


def test_a_prepared_object_serves_planners_with_its_field_settings(planner, sphere):
    prepared = planner.prepare(sphere)
    T = planner.sample_poses(sphere, 3, seed=6)
    other = planner.with_config(dataclasses.replace(planner.cfg, tau=0.5))
    assert torch.equal(other.encode(prepared, T).field, planner.encode(prepared, T).field)
    coarser = dataclasses.replace(planner.cfg.object_field, fine_spacing=0.008)
    refusing = planner.with_config(dataclasses.replace(planner.cfg, object_field=coarser))
    with pytest.raises(GoagError, match="prepared with other field settings"):
        refusing.encode(prepared, T)


def test_planning_a_prepared_object_gives_the_same_grasps(planner, sphere):
    once = planner.plan(sphere, num_grasps=2, seed=7)
    again = planner.plan(planner.prepare(sphere), num_grasps=2, seed=7)
    np.testing.assert_array_equal(once.q, again.q)
    np.testing.assert_array_equal(once.contact_links, again.contact_links)


def test_candidates_return_the_best_ranked_of_each_group(tiny_hand):
    from goag.plan.ranking import rank_score

    # Uncrossed fingers outrank force closure, which outranks no link deep in the object, which
    # outranks opposed contacts, which outrank the number of touching links.
    score = rank_score(
        torch.tensor([False, True, True, True, False, False]),
        torch.tensor([0.0, 0.003, 0.0, 0.0, 0.0, 0.0]),
        torch.tensor([0.0, 0.0, 0.004, 0.0, 0.0, 0.004]),
        torch.tensor([-1.0, 1.0, -1.0, -1.0, 0.1, 1.0]),
        torch.tensor([0, 5, 0, 1, 0, 5]),
        5,
    )
    assert score.argsort(descending=True).tolist() == [3, 2, 4, 0, 5, 1]
    with pytest.raises(GoagError, match="candidates"):
        PlannerConfig(candidates=0)


def test_planning_with_candidates_returns_the_best_of_each(planner, sphere):
    ranked = planner.with_config(dataclasses.replace(planner.cfg, candidates=3))
    T = planner.sample_poses(sphere, 2, seed=4)
    grasps = ranked.plan(sphere, palm_poses=T, seed=0)
    assert len(grasps) == 2 and "ranking" in grasps.timings
    # Each returned grasp is one of its pose's candidates, and the best ranked of them.
    every = planner.with_config(dataclasses.replace(planner.cfg, candidates=1))
    candidates = every.plan(sphere, palm_poses=T.repeat(3, 1, 1), seed=0)
    prepared = planner.prepare(sphere)
    score = planner.rank(
        prepared, torch.as_tensor(candidates.T_object_palm), torch.as_tensor(candidates.q)
    ).reshape(3, 2)
    chosen = planner.rank(prepared, torch.as_tensor(grasps.T_object_palm), torch.as_tensor(grasps.q))
    assert torch.allclose(chosen, score.amax(dim=0))
