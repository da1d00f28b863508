"""Object-agnostic training data: samples, determinism, the offline cache."""

import numpy as np
import pytest
import torch

from goag.hand.fields import distance_field
from goag.hand.gripper import Gripper
from goag.hand.topology import default_taxonomy
from goag.hand.workspace import Workspace
from goag.learn.data import CachedDataset, DataConfig, OnTheFlyDataset, SampleGenerator, build_cache

SMALL = DataConfig(sets_per_type=3, seeds_per_region=2)


@pytest.fixture
def generator(tiny_hand_folder):
    g = Gripper.load(tiny_hand_folder)
    ws = Workspace.build(g, num_points=256, num_configs=30, progress=False)
    return SampleGenerator(g, default_taxonomy(g), ws.points, SMALL)


def test_sample_shapes_and_ranges(generator):
    g = generator.gripper
    q = generator.sample_configurations(1, torch.Generator().manual_seed(0))[0]
    batch = generator.config_samples(q, torch.Generator().manual_seed(1))
    n = generator.samples_per_config
    assert n == len(generator.type_names) * 3
    assert batch["field"].shape == (n, 256) and batch["contact"].shape == (n, 256)
    assert batch["labels"].shape == (n, 256) and batch["labels"].dtype == torch.long
    assert batch["q"].shape == (n, g.num_joints)
    assert (batch["contact"] >= 0).all() and (batch["contact"] <= 1).all()
    # Min-max normalised: every sample reaches 1 somewhere.
    assert torch.allclose(batch["contact"].max(dim=1).values, torch.ones(n))
    labels = batch["labels"]
    assert ((labels == -1) | ((labels >= 0) & (labels < len(g.link_names)))).all()
    # Labels exactly where the contact value passes the threshold.
    assert torch.equal(labels >= 0, batch["contact"] > SMALL.label_threshold)


def test_contacts_lie_inside_the_admissible_regions(generator):
    q = generator.sample_configurations(1, torch.Generator().manual_seed(2))[0]
    for t in generator.type_names:
        mask = generator.taxonomy.type_mask(t)
        for patch in generator.contact_sets(q, t, torch.Generator().manual_seed(3)):
            assert mask[patch].all()


def test_labels_are_links_of_the_grasp_type(generator):
    q = generator.sample_configurations(1, torch.Generator().manual_seed(4))[0]
    batch = generator.config_samples(q, torch.Generator().manual_seed(5))
    link_index = generator.gripper.handprint.link_index
    for t, name in enumerate(generator.type_names):
        allowed = set(link_index[generator.taxonomy.type_mask(name)].tolist())
        rows = batch["labels"][batch["grasp_type"] == t]
        used = set(rows[rows >= 0].tolist())
        assert used <= allowed


def test_generation_is_deterministic_for_a_seed(generator):
    a = list(generator.batches(2, seed=7))
    b = list(generator.batches(2, seed=7))
    c = list(generator.batches(2, seed=8))
    for x, y in zip(a, b, strict=True):
        for k in x:
            assert torch.equal(x[k], y[k])
    assert not torch.equal(a[0]["contact"], c[0]["contact"])


def test_self_colliding_configurations_are_rejected(generator):
    q = generator.sample_configurations(50, torch.Generator().manual_seed(0))
    assert not generator.gripper.self_collision(q).any()


def test_paper_recipe_keeps_every_region(generator):
    gen = SampleGenerator(generator.gripper, generator.taxonomy, generator.basis, DataConfig(recipe="paper"))
    keep = gen._pick_regions(4, 5, torch.Generator().manual_seed(0))
    assert keep.all()
    release = generator._pick_regions(4, 200, torch.Generator().manual_seed(0))
    assert (release.sum(1) >= 2).all() and (release.sum(1) < 4).any()


def test_cache_round_trip_and_resume(generator, tmp_path):
    out = build_cache(generator, tmp_path / "a", 4, seed=1, configs_per_shard=2, progress=False)
    data = CachedDataset(out)
    assert len(data) == 4 * generator.samples_per_config
    item = data[0]
    assert item["field"].shape == (256,) and item["contact"].dtype == torch.float32
    narrow = data.only("contact", "labels")
    assert set(narrow[5]) == {"contact", "labels"} and torch.equal(narrow[5]["labels"], data[5]["labels"])
    assert set(data[5]) == set(CachedDataset.KEYS)  # the original keeps every key
    with pytest.raises(ValueError, match="unknown sample keys"):
        data.only("points")
    # Interrupt (remove one shard) and resume: the same files come back.
    first = np.load(out / "shard_00001.npz")["contact"].copy()
    (out / "shard_00001.npz").unlink()
    build_cache(generator, out, 4, seed=1, configs_per_shard=2, progress=False)
    assert np.array_equal(np.load(out / "shard_00001.npz")["contact"], first)
    # The cached values are the generated ones, quantised to 1/255.
    direct = next(generator.batches(2, seed=1 * 100_003 + 0))
    assert torch.allclose(data[0]["contact"], direct["contact"][0], atol=1 / 255)


def test_cache_refuses_other_settings(generator, tmp_path):
    build_cache(generator, tmp_path / "c", 2, seed=1, progress=False)
    with pytest.raises(ValueError, match=r"other inputs \(the recipe \(seed\) changed\)"):
        build_cache(generator, tmp_path / "c", 2, seed=2, progress=False)


def test_a_region_edit_makes_the_cached_data_stale(generator, tmp_path):
    lines: list[str] = []
    out = build_cache(generator, tmp_path / "e", 2, seed=1, progress=False, say=lines.append)
    before = np.load(out / "shard_00000.npz")["contact"].copy()
    build_cache(generator, out, 2, seed=1, progress=False, say=lines.append, replace_stale=True)
    assert lines == [f"data {out}: reusing its 2 configurations (made from the same inputs)"]
    taxonomy = generator.taxonomy.without_region("f34", "index")
    edited = SampleGenerator(generator.gripper, taxonomy, generator.basis, SMALL)
    assert edited.type_names == generator.type_names, "the same type names: only the regions differ"
    assert edited.taxonomy_hash != generator.taxonomy_hash
    with pytest.raises(ValueError, match=r"other inputs \(the taxonomy changed\)"):
        build_cache(edited, out, 2, seed=1, progress=False)
    build_cache(edited, out, 2, seed=1, progress=False, say=lines.append, replace_stale=True)
    assert lines[1] == f"data {out}: the taxonomy changed since it was made; generating it afresh"
    assert not np.array_equal(np.load(out / "shard_00000.npz")["contact"], before)
    assert CachedDataset(out).manifest["taxonomy_hash"] == edited.taxonomy_hash


def test_on_the_fly_dataset_yields_contract_items(generator):
    items = list(OnTheFlyDataset(generator, seed=0, num_configs=2))
    assert len(items) == 2 * generator.samples_per_config
    assert set(items[0]) == {"field", "contact", "labels", "q", "grasp_type"}


@pytest.mark.slow
def test_parallel_cache_equals_serial(generator, tmp_path):
    serial = build_cache(generator, tmp_path / "s", 4, seed=3, configs_per_shard=2, progress=False)
    parallel = build_cache(
        generator, tmp_path / "p", 4, seed=3, configs_per_shard=2, progress=False, workers=2
    )
    for name in ("shard_00000.npz", "shard_00001.npz"):
        assert np.array_equal(np.load(serial / name)["contact"], np.load(parallel / name)["contact"])


def test_each_grasp_type_conditions_on_its_own_links(generator):
    g = generator.gripper
    link_index = g.handprint.link_index
    palm = g.link_index(g.palm_link)
    q = generator.sample_configurations(1, torch.Generator().manual_seed(8))[0]
    batch = generator.config_samples(q, torch.Generator().manual_seed(9))
    points, normals = g.handprint_at(q[None])
    for t, name in enumerate(generator.type_names):
        own = generator.type_masks[t]
        allowed = set(link_index[generator.taxonomy.type_mask(name)].tolist())
        assert set(link_index[own].tolist()) == allowed  # every point of the type's links, no other
        expected = distance_field(points[:, own], normals[:, own], generator.basis, SMALL.fields)[0]
        assert torch.allclose(batch["field"][batch["grasp_type"] == t][0], expected, atol=1e-5)
    # A type without the palm sees no palm points, so its field differs from a palm type's in
    # front of the palm.
    without = [
        t
        for t, name in enumerate(generator.type_names)
        if not (link_index[generator.type_masks[t]] == palm).any()
    ]
    with_palm = [t for t in range(len(generator.type_names)) if t not in without]
    assert without and with_palm
    a = batch["field"][batch["grasp_type"] == without[0]][0]
    b = batch["field"][batch["grasp_type"] == with_palm[0]][0]
    assert (a - b).abs().max() > 0.1


def test_a_version_1_cache_is_refused(generator, tmp_path):
    import json

    build_cache(generator, tmp_path / "d", 1, progress=False)
    manifest = json.loads((tmp_path / "d" / "manifest.json").read_text())
    manifest["format"] = "goag-data/1"
    (tmp_path / "d" / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(ValueError, match="delete the folder and rebuild"):
        CachedDataset(tmp_path / "d")
