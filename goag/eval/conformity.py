"""Type conformity: whether a planned grasp touches the object with the links its grasp type admits.

A grasp asked for a type (`GraspPlanner.plan(grasp_type=...)`) may still end as another grasp: the
optimiser and the closing move the hand, and a pinch that ends with the palm on the object is a
wrap. Success alone cannot tell the two apart, so the benchmark also scores which links touch.

The links touching the object are those within ``touch`` of it at the planned grasp
(`goag.plan.closing.link_distances`, both ways, as the closing measures them): the set X. The
type admits the set Y (`Taxonomy.admitted_links`). They are compared with a Tversky index

    S(X, Y) = |X ∩ Y| / (|X ∩ Y| + α |X \\ Y| + β |Y \\ X|),

in [0, 1], 1 when X = Y. It is asymmetric: a touching link the type does not admit (α = 1) costs
five times a link the type admits that does not touch (β = 0.2), because a type admits every link
that *may* take a contact (the pads of a whole finger) while a grasp of it uses a few, but a link
outside the type makes it another grasp. A grasp conforms when S ≥ ``threshold``; S is 0 when
no link touches.

The **reached type** of a grasp is the type its touching links fit best: the highest S over the
taxonomy's types; on a tie, the type that admits fewer links (the narrower description of what
touches), then the first in the taxonomy's order. A grasp that touches with no link, or only with
links no type admits, reaches none.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import torch
from jaxtyping import Bool, Float
from torch import Tensor

from ..errors import GoagError
from ..hand.gripper import Gripper
from ..hand.taxonomy import Taxonomy
from ..plan.closing import link_distances
from ..plan.grasps import Grasps
from ..plan.objects import GraspObject

__all__ = [
    "Conformity",
    "ConformitySettings",
    "grasp_conformity",
    "reached_types",
    "tversky_index",
]

_TIE = 1e-9
"""Indices closer than this are equal, when choosing a reached type (they are ratios of small
integer counts, computed in float64)."""


@dataclass(frozen=True)
class ConformitySettings:
    """How a grasp's touching links are scored against its type (see the module)."""

    touch: float = 0.005
    """A link touches the object when its distance to it is at most this [m] (inside counts):
    the issue's 5 mm, a little more than the closing leaves between a stopped link and the
    surface, so that a finger the closing stopped on the object counts as touching it."""
    alpha: float = 1.0
    """Weight α of a touching link the type does not admit (X \\ Y): such a link makes the grasp
    another type."""
    beta: float = 0.2
    """Weight β of an admitted link that does not touch (Y \\ X): a type admits every link that may
    take a contact, and a grasp of it touches with only some of them."""
    threshold: float = 0.5
    """A grasp conforms to its type when S ≥ this: with α = 1, one extra link for each touching
    admitted one fails it."""

    def __post_init__(self) -> None:
        if self.touch < 0 or self.alpha < 0 or self.beta < 0:
            raise GoagError(
                f"ConformitySettings: touch, alpha and beta must be >= 0, got {self.touch}, "
                f"{self.alpha}, {self.beta}"
            )
        if not 0.0 <= self.threshold <= 1.0:
            raise GoagError(f"ConformitySettings: threshold must be in [0, 1], got {self.threshold}")


class Conformity(NamedTuple):
    """Planned grasps of one type scored against it."""

    touching: np.ndarray
    """(B, L) bool over ``gripper.link_names``: the links within ``touch`` of the object."""
    tversky: np.ndarray
    """(B,) S of the touching links against the type's admitted links; NaN for grasps planned
    without a type."""
    conforms: np.ndarray
    """(B,) bool: S ≥ ``threshold`` (False without a type)."""
    reached_type: list[str | None]
    """(B,) the type each grasp's touching links fit best (None: none, see the module)."""


def tversky_index(
    touching: Bool[Tensor, "B L"],
    admitted: Bool[Tensor, "B L"] | Bool[Tensor, " L"],
    alpha: float = ConformitySettings.alpha,
    beta: float = ConformitySettings.beta,
) -> Float[Tensor, " B"]:
    """(B,) S(X, Y) = |X ∩ Y| / (|X ∩ Y| + α |X \\ Y| + β |Y \\ X|) of each grasp's touching set X
    against the admitted set Y (one per grasp, or one for all), float64; 0 where X and Y are both
    empty."""
    if touching.ndim != 2 or admitted.shape[-1] != touching.shape[1]:
        raise ValueError(
            f"tversky_index: touching must be (B, L) and admitted (L,) or (B, L), got "
            f"{tuple(touching.shape)} and {tuple(admitted.shape)}"
        )
    x, y = touching.bool(), admitted.bool().to(touching.device)
    both = (x & y).sum(dim=-1).double()
    extra = (x & ~y).sum(dim=-1).double()
    missing = (~x & y).sum(dim=-1).double()
    denominator = both + alpha * extra + beta * missing
    return torch.where(denominator > 0, both / denominator.clamp_min(1e-12), torch.zeros_like(both))


def reached_types(
    touching: Bool[Tensor, "B L"],
    admitted: Bool[Tensor, "T L"],
    alpha: float = ConformitySettings.alpha,
    beta: float = ConformitySettings.beta,
) -> Tensor:
    """(B,) long: the index of the type (rows of ``admitted``) each grasp's touching links fit
    best (highest S; ties: fewer admitted links, then the lower index); -1 where no link touches
    or no type shares a link with the touching ones."""
    if admitted.ndim != 2 or admitted.shape[0] == 0:
        raise ValueError(f"reached_types: admitted must be (T, L) with T >= 1, got {tuple(admitted.shape)}")
    B, L = touching.shape
    T = admitted.shape[0]
    scores = tversky_index(
        touching[:, None, :].expand(B, T, L).reshape(B * T, L),
        admitted[None, :, :].expand(B, T, L).reshape(B * T, L),
        alpha,
        beta,
    ).reshape(B, T)
    best = scores.amax(dim=1, keepdim=True)
    size = admitted.sum(dim=1).double().to(scores.device)
    # Among the best types the fewest links; argmin keeps the first of equal sizes.
    tied = torch.where(scores >= best - _TIE, size[None, :].expand(B, T), torch.full_like(scores, torch.inf))
    choice = tied.argmin(dim=1)
    return torch.where(best[:, 0] > 0, choice, torch.full_like(choice, -1))


@torch.no_grad()
def grasp_conformity(
    gripper: Gripper,
    obj: GraspObject,
    grasps: Grasps,
    taxonomy: Taxonomy,
    settings: ConformitySettings = ConformitySettings(),
) -> Conformity:
    """Score planned grasps (`Grasps.T_object_palm`, `Grasps.q`, of ``grasps.grasp_type``) against
    their type, and find the type each reached among ``taxonomy``'s (see the module)."""
    if grasps.gripper != gripper.name or list(grasps.joint_names) != list(gripper.joint_names):
        raise GoagError(
            f"grasp_conformity: the grasps are {grasps.gripper}'s (joints {grasps.joint_names}), not "
            f"{gripper.name}'s (joints {list(gripper.joint_names)})"
        )
    names = taxonomy.grasp_type_names
    if grasps.grasp_type is not None and grasps.grasp_type not in names:
        raise GoagError(
            f"grasp_conformity: unknown grasp type {grasps.grasp_type!r} for {gripper.name}; its types are "
            f"{', '.join(names)}"
        )
    device = gripper.device
    T = torch.as_tensor(grasps.T_object_palm, dtype=torch.float32, device=device)
    q = torch.as_tensor(grasps.q, dtype=torch.float32, device=device)
    touching = link_distances(gripper, obj, T, q) <= settings.touch
    admitted = torch.stack([taxonomy.admitted_links(n).to(device) for n in names])
    reached = reached_types(touching, admitted, settings.alpha, settings.beta).cpu().tolist()
    if grasps.grasp_type is None:
        score = np.full(len(grasps), np.nan)
        conforms = np.zeros(len(grasps), dtype=bool)
    else:
        own = admitted[names.index(grasps.grasp_type)]
        score = tversky_index(touching, own, settings.alpha, settings.beta).cpu().numpy()
        conforms = score >= settings.threshold
    return Conformity(
        touching.cpu().numpy(), score, conforms, [names[i] if i >= 0 else None for i in reached]
    )
