"""The shipped checkpoints: they load, match their gripper, and the CVAE is object-agnostic.

Skipped for a gripper whose weights are not shipped. A case that the shipped weights are known to
fail is a strict xfail saying what was measured, so that a checkpoint that passes it shows up."""

from collections.abc import Callable

import pytest
import torch
import trimesh

from goag.hand.gripper import available_grippers
from goag.models.checkpoint import default_weights
from goag.plan.objects import GraspObject
from goag.plan.planner import GraspPlanner, PlannerConfig

TRAINED = [
    g for g in available_grippers() if default_weights(g)["cvae"].with_suffix(".safetensors").is_file()
]
SHAPES = ("sphere", "cylinder", "box")
POSES = 16
"""Palm poses per shape (seed 0), one latent sample each (seed 0)."""

_BARRETT_FAR = (
    "the shipped (typed) Barrett CVAE lifts enough points above tau on the unseen {shape}, but a median "
    "{mm} mm from its surface, over the 10 mm bar"
)
_SHADOW_FAR = (
    "the shipped (typed) Shadow CVAE, at its palm point near the finger roots, lifts enough points above "
    "tau on the unseen {shape}, but a median {mm} mm from its surface, over the 10 mm bar (at the "
    "former mid-palm point it lifted almost none on the sphere and the cylinder; "
    "docs/results/palm_height_session26.md)"
)
TOO_FEW_ABOVE_TAU: dict[tuple[str, str], str] = {}
"""(gripper, shape) whose shipped decoder lifts fewer than 5 points above τ (median over poses)."""

_ALLEGRO_FAR = (
    "the shipped Allegro CVAE (CPU checkpoint, held-out IoU 0.2-0.4) puts its points above tau a median "
    "{mm} mm from the unseen {shape}, beyond the 10 mm bar"
)
OFF_THE_OBJECT = {
    ("allegro", "sphere"): _ALLEGRO_FAR.format(mm=20, shape="sphere"),
    ("allegro", "cylinder"): _ALLEGRO_FAR.format(mm=17, shape="cylinder"),
    ("allegro", "box"): _ALLEGRO_FAR.format(mm=14, shape="box"),
    ("barrett", "sphere"): _BARRETT_FAR.format(mm=12, shape="sphere"),
    ("barrett", "cylinder"): _BARRETT_FAR.format(mm=13, shape="cylinder"),
    ("shadow", "sphere"): _SHADOW_FAR.format(mm=19, shape="sphere"),
    ("shadow", "cylinder"): _SHADOW_FAR.format(mm=12, shape="cylinder"),
    ("shadow", "box"): _SHADOW_FAR.format(mm=12, shape="box"),
    **TOO_FEW_ABOVE_TAU,
}
"""(gripper, shape) whose shipped decoder's points above τ are too few or too far from the object."""


def _cases(known_failures: dict[tuple[str, str], str]) -> list:
    return [
        pytest.param(
            gripper,
            shape,
            marks=[
                pytest.mark.xfail(strict=True, raises=AssertionError, reason=known_failures[gripper, shape])
            ]
            if (gripper, shape) in known_failures
            else [],
            id=f"{gripper}-{shape}",
        )
        for gripper in TRAINED
        for shape in SHAPES
    ]


def _shape(name: str) -> trimesh.Trimesh:
    return {
        "sphere": lambda: trimesh.creation.icosphere(subdivisions=3, radius=0.035),
        "cylinder": lambda: trimesh.creation.cylinder(radius=0.03, height=0.12, sections=48),
        "box": lambda: trimesh.creation.box(extents=(0.05, 0.07, 0.09)),
    }[name]()


@pytest.fixture(scope="module")
def planners() -> Callable[[str], GraspPlanner]:
    """The shipped planner of a gripper, loaded once for this module."""
    loaded: dict[str, GraspPlanner] = {}

    def get(gripper: str) -> GraspPlanner:
        if gripper not in loaded:
            # The decoder itself is under test: no surface gate (it would keep only near-surface points).
            cfg = PlannerConfig(surface_gate=None)
            loaded[gripper] = GraspPlanner.from_pretrained(gripper, cfg=cfg, device="cpu")
        return loaded[gripper]

    return get


def _above_tau(planner: GraspPlanner, shape: str) -> tuple[GraspObject, torch.Tensor, torch.Tensor]:
    """The unseen object, the palm poses T_object_palm (B, 4, 4) and which basis points the decoder
    lifts above τ at each (B, M) bool."""
    obj = GraspObject.from_mesh(_shape(shape), name=shape, num_points=2048, cache_dir=None)
    T = planner.sample_poses(obj, POSES, seed=0)
    pred = planner.predict_contacts(planner.encode(planner.prepare(obj), T), torch.Generator().manual_seed(0))
    return obj, T, pred.contact > planner.cfg.tau


@pytest.mark.skipif(not TRAINED, reason="no shipped weights")
@pytest.mark.parametrize(("gripper", "shape"), _cases(TOO_FEW_ABOVE_TAU))
def test_enough_predicted_contacts_to_form_a_grasp(planners, gripper, shape):
    """On an unseen primitive the decoder marks enough basis points above τ to form a grasp."""
    _, _, above = _above_tau(planners(gripper), shape)
    counts = above.sum(1)
    assert counts.float().median() >= 5, f"too few points above tau: {counts.tolist()}"


@pytest.mark.skipif(not TRAINED, reason="no shipped weights")
@pytest.mark.parametrize(("gripper", "shape"), _cases(OFF_THE_OBJECT))
def test_predicted_contacts_lie_on_the_object(planners, gripper, shape):
    """Trained on the gripper alone, the decoder's points with ĉ > τ on an unseen primitive lie
    on or near its surface.

    "Near" is bounded by the encoding itself: the basis points are about 1 cm apart, and the
    training targets' own points above τ lie at a median 6.5-7 mm from the hand surface (measured
    on Allegro and Barrett samples), so the bar is a median of 10 mm."""
    planner = planners(gripper)
    obj, T, above = _above_tau(planner, shape)
    counts = above.sum(1)
    assert counts.float().median() >= 5, f"too few points above tau: {counts.tolist()}"
    distances = []
    for b in range(len(T)):
        pts = planner.basis[above[b]]
        if len(pts) == 0:
            continue
        p_obj = pts @ T[b, :3, :3].T + T[b, :3, 3]
        distances.append(obj.signed_distance(p_obj).abs())
    d = torch.cat(distances)
    assert d.median() < 0.010, f"median distance of predicted contacts to the surface {d.median():.4f} m"
