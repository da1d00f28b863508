"""Authoring heuristics (goag.hand.derive): palm normal, palm point and closing directions."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from goag.hand.derive import (
    derived_closing_directions,
    derived_palm_center,
    guess_palm_normal,
    palm_clearance,
)
from goag.hand.gripper import Gripper


def test_guessed_palm_normal_of_tiny_hand(tiny_hand: Gripper) -> None:
    guess = guess_palm_normal(tiny_hand)
    np.testing.assert_array_equal(guess.normal, [1.0, 0.0, 0.0])
    assert guess.measured[0] > 0.95
    assert guess.fingers == ["finger1_proximal", "finger2_proximal"], "the thumb is left out"


@pytest.mark.parametrize(
    ("name", "normal"), [("allegro", [1, 0, 0]), ("barrett", [0, 0, 1]), ("shadow", [0, -1, 0])]
)
def test_guessed_palm_normal_of_shipped_hands(name: str, normal: list[float], load_gripper) -> None:
    np.testing.assert_array_equal(guess_palm_normal(load_gripper(name)).normal, normal)


def test_derived_palm_center_clears_the_open_hand(tiny_hand: Gripper) -> None:
    center = derived_palm_center(tiny_hand)
    placed = tiny_hand.with_config(replace(tiny_hand.config, palm_center=tuple(float(v) for v in center)))
    clearance, link = palm_clearance(placed)
    assert link and abs(clearance) <= 1e-6, "the open hand reaches the derived point, not past it"
    # A point 5 mm behind it: the hand reaches 5 mm in front of that one.
    behind = center - 0.005 * tiny_hand.palm_normal
    moved = tiny_hand.with_config(replace(tiny_hand.config, palm_center=tuple(float(v) for v in behind)))
    assert palm_clearance(moved)[0] == pytest.approx(0.005, abs=1e-6)


def test_palm_clearance_counts_the_palm_anywhere(tiny_hand: Gripper) -> None:
    # palm_center moved 0.1 m sideways, off the palm and away from the fingers: the palm's front
    # still counts (a flat face meets it), the fingers far from the new palm axis do not.
    center = derived_palm_center(tiny_hand)
    n = tiny_hand.palm_normal
    side = np.cross(n, [0.0, 0.0, 1.0]) if abs(n[2]) < 0.9 else np.cross(n, [1.0, 0.0, 0.0])
    aside = center + 0.1 * side / np.linalg.norm(side)
    moved = tiny_hand.with_config(replace(tiny_hand.config, palm_center=tuple(float(v) for v in aside)))
    clearance, link = palm_clearance(moved)
    assert link == tiny_hand.palm_link and clearance == pytest.approx(
        palm_clearance(
            tiny_hand.with_config(replace(tiny_hand.config, palm_center=tuple(float(v) for v in center)))
        )[0],
        abs=1e-6,
    )


def test_closing_directions_default_to_the_derived_ones(tiny_hand: Gripper) -> None:
    derived = derived_closing_directions(tiny_hand)
    assert set(derived) == set(tiny_hand.joint_names) and set(derived.values()) <= {-1, 0, 1}
    listed = {k: v for k, v in tiny_hand.config.closing.items()}
    assert tiny_hand.closing_directions == {**derived, **listed}
