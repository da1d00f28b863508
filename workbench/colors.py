"""Colours of the workbench: one per link, the taxonomy view's point classes, the contact-field map.

Every function returns uint8 RGB arrays, the form viser's point clouds and meshes take.
"""

from __future__ import annotations

import numpy as np

ADMISSIBLE = (25, 25, 25)
"""Handprint points inside an admissible region of the shown grasp type (paper figure: black)."""
NON_CONTACT = (70, 130, 230)
"""Handprint points outside every region of the shown grasp type (paper figure: blue)."""
REGION = (230, 0, 160)
"""Handprint points of the region being edited: magenta, a colour no link, class or field value
uses."""
REGION_NAME = "magenta"
"""What the panel calls :data:`REGION`."""
EXAMPLE = (225, 30, 30)
"""Example contact points sampled inside the regions (red)."""
SELECTED = (120, 220, 0)
"""Handprint points picked for an edit: lime, far from every other class and from the contact
field's colour map."""
SELECTED_NAME = "lime"
"""What the panel calls :data:`SELECTED`."""
BASIS = (150, 150, 150)
"""Workspace basis points (and contacts on no link)."""
OBJECT = (205, 190, 160)
"""The object mesh."""
FORCE = (200, 0, 0)
"""The push on the object in the physics replay."""

# A qualitative palette whose every colour has a contrast ratio of at least 3.3 : 1 on white
# (WCAG's 3 : 1 for graphics), so that legend swatches and markers read on the white panel and
# background; no grey (no link), magenta (the region) or lime (the selection). Links beyond its
# length wrap around.
_PALETTE = np.array(
    [
        (31, 119, 180),
        (214, 39, 40),
        (35, 140, 35),
        (148, 103, 189),
        (204, 85, 0),
        (0, 128, 128),
        (140, 86, 75),
        (70, 70, 190),
        (128, 128, 0),
        (170, 60, 60),
        (0, 150, 170),
        (100, 60, 140),
        (160, 110, 30),
        (60, 90, 120),
        (30, 160, 110),
        (80, 120, 40),
    ],
    dtype=np.uint8,
)


def contrast_on_white(rgb: np.ndarray | tuple[int, int, int]) -> float:
    """WCAG contrast ratio of a uint8 RGB colour against white (1 to 21)."""
    c = np.asarray(rgb, dtype=np.float64) / 255.0
    c = np.where(c <= 0.03928, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
    return 1.05 / (float(c @ [0.2126, 0.7152, 0.0722]) + 0.05)


# Anchors of a perceptually ordered map (dark purple → orange → pale yellow, like "inferno").
_FIELD_ANCHORS = np.array(
    [(0.0, 10, 7, 46), (0.25, 87, 16, 110), (0.5, 188, 55, 84), (0.75, 249, 142, 9), (1.0, 252, 255, 164)],
    dtype=np.float64,
)


def link_colors(num_links: int) -> np.ndarray:
    """(L, 3) uint8: a distinct colour per link label."""
    return _PALETTE[np.arange(num_links) % len(_PALETTE)]


def labels_to_colors(labels: np.ndarray, num_links: int) -> np.ndarray:
    """(K,) link labels → (K, 3) uint8; a negative label (no link) is grey."""
    labels = np.asarray(labels, dtype=np.int64)
    out = np.empty((len(labels), 3), dtype=np.uint8)
    out[:] = BASIS
    valid = labels >= 0
    out[valid] = link_colors(num_links)[labels[valid]]
    return out


def field_colors(values: np.ndarray) -> np.ndarray:
    """(M,) values in [0, 1] (clipped) → (M, 3) uint8 on the contact-field colour map."""
    v = np.clip(np.asarray(values, dtype=np.float64), 0.0, 1.0)
    return np.stack(
        [np.interp(v, _FIELD_ANCHORS[:, 0], _FIELD_ANCHORS[:, c]) for c in (1, 2, 3)], axis=-1
    ).astype(np.uint8)


def taxonomy_colors(
    type_mask: np.ndarray,
    region_mask: np.ndarray | None = None,
    examples: np.ndarray | None = None,
    selected: np.ndarray | None = None,
) -> np.ndarray:
    """(N, 3) uint8 colours of the handprint in the taxonomy view.

    ``type_mask`` (N,) bool: admissible points of the grasp type (black, the rest blue);
    ``region_mask`` (N,) bool: the region being edited (magenta); ``examples`` (K,) indices of
    sampled example contacts (red); ``selected`` (N,) bool: points picked for an edit (lime).
    Later classes paint over earlier ones.
    """
    type_mask = np.asarray(type_mask, dtype=bool)
    out = np.empty((len(type_mask), 3), dtype=np.uint8)
    out[:] = NON_CONTACT
    out[type_mask] = ADMISSIBLE
    if region_mask is not None:
        out[np.asarray(region_mask, dtype=bool)] = REGION
    if examples is not None and len(examples):
        out[np.asarray(examples, dtype=np.int64)] = EXAMPLE
    if selected is not None:
        out[np.asarray(selected, dtype=bool)] = SELECTED
    return out


def hex_color(rgb: np.ndarray | tuple[int, int, int]) -> str:
    """``#rrggbb`` of a uint8 RGB triple (for legends in the panel)."""
    r, g, b = (int(c) for c in rgb)
    return f"#{r:02x}{g:02x}{b:02x}"
