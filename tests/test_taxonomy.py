"""Grasp taxonomies (goag.hand.taxonomy): files, masks, editing; and the default types built from
the hand topology (goag.hand.topology)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch

from goag.errors import TaxonomyError
from goag.hand.gripper import Gripper
from goag.hand.taxonomy import FORMAT, GraspType, Part, Region, Taxonomy, handprint_hash
from goag.hand.topology import DEFAULT_TYPES, default_taxonomy, finger_chains

SHIPPED = ("allegro", "barrett", "shadow")

# The finger each shipped hand's chains start at (scripts/make_default_taxonomies.py).
FINGER_STARTS = {
    "allegro": {"index": "link_0.0", "middle": "link_4.0", "ring": "link_8.0", "thumb": "link_12.0"},
    "barrett": {"index": "bh_finger_11_link", "middle": "bh_finger_21_link", "thumb": "bh_finger_31_link"},
    "shadow": {
        "index": "ffknuckle",
        "middle": "mfknuckle",
        "ring": "rfknuckle",
        "little": "lfmetacarpal",
        "thumb": "thbase",
    },
}


# Files --------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_file_round_trip_is_byte_exact(name: str, load_gripper, tmp_path: Path) -> None:
    gripper = load_gripper(name)
    source = gripper.folder / "taxonomy.json"
    taxonomy = Taxonomy.load(source, gripper)
    taxonomy.save(tmp_path / "t.json")
    assert (tmp_path / "t.json").read_bytes() == source.read_bytes()
    assert Taxonomy.load(tmp_path / "t.json", gripper) == taxonomy
    # The canonical writer reproduces the shipped (canonical) file too.
    assert taxonomy.to_json() == source.read_text()


def test_round_trip_of_built_and_edited_taxonomy(tiny_taxonomy: Taxonomy, tmp_path: Path) -> None:
    edited = tiny_taxonomy.with_region_points("f34", "thumb", add=[0, 1, 2])
    for i, taxonomy in enumerate((tiny_taxonomy, edited)):
        path = tmp_path / f"t{i}.json"
        taxonomy.save(path)
        loaded = Taxonomy.load(path, taxonomy.gripper)
        assert loaded == taxonomy
        loaded.save(tmp_path / f"again{i}.json")
        assert (tmp_path / f"again{i}.json").read_bytes() == path.read_bytes()
    assert not list(tmp_path.glob("*.tmp")), "atomic save leaves no temporary file"


def test_hand_formatted_file_is_saved_back_unchanged(tiny_hand: Gripper, tmp_path: Path) -> None:
    text = (
        '{"format": "goag-taxonomy/1", "grasp_types": {"pinch": {"regions": {\n'
        '   "a": {"links": ["finger1_distal"], "parts": [{"link": "palm", "min": [0, -1, -1], "max": [1, 1, 1]}]}}}}}'
    )
    (tmp_path / "in.json").write_text(text)
    taxonomy = Taxonomy.load(tmp_path / "in.json", tiny_hand)
    taxonomy.save(tmp_path / "out.json")
    assert (tmp_path / "out.json").read_text() == text
    # Edited, it is written in the canonical form, with the same content.
    canonical = taxonomy.with_type("pinch", taxonomy.grasp_types["pinch"].regions)
    assert Taxonomy.from_json(canonical.to_json(), tiny_hand).grasp_types == taxonomy.grasp_types


def test_malformed_file_lists_every_problem(tiny_hand: Gripper, tmp_path: Path) -> None:
    doc = {
        "format": "goag-taxonomy/0",
        "colour": "red",
        "grasp_types": {
            "f34": {
                "description": "pinch",
                "regions": {
                    "thumb": {"links": ["thumb_distal", "link_99"]},
                    "index": {"parts": [{"link": "finger1_distal", "min": [0.1, 0, 0], "max": [0, 1, 1]}]},
                    "pad": {"links": ["mount"], "add_points": [-3], "shape": "round"},
                    "far": {"parts": [{"link": "palm", "min": [1, 1, 1], "max": [2, 2, 2]}]},
                    "none": {},
                },
            },
            "c1": {"regions": {}},
            "c6": {"regions": {"tips": {"remove_points": [5000]}}},
        },
    }
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(doc, indent=2))
    with pytest.raises(TaxonomyError) as info:
        Taxonomy.load(path, tiny_hand)
    message = str(info.value)
    expected = [
        str(path),
        "format: must be 'goag-taxonomy/1'",
        "(top level): unknown key 'colour'",
        "grasp_types.f34.regions.thumb.links[1]: unknown link 'link_99' (links: palm, ",
        "grasp_types.f34.regions.index.parts[0]: min [0.1, 0.0, 0.0] exceeds max",
        "grasp_types.f34.regions.pad: unknown key 'shape'",
        "grasp_types.f34.regions.pad.links[0]: link 'mount' carries no geometry",
        "grasp_types.f34.regions.pad.add_points[0]: must be a handprint point index",
        "grasp_types.f34.regions.far.parts[0]: the box [1.0, 1.0, 1.0]..[2.0, 2.0, 2.0] holds no handprint point",
        "grasp_types.f34.regions.none: selects nothing",
        "grasp_types.c1.regions: must be a non-empty object",
        "grasp_types.c6.regions.tips.remove_points: indices [5000] are out of range",
        "handprint_hash: missing, but grasp_types.c6.regions.tips names handprint points by index",
    ]
    for fragment in expected:
        assert fragment in message, f"missing {fragment!r} in:\n{message}"
    assert "12 problems" in message


def test_json_syntax_error_names_line_and_column(tiny_hand: Gripper, tmp_path: Path) -> None:
    path = tmp_path / "broken.json"
    path.write_text('{\n  "format": "goag-taxonomy/1",\n  "grasp_types": {,}\n}\n')
    with pytest.raises(TaxonomyError, match=r"broken.json:3:19: not valid JSON"):
        Taxonomy.load(path, tiny_hand)


def test_missing_file(tiny_hand: Gripper, tmp_path: Path) -> None:
    with pytest.raises(TaxonomyError, match="no taxonomy file"):
        Taxonomy.load(tmp_path / "nope.json", tiny_hand)


# Shipped taxonomies and masks -----------------------------------------------------------------


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_taxonomy_types_and_regions(name: str, load_gripper) -> None:
    gripper = load_gripper(name)
    taxonomy = Taxonomy.for_gripper(gripper)
    assert taxonomy.grasp_type_names == list(DEFAULT_TYPES)
    n = len(gripper.handprint.points)
    for type_name in taxonomy.grasp_type_names:
        assert taxonomy.type_mask(type_name).shape == (n,)
        for region_name in taxonomy.region_names(type_name):
            mask = taxonomy.region_mask(type_name, region_name)
            assert mask.dtype == torch.bool and mask.shape == (n,)
            assert mask.any(), f"{name} {type_name}.{region_name} is empty"
    fingers = set(FINGER_STARTS[name])
    assert set(taxonomy.region_names("f23")) == fingers
    assert set(taxonomy.region_names("c1")) == fingers | {"palm"}
    assert set(taxonomy.region_names("f34")) == {"thumb", "index"}
    assert set(taxonomy.region_names("f29")) == {"upper_palm", "thumb", "index", "middle"}
    assert set(taxonomy.region_names("f27")) == {"upper_palm"} | (fingers - {"little"})
    # The power wrap covers the whole handprint; the pads are a strict part of the fingers.
    assert taxonomy.type_mask("c1").all()
    c6, f23 = taxonomy.type_mask("c6"), taxonomy.type_mask("f23")
    assert torch.all(f23[c6]) and c6.sum() < f23.sum()


@pytest.mark.parametrize("name", SHIPPED)
def test_masks_select_only_their_links_and_parts(name: str, load_gripper) -> None:
    gripper = load_gripper(name)
    taxonomy = Taxonomy.for_gripper(gripper)
    hp = gripper.handprint
    for type_name, gtype in taxonomy.grasp_types.items():
        for region_name, region in gtype.regions.items():
            mask = taxonomy.region_mask(type_name, region_name)
            links = {gripper.link_index(lk) for lk in region.links}
            whole = torch.isin(hp.link_index, torch.tensor(sorted(links) or [-1]))
            in_part = torch.zeros_like(mask)
            for part in region.parts:
                inside = ((hp.points >= torch.tensor(part.min)) & (hp.points <= torch.tensor(part.max))).all(
                    1
                )
                in_part |= inside & (hp.link_index == gripper.link_index(part.link))
            assert torch.equal(mask, whole | in_part), f"{name} {type_name}.{region_name}"


def test_upper_palm_is_the_half_nearer_the_fingers(load_gripper) -> None:
    for name, axis, sign in (("allegro", 2, 1), ("shadow", 2, 1)):
        gripper = load_gripper(name)
        taxonomy = Taxonomy.for_gripper(gripper)
        palm = taxonomy.region_mask("c1", "palm")
        upper = taxonomy.region_mask("f29", "upper_palm")
        assert torch.all(palm[upper])
        assert 0.4 < upper.sum() / palm.sum() < 0.6
        z = gripper.handprint.points[:, axis] * sign
        assert z[upper].min() >= z[palm & ~upper].max() - 1e-4


@pytest.mark.parametrize("name", SHIPPED)
def test_auto_detected_fingers_match_the_named_ones(name: str, load_gripper) -> None:
    gripper = load_gripper(name)
    chains = finger_chains(gripper)
    auto = default_taxonomy(gripper)
    for finger, start in FINGER_STARTS[name].items():
        assert auto.grasp_types["f23"].regions[finger].links == tuple(chains[start])


def test_region_and_type_lookup_errors(tiny_taxonomy: Taxonomy) -> None:
    with pytest.raises(TaxonomyError, match=r"unknown grasp type 'zz' \(types: c1, c6"):
        tiny_taxonomy.region_mask("zz", "thumb")
    with pytest.raises(TaxonomyError, match="has no region 'little'"):
        tiny_taxonomy.region_mask("c1", "little")


# Editing ------------------------------------------------------------------------------------


def test_with_region_points(tiny_taxonomy: Taxonomy) -> None:
    before = tiny_taxonomy.region_mask("f34", "thumb")
    outside = torch.nonzero(~before).flatten()[:3].tolist()
    inside = torch.nonzero(before).flatten()[:2].tolist()
    edited = tiny_taxonomy.with_region_points("f34", "thumb", add=outside, remove=inside)
    after = edited.region_mask("f34", "thumb")
    expected = before.clone()
    expected[outside] = True
    expected[inside] = False
    assert torch.equal(after, expected)
    region = edited.grasp_types["f34"].regions["thumb"]
    assert region.add_points == tuple(sorted(outside)) and region.remove_points == tuple(sorted(inside))
    assert edited.handprint_hash == handprint_hash(tiny_taxonomy.gripper)
    assert torch.equal(tiny_taxonomy.region_mask("f34", "thumb"), before), "the original is unchanged"
    assert tiny_taxonomy.handprint_hash is None
    # Undoing the edit returns to the plain region (and drops the hash).
    undone = edited.with_region_points("f34", "thumb", add=inside, remove=outside)
    assert undone == tiny_taxonomy
    with pytest.raises(TaxonomyError, match="selects no handprint point"):
        tiny_taxonomy.with_region_points("f34", "thumb", remove=torch.nonzero(before).flatten())
    with pytest.raises(TaxonomyError, match="not a handprint point index"):
        tiny_taxonomy.with_region_points("f34", "thumb", add=[10**6])
    with pytest.raises(TaxonomyError, match="both added and removed"):
        tiny_taxonomy.with_region_points("f34", "thumb", add=[1], remove=[1])


def test_with_region_links_and_parts(tiny_taxonomy: Taxonomy) -> None:
    gripper = tiny_taxonomy.gripper
    edited = tiny_taxonomy.with_region_links("f34", "thumb", add=["palm"], remove=["thumb_tip"])
    assert edited.grasp_types["f34"].regions["thumb"].links == ("thumb_proximal", "thumb_distal", "palm")
    mask = edited.region_mask("f34", "thumb")
    assert mask[gripper.handprint.link_index == gripper.link_index("palm")].all()
    assert not mask[gripper.handprint.link_index == gripper.link_index("thumb_tip")].any()
    new = edited.with_region_links("f34", "extra", add=["finger2_tip"])
    assert new.region_names("f34") == ["thumb", "index", "extra"]
    with pytest.raises(TaxonomyError, match=r"unknown link 'nope' \(links: palm"):
        tiny_taxonomy.with_region_links("f34", "thumb", add=["nope"])
    box = Part("palm", (0.0, -1.0, 0.0), (1.0, 1.0, 1.0))
    parted = tiny_taxonomy.with_region_parts("f34", "thumb", [box])
    palm_upper = (gripper.handprint.link_index == gripper.link_index("palm")) & (
        gripper.handprint.points[:, 2] >= 0
    )
    thumb = tiny_taxonomy.region_mask("f34", "thumb")
    assert torch.equal(parted.region_mask("f34", "thumb"), thumb | palm_upper)
    with pytest.raises(TaxonomyError, match="holds no handprint point"):
        tiny_taxonomy.with_region_parts("f34", "thumb", [Part("palm", (5.0, 5.0, 5.0), (6.0, 6.0, 6.0))])


def test_type_editing(tiny_taxonomy: Taxonomy) -> None:
    names = tiny_taxonomy.grasp_type_names
    added = tiny_taxonomy.with_type("lateral", {"side": Region(links=("finger1_distal",))}, "a lateral pinch")
    assert added.grasp_type_names == [*names, "lateral"]
    assert added.grasp_types["lateral"] == GraspType(
        {"side": Region(links=("finger1_distal",))}, "a lateral pinch"
    )
    renamed = added.renamed_type("f34", "pinch")
    assert renamed.grasp_type_names == [("pinch" if n == "f34" else n) for n in [*names, "lateral"]]
    assert torch.equal(renamed.type_mask("pinch"), added.type_mask("f34"))
    removed = renamed.without_type("lateral")
    assert "lateral" not in removed.grasp_type_names and "lateral" in renamed.grasp_type_names
    replaced = tiny_taxonomy.with_type("f34", {"tip": Region(links=("thumb_tip",))})
    assert replaced.grasp_type_names == names
    assert replaced.grasp_types["f34"].description == DEFAULT_TYPES["f34"]
    with pytest.raises(TaxonomyError, match="a grasp type 'c1' exists"):
        tiny_taxonomy.renamed_type("f34", "c1")
    with pytest.raises(TaxonomyError, match="invalid grasp type name"):
        tiny_taxonomy.renamed_type("f34", "two words")
    with pytest.raises(TaxonomyError, match="unknown grasp type"):
        tiny_taxonomy.without_type("zz")
    with pytest.raises(TaxonomyError, match="needs at least one region"):
        tiny_taxonomy.with_type("empty", {})
    single = tiny_taxonomy
    for name in names[1:]:
        single = single.without_type(name)
    with pytest.raises(TaxonomyError, match="at least one grasp type"):
        single.without_type(names[0])


def test_point_edits_check_the_handprint_hash(
    tiny_taxonomy: Taxonomy, tiny_hand_folder: Path, tmp_path: Path
) -> None:
    edited = tiny_taxonomy.with_region_points("c6", "thumb", add=[0])
    path = tmp_path / "edited.json"
    edited.save(path)
    doc = json.loads(path.read_text())
    assert doc["format"] == FORMAT and doc["handprint_hash"] == handprint_hash(tiny_taxonomy.gripper)
    # The same gripper with a resampled handprint (another seed): the indices mean other points.
    toml = tiny_hand_folder / "gripper.toml"
    toml.write_text(toml.read_text() + "seed = 5\n")
    resampled = Gripper.load(tiny_hand_folder)
    with pytest.raises(TaxonomyError, match=r"handprint_hash: '[0-9a-f]+' is not this gripper's handprint"):
        Taxonomy.load(path, resampled)
    # Without point edits the taxonomy does not depend on the handprint sampling.
    tiny_taxonomy.save(tmp_path / "plain.json")
    assert Taxonomy.load(tmp_path / "plain.json", resampled).grasp_types == tiny_taxonomy.grasp_types
    del doc["handprint_hash"]
    path.write_text(json.dumps(doc))
    with pytest.raises(TaxonomyError, match="handprint_hash: missing"):
        Taxonomy.load(path, tiny_taxonomy.gripper)
