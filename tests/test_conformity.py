"""Type conformity: the Tversky index on hand-made link sets, the reached type's tie-breaks, and
the touching links of grasps of the tiny hand (hand-placed and planned)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import trimesh
from conftest import typed_tiny_planner

from goag.errors import GoagError
from goag.eval.conformity import (
    ConformitySettings,
    grasp_conformity,
    reached_types,
    tversky_index,
)
from goag.hand.gripper import Gripper
from goag.hand.topology import default_taxonomy
from goag.plan.closing import link_distances
from goag.plan.grasps import Grasps
from goag.plan.objects import GraspObject

LINKS = "abcdefghijklmn"


def _sets(*members: str) -> torch.Tensor:
    """(B, L) bool over :data:`LINKS`, one row per string of member letters."""
    return torch.tensor([[c in m for c in LINKS] for m in members])


def test_tversky_index_of_hand_made_sets():
    admitted = _sets("abc")[0]
    touching = _sets("abc", "ab", "abd", "a", "d", "", "abcd")
    got = tversky_index(touching, admitted).tolist()
    # |X∩Y| / (|X∩Y| + 1·|X\Y| + 0.2·|Y\X|)
    expected = [1.0, 2 / 2.2, 2 / 3.2, 1 / 1.4, 0.0, 0.0, 3 / 4]
    assert got == pytest.approx(expected, abs=1e-12)
    assert tversky_index(touching, admitted).dtype == torch.float64
    # A missing link costs a fifth of an extra one; β = α gives the symmetric (Jaccard) index.
    assert tversky_index(_sets("ab"), _sets("abc")) > tversky_index(_sets("abcd"), _sets("abc"))
    jaccard = tversky_index(_sets("abd"), _sets("abc"), alpha=1.0, beta=1.0)
    assert jaccard.item() == pytest.approx(2 / 4)
    assert tversky_index(_sets(""), _sets("")[0]).item() == 0.0  # nothing touches, nothing admitted
    per_grasp = tversky_index(_sets("ab", "ab"), _sets("ab", "abcde"))
    assert per_grasp.tolist() == pytest.approx([1.0, 2 / 2.6])
    with pytest.raises(ValueError, match="touching must be"):
        tversky_index(_sets("ab")[0], admitted)


def test_the_reached_type_fits_best_and_ties_go_to_the_narrower_type():
    # X = {a, b}: "wide" (12 links, 10 missing) and "one" ({a}, one extra) both score 0.5.
    types = _sets("abcdefghijkl", "a", "ab", "cd")
    wide, one, pair, other = range(4)
    touching = _sets("ab", "a", "ab" + "cdefghijkl", "", "m")
    assert tversky_index(touching[:1], types[wide]).item() == pytest.approx(0.5)
    assert tversky_index(touching[:1], types[one]).item() == pytest.approx(0.5)
    assert reached_types(touching, types).tolist() == [pair, one, wide, -1, -1]
    without_pair = types[[wide, one, other]]
    # Tied at 0.5: the type with fewer links, though it comes later.
    assert reached_types(touching[:1], without_pair).tolist() == [1]
    # Tied in S and size: the first.
    assert reached_types(_sets("e"), _sets("ae", "be")).tolist() == [0]
    with pytest.raises(ValueError, match="T >= 1"):
        reached_types(touching, types[:0])


def test_settings_are_the_issues_and_refuse_nonsense():
    s = ConformitySettings()
    assert (s.touch, s.alpha, s.beta, s.threshold) == (0.005, 1.0, 0.2, 0.5)
    with pytest.raises(GoagError, match="threshold"):
        ConformitySettings(threshold=1.5)
    with pytest.raises(GoagError, match="alpha and beta"):
        ConformitySettings(beta=-0.1)


@pytest.fixture
def hand(tiny_hand_folder) -> Gripper:
    return Gripper.load(tiny_hand_folder)


def _grasps(hand: Gripper, T: np.ndarray, q: np.ndarray, grasp_type: str | None) -> Grasps:
    """Hand-placed grasps: only the pose and joints matter to conformity."""
    B = len(T)
    zeros = np.zeros(B)
    return Grasps(
        gripper=hand.name,
        object_name="bead",
        joint_names=list(hand.joint_names),
        link_names=list(hand.link_names),
        T_object_palm=T,
        q=q,
        contacts=np.zeros((B, 0, 3)),
        contact_valid=np.zeros((B, 0), dtype=bool),
        contact_links=np.zeros((B, 0), dtype=np.int64),
        force_closure=np.zeros(B, dtype=bool),
        force_closure_checked=False,
        force_closure_tries=np.zeros(B, dtype=np.int64),
        energies={},
        max_penetration=zeros,
        contact_distance=zeros,
        grasp_type=grasp_type,
    )


def test_a_bead_at_one_fingertip_touches_that_link_only(hand):
    """The straight tiny hand with a 1 cm bead 2 mm above finger1's tip, and the same hand 5 cm
    further off: {finger1_tip}, then nothing."""
    taxonomy = default_taxonomy(hand)
    bead = trimesh.creation.icosphere(radius=0.01)
    bead.apply_translation((0.0, 0.025, 0.095 + 0.008 + 0.012))  # tip centre z 0.095, radius 8 mm
    obj = GraspObject.from_mesh(bead, name="bead", num_points=256, cache_dir=None)
    T = np.stack([np.eye(4), np.eye(4)])
    T[1, 2, 3] = -0.05
    q = np.zeros((2, len(hand.joint_names)))
    pinch = grasp_conformity(hand, obj, _grasps(hand, T, q, "f34"), taxonomy)
    assert pinch.touching.shape == (2, len(hand.link_names))
    touched = [
        [n for n, on in zip(hand.link_names, row, strict=True) if on] for row in pinch.touching.tolist()
    ]
    assert touched == [["finger1_tip"], []]
    # f34 admits finger1's and the thumb's 3 links each: S = 1 / (1 + 0.2 · 5) = 0.5, which conforms.
    assert pinch.tversky.tolist() == pytest.approx([0.5, 0.0])
    assert pinch.conforms.tolist() == [True, False]
    # c6 (the 3 distal links and tips) and f34 both score 0.5 with 6 links: c6 comes first.
    assert pinch.reached_type == ["c6", None]
    wrap = grasp_conformity(hand, obj, _grasps(hand, T, q, "c1"), taxonomy)
    assert wrap.tversky[0] == pytest.approx(1 / (1 + 0.2 * 9)) and not wrap.conforms.any()
    assert wrap.reached_type == pinch.reached_type  # the reached type ignores the asked one
    stricter = grasp_conformity(
        hand, obj, _grasps(hand, T, q, "f34"), taxonomy, ConformitySettings(touch=0.001)
    )
    assert not stricter.touching.any() and stricter.reached_type == [None, None]
    mixture = grasp_conformity(hand, obj, _grasps(hand, T, q, None), taxonomy)
    assert np.isnan(mixture.tversky).all() and not mixture.conforms.any()
    with pytest.raises(GoagError, match="unknown grasp type 'f99'.*c1, c6"):
        grasp_conformity(hand, obj, _grasps(hand, T, q, "f99"), taxonomy)


def test_planned_grasps_are_scored_on_their_link_distances(hand):
    torch.set_num_threads(1)
    planner = typed_tiny_planner(hand)
    sphere = GraspObject.from_mesh(
        trimesh.creation.icosphere(radius=0.03), name="sphere", num_points=512, cache_dir=None
    )
    grasps = planner.plan(sphere, 4, seed=1, grasp_type="f34")
    assert planner.taxonomy is not None
    scored = grasp_conformity(hand, sphere, grasps, planner.taxonomy)
    depth = link_distances(
        hand,
        sphere,
        torch.as_tensor(grasps.T_object_palm, dtype=torch.float32),
        torch.as_tensor(grasps.q, dtype=torch.float32),
    )
    assert np.array_equal(scored.touching, (depth <= 0.005).numpy())
    admitted = planner.taxonomy.admitted_links("f34").numpy()
    names = planner.taxonomy.grasp_type_names
    for x, s, conforms, reached in zip(
        scored.touching, scored.tversky, scored.conforms, scored.reached_type, strict=True
    ):
        both, extra, missing = (x & admitted).sum(), (x & ~admitted).sum(), (~x & admitted).sum()
        assert s == pytest.approx(both / (both + extra + 0.2 * missing))
        assert conforms == (s >= 0.5)
        if reached is None:
            assert not x.any()
        else:
            best = max(
                tversky_index(torch.as_tensor(x)[None], planner.taxonomy.admitted_links(n)).item()
                for n in names
            )
            assert (
                tversky_index(torch.as_tensor(x)[None], planner.taxonomy.admitted_links(reached)).item()
                == best
            )
