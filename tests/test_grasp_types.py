"""Grasps of a requested type: the typed CVAE, the type's links and joints, and the planner's use
of them (small untrained networks on the tiny hand; the shipped hands in test_pretrained.py)."""

import dataclasses

import numpy as np
import pytest
import torch
import trimesh
from conftest import typed_tiny_planner

from goag.errors import GoagError
from goag.hand.gripper import Gripper
from goag.hand.topology import default_taxonomy
from goag.hand.workspace import Workspace
from goag.learn.data import CachedDataset, SampleGenerator, build_cache, supertype_fields
from goag.models.cvae import CVAE, CVAEConfig
from goag.models.links_mapper import LinksMapperConfig
from goag.plan.objects import GraspObject
from goag.plan.planner import GraspPlanner, PlannerConfig


@pytest.fixture
def hand(tiny_hand_folder) -> Gripper:
    return Gripper.load(tiny_hand_folder)


@pytest.fixture
def typed_planner(hand):
    return typed_tiny_planner(hand)


@pytest.fixture(scope="module")
def sphere():
    return GraspObject.from_mesh(
        trimesh.creation.icosphere(radius=0.03), name="sphere", num_points=512, cache_dir=None
    )


def test_a_typed_cvae_reads_the_type_and_an_untyped_one_refuses_it():
    field = torch.rand(4, 64)
    z = torch.randn(4, 8)
    typed = CVAE(CVAEConfig(num_basis=64, latent_dim=8, hidden_dim=16, num_types=3)).eval()
    first = typed.decode(field, z, torch.zeros(4, dtype=torch.long))
    second = typed.decode(field, z, torch.full((4,), 2, dtype=torch.long))
    assert first.shape == (4, 64) and not torch.allclose(first, second)
    with pytest.raises(ValueError, match="grasp_type"):
        typed.decode(field, z)
    with pytest.raises(ValueError, match="index one of the 3 types"):
        typed.decode(field, z, torch.full((4,), 3, dtype=torch.long))
    samples = typed.sample(field, 5, torch.Generator().manual_seed(0), torch.ones(4, dtype=torch.long))
    assert samples.shape == (4, 5, 64)
    untyped = CVAE(CVAEConfig(num_basis=64, latent_dim=8, hidden_dim=16)).eval()
    with pytest.raises(ValueError, match="without grasp types"):
        untyped.decode(field, z, torch.zeros(4, dtype=torch.long))


def test_a_type_admits_its_links_and_closes_the_joints_that_move_them(hand):
    taxonomy = default_taxonomy(hand)
    pinch = taxonomy.admitted_links("f34")
    named = {name for name, on in zip(hand.link_names, pinch.tolist(), strict=True) if on}
    assert named == {f"{d}_{p}" for d in ("finger1", "thumb") for p in ("proximal", "distal", "tip")}
    joints = taxonomy.closing_joints("f34")
    assert [n for n, on in zip(hand.joint_names, joints.tolist(), strict=True) if on] == [
        "finger1_j1",
        "finger1_j2",
        "thumb_j1",
        "thumb_j2",
    ]
    assert bool(taxonomy.closing_joints("c1").all())


def test_supertype_fields_draw_only_fields_that_cover_the_samples_links(hand, tmp_path):
    taxonomy = default_taxonomy(hand)
    ws = Workspace.build(hand, num_points=128, num_configs=20, progress=False)
    generator = SampleGenerator(hand, taxonomy, ws.points)
    covers = supertype_fields(generator)
    names = generator.type_names
    assert bool(covers.diagonal().all())
    assert bool(covers[:, names.index("c1")].all()), "the power wrap's links include every type's"
    assert not bool(covers[names.index("c1"), names.index("f34")])
    folder = build_cache(generator, tmp_path / "data", 2, progress=False, say=lambda _: None)
    own = CachedDataset(folder)
    mixed = CachedDataset(folder, field_types=covers)
    torch.manual_seed(0)
    for i in range(0, len(own), 7):
        t = int(own.types[i])
        c = int(own.owner[i])
        field = mixed[i]["field"]
        assert torch.equal(own[i]["field"], own.fields[c, t].float())
        candidates = [u for u in range(len(names)) if covers[t, u]]
        assert any(torch.equal(field, own.fields[c, u].float()) for u in candidates)
    with pytest.raises(ValueError, match="field_types"):
        CachedDataset(folder, field_types=torch.zeros(len(names), len(names), dtype=torch.bool))


def test_a_typed_plan_gives_contacts_only_to_the_types_links_and_closes_only_its_fingers(
    typed_planner, sphere
):
    planner = typed_planner
    grasps = planner.plan(sphere, 6, seed=1, grasp_type="f34")
    assert grasps.grasp_type == "f34"
    admitted = planner.taxonomy.admitted_links("f34").cpu().numpy()
    labels = grasps.contact_links[grasps.contact_valid]
    assert len(labels) > 0 and admitted[labels].all()
    # The same poses and latent draws without closing: the joints outside the type stay where the
    # optimiser left them, or back out of the object (never further closed).
    unclosed = planner.with_config(dataclasses.replace(planner.cfg, closing=None))
    unclosed = unclosed.plan(sphere, 6, seed=1, grasp_type="f34")
    held = ~planner.taxonomy.closing_joints("f34").cpu().numpy()
    sign = np.array([planner.gripper.closing_directions[n] for n in planner.gripper.joint_names])
    moved = (grasps.q - unclosed.q) * sign
    assert (moved[:, held] <= 1e-6).all()


def test_without_a_type_every_link_may_take_contacts_and_the_type_is_recorded_as_none(typed_planner, sphere):
    grasps = typed_planner.plan(sphere, 4, seed=0)
    assert grasps.grasp_type is None and len(grasps) == 4


def test_the_mixture_draws_a_type_with_each_latent_and_decodes_it_again_when_given(typed_planner, sphere):
    """The workbench keeps a prediction's latent while the palm moves: in the mixture the latent is
    z with the type drawn for it, so decoding it again must give the same field."""
    prepared = typed_planner.prepare(sphere)
    enc = typed_planner.encode(prepared, typed_planner.sample_poses(sphere, 16, seed=2))
    first = typed_planner.predict_contacts(enc, torch.Generator().manual_seed(0))
    assert first.grasp_type.shape == (16,) and len(set(first.grasp_type.tolist())) > 1
    again = typed_planner.predict_contacts(
        enc, torch.Generator().manual_seed(5), z=first.z, mixture_type=first.grasp_type
    )
    assert torch.equal(again.contact, first.contact)
    redrawn = typed_planner.predict_contacts(enc, torch.Generator().manual_seed(5), z=first.z)
    assert not torch.equal(redrawn.grasp_type, first.grasp_type)
    asked = typed_planner.encode(prepared, enc.T_object_palm, grasp_type="f34")
    f34 = typed_planner.type_index("f34")
    assert (typed_planner.predict_contacts(asked, z=first.z).grasp_type == f34).all()


def test_an_unknown_type_and_a_type_for_an_untyped_cvae_are_refused(typed_planner, hand, sphere):
    with pytest.raises(GoagError, match=r"unknown grasp type 'f99'.*c1, c6"):
        typed_planner.plan(sphere, 2, grasp_type="f99")
    untyped = GraspPlanner(
        hand,
        typed_planner.workspace,
        CVAE(CVAEConfig(num_basis=256, latent_dim=8, hidden_dim=32)),
        typed_planner.links_mapper,
        typed_planner.cfg,
        typed_planner.taxonomy,
    )
    assert untyped.grasp_types == typed_planner.grasp_types
    with pytest.raises(GoagError, match="trained without grasp types"):
        untyped.plan(sphere, 2, grasp_type="f34")
    with pytest.raises(GoagError, match="card names"):
        GraspPlanner(
            hand, untyped.workspace, typed_planner.cvae, untyped.links_mapper, untyped.cfg, untyped.taxonomy
        )


def test_typed_random_contacts_lie_where_the_types_links_reach(typed_planner, sphere):
    planner = typed_planner.with_config(dataclasses.replace(typed_planner.cfg, contact_source="random"))
    prepared = planner.prepare(sphere)
    enc = planner.encode(prepared, planner.sample_poses(sphere, 4, seed=0), "f34")
    reach = planner.type_reach(enc.grasp_type)
    assert reach.shape == (4, 256) and 0 < int(reach[0].sum()) < 256
    contact = planner.predict_contacts(enc, torch.Generator().manual_seed(0)).contact
    assert bool((contact[~reach] == 0).all()) and bool((contact[reach] > 0).any())
    grasps = planner.plan(sphere, 3, seed=0, grasp_type="f34")
    admitted = planner.taxonomy.admitted_links("f34").cpu().numpy()
    assert admitted[grasps.contact_links[grasps.contact_valid]].all()


@pytest.mark.slow
def test_an_annotators_edit_of_a_types_region_is_followed_after_a_brief_retraining(
    tiny_hand_folder, tmp_path, monkeypatch
):
    """The annotator's loop: the pinch (f34) of thumb and finger1 becomes thumb and finger2 in the
    taxonomy; after `goag train` again, the pinch's predicted contacts move to finger2. Measured
    by the links the links mapper gives them unmasked, so both retrained networks must follow."""
    from goag import paths
    from goag.hand.taxonomy import Taxonomy
    from goag.learn.data import DataConfig
    from goag.learn.recipe import TrainingRecipe, train_gripper

    with open(tiny_hand_folder / "gripper.toml", "a") as f:
        f.write("workspace_points = 256\nworkspace_configs = 40\n")
    hand = Gripper.load(tiny_hand_folder)
    default_taxonomy(hand).save(tiny_hand_folder / "taxonomy.json")
    monkeypatch.setattr(paths, "CACHE_DIR", tmp_path / "cache")
    recipe = TrainingRecipe(
        gripper=str(tiny_hand_folder),
        train_configs=150,
        val_configs=2,
        data=DataConfig(sets_per_type=4, seeds_per_region=2),
        cvae=CVAEConfig(latent_dim=8, hidden_dim=64, free_bits=0.5),
        links_mapper=LinksMapperConfig(num_points=32, point_features=1),
        cvae_epochs=20,
        batch_size=32,
        links_mapper_steps=200,
        links_mapper_batch_size=16,
        progress=False,
    )
    sphere = GraspObject.from_mesh(
        trimesh.creation.icosphere(radius=0.03), name="sphere", num_points=512, cache_dir=None
    )

    def finger2_share() -> float:
        cfg = PlannerConfig(max_contacts=32, top_k=16, candidates=1)
        planner = GraspPlanner.from_pretrained(str(tiny_hand_folder), cfg)
        enc = planner.encode(planner.prepare(sphere), planner.sample_poses(sphere, 64, seed=0), "f34")
        selection = planner.select_contacts(planner.predict_contacts(enc, torch.Generator().manual_seed(0)))
        names = [
            planner.gripper.link_names[i] for i in planner.map_links(selection)[selection.valid].tolist()
        ]
        first, second = (sum(n.startswith(f) for n in names) for f in ("finger1", "finger2"))
        return second / max(first + second, 1)

    train_gripper(recipe)
    before = finger2_share()
    edited = Taxonomy.for_gripper(hand).with_region_links(
        "f34",
        "index",
        add=["finger2_proximal", "finger2_distal", "finger2_tip"],
        remove=["finger1_proximal", "finger1_distal", "finger1_tip"],
    )
    edited.save(tiny_hand_folder / "taxonomy.json")
    train_gripper(recipe)
    after = finger2_share()
    assert before < 0.2 and after > before + 0.3, (before, after)


def test_the_palm_of_a_type_that_does_not_admit_it_stands_off_the_hull(typed_planner, sphere):
    planner = typed_planner
    assert planner.admits_palm("c1") and not planner.admits_palm("f34")
    on_hull = planner.sample_poses(sphere, 8, seed=3)
    assert torch.equal(planner.sample_poses(sphere, 8, seed=3, grasp_type="c1"), on_hull)
    pinch = planner.sample_poses(sphere, 8, seed=3, grasp_type="f34")
    normal = torch.tensor(planner.gripper.config.palm_normal, dtype=torch.float32)
    normal = normal / normal.norm()
    back = ((on_hull[:, :3, 3] - pinch[:, :3, 3])[:, None, :] @ on_hull[:, :3, :3]).squeeze(1)
    assert torch.allclose(back, planner.cfg.palm_standoff * normal.expand(8, 3), atol=1e-6)
    assert torch.equal(pinch[:, :3, :3], on_hull[:, :3, :3])
    with pytest.raises(GoagError, match="palm_standoff"):
        PlannerConfig(palm_standoff=-0.01)
