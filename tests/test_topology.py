"""Hand topology (goag.hand.topology): finger chains, distal links and the default taxonomy."""

from __future__ import annotations

import pytest

from goag.errors import TaxonomyError
from goag.hand.gripper import Gripper
from goag.hand.taxonomy import Taxonomy
from goag.hand.topology import default_taxonomy, distal_links, finger_chains


def test_default_taxonomy_of_tiny_hand(tiny_hand: Gripper, tiny_taxonomy: Taxonomy) -> None:
    chains = finger_chains(tiny_hand)
    assert chains == {
        "finger1_proximal": ["finger1_proximal", "finger1_distal", "finger1_tip"],
        "finger2_proximal": ["finger2_proximal", "finger2_distal", "finger2_tip"],
        "thumb_proximal": ["thumb_proximal", "thumb_distal", "thumb_tip"],
    }
    assert distal_links(tiny_hand, chains["finger1_proximal"]) == ["finger1_distal", "finger1_tip"]
    regions = tiny_taxonomy.grasp_types
    assert regions["f23"].regions["thumb"].links == tuple(chains["thumb_proximal"])
    assert regions["f23"].regions["index"].links == tuple(chains["finger1_proximal"])  # nearer the thumb
    assert regions["f23"].regions["middle"].links == tuple(chains["finger2_proximal"])
    assert regions["c6"].regions["index"].links == ("finger1_distal", "finger1_tip")
    assert regions["c1"].regions["palm"].links == ("palm",)
    assert set(regions["f27"].regions) == {"upper_palm", "thumb", "index", "middle"}, "no ring finger"
    (part,) = regions["f29"].regions["upper_palm"].parts
    assert part.link == "palm" and part.min[2] == pytest.approx(0.0, abs=2e-3), (
        "upper half of the palm (z > 0)"
    )


def test_default_taxonomy_with_named_fingers(tiny_hand: Gripper) -> None:
    chains = finger_chains(tiny_hand)
    fingers = {
        "opp": chains["thumb_proximal"],
        "a": chains["finger2_proximal"],
        "b": chains["finger1_proximal"],
    }
    taxonomy = default_taxonomy(tiny_hand, fingers=fingers, thumb="opp")
    assert taxonomy.region_names("f34") == ["opp", "a"], "the first non-thumb finger takes the index role"
    with pytest.raises(TaxonomyError, match=r"fingers.b\[0\]: link 'finger1_proximal' is also in finger 'a'"):
        default_taxonomy(
            tiny_hand, fingers={"a": chains["finger1_proximal"], "b": chains["finger1_proximal"]}
        )
    with pytest.raises(TaxonomyError, match=r"fingers.a\[1\]: unknown link 'link_99'"):
        default_taxonomy(tiny_hand, fingers={"a": ["finger1_distal", "link_99"]})
    with pytest.raises(TaxonomyError, match="thumb: 'th' is not one of the fingers"):
        default_taxonomy(tiny_hand, fingers=fingers, thumb="th")
