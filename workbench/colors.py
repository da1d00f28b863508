"""Colours of the workbench: one per link, the taxonomy view's point classes, the contact-field map.

Every function returns uint8 RGB arrays, the form viser's point clouds and meshes take.
"""

from __future__ import annotations

import numpy as np

ADMISSIBLE = (25, 25, 25)
"""Handprint points inside an admissible region of the shown grasp type (paper figure: black)."""
NON_CONTACT = (70, 130, 230)
"""Handprint points outside every region of the shown grasp type (paper figure: blue)."""
REGION = (40, 150, 70)
"""Handprint points of the region being edited (a dark green inside the black)."""
EXAMPLE = (225, 30, 30)
"""Example contact points sampled inside the regions (red)."""
SELECTED = (255, 190, 0)
"""Handprint points picked for an edit (amber)."""
BASIS = (150, 150, 150)
"""Workspace basis points."""
OBJECT = (205, 190, 160)
"""The object mesh."""

# Tableau-like qualitative palette; links beyond its length wrap around.
_PALETTE = np.array(
    [
        (31, 119, 180),
        (255, 127, 14),
        (44, 160, 44),
        (214, 39, 40),
        (148, 103, 189),
        (140, 86, 75),
        (227, 119, 194),
        (127, 127, 127),
        (188, 189, 34),
        (23, 190, 207),
        (174, 199, 232),
        (255, 187, 120),
        (152, 223, 138),
        (255, 152, 150),
        (197, 176, 213),
        (196, 156, 148),
        (247, 182, 210),
        (219, 219, 141),
        (158, 218, 229),
        (57, 59, 121),
    ],
    dtype=np.uint8,
)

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
    ``region_mask`` (N,) bool: the region being edited (dark green); ``examples`` (K,) indices of
    sampled example contacts (red); ``selected`` (N,) bool: points picked for an edit (amber).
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
