"""Energies and the batched joint optimiser (goag.plan.optimize)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import torch

from goag.errors import GoagError
from goag.hand.gripper import Gripper
from goag.plan.objects import GraspObject, load_object
from goag.plan.optimize import (
    Energies,
    OptimizeConfig,
    _InsideCandidates,
    _LinkFrameTargets,
    _PosedTemplate,
    _Problem,
    _self_penetration,
    joint_limit_energy,
    link_box_centres,
    optimize_grasps,
)
from goag.plan.sdf import SdfGrid

OBJECTS = Path(__file__).resolve().parent.parent / "objects"
SPHERE_RADIUS = 0.035
"""Radius of objects/sphere.obj [m] (an icosphere, so its SDF is within ~0.3 mm of a ball's)."""


@pytest.fixture(autouse=True)
def one_thread():
    """Small tensors: several threads only contend on a shared two-core machine."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


@pytest.fixture(scope="module")
def sphere() -> GraspObject:
    """A ball 7 cm across, centred on the origin of its frame."""
    return load_object(OBJECTS / "sphere.obj")


def translation(x: float, y: float = 0.0, z: float = 0.0, batch: int = 1) -> torch.Tensor:
    T = torch.eye(4).repeat(batch, 1, 1)
    T[:, :3, 3] = torch.tensor([x, y, z])
    return T


FAR = translation(1.0)
"""A palm pose 1 m from the object: nothing touches it."""


def handprint_targets(
    gripper: Gripper, q: torch.Tensor, links: list[str]
) -> tuple[torch.Tensor, torch.Tensor]:
    """One target per named link: the handprint point of that link nearest its centroid, posed at q
    (B, D) → targets (B, K, 3), labels (B, K)."""
    points, _ = gripper.handprint_at(q)
    rows = []
    for name in links:
        link = gripper.link_index(name)
        columns = (gripper.handprint.link_index == link).nonzero(as_tuple=True)[0]
        template = gripper.handprint.points[columns]
        rows.append(columns[(template - template.mean(0)).norm(dim=1).argmin()])
    index = torch.stack(rows)
    labels = gripper.handprint.link_index[index].expand(len(q), -1)
    return points[:, index], labels.clone()


# Reference energies -----------------------------------------------------------------------------
# The naive forms the optimiser's written-out energies are checked against: hand points posed in
# the palm frame, nearest points by brute force, gradients by autograd.


def contact_distance_energy(
    targets: torch.Tensor,
    target_links: torch.Tensor,
    valid: torch.Tensor,
    hand_points: torch.Tensor,
    hand_links: torch.Tensor,
) -> torch.Tensor:
    """E_dist (B,) = Σ_{p valid} min_{h ∈ H_l(p)} ‖p − h‖², H_l the hand points (B, N, 3) whose
    label ``hand_links`` (N,) is the target's link; a target whose link has no point adds nothing."""
    squared = ((targets[:, :, None] - hand_points[:, None]) ** 2).sum(-1)  # (B, K, N)
    on_link = target_links[:, :, None] == hand_links
    nearest = torch.where(on_link, squared, torch.full_like(squared, math.inf)).amin(dim=2)
    counts = valid & on_link.any(dim=2)
    return torch.where(counts, nearest, torch.zeros_like(nearest)).sum(1)


def penetration_energy(
    obj: GraspObject, T_object_palm: torch.Tensor, hand_points: torch.Tensor, margin: float = 0.0
) -> torch.Tensor:
    """E_pen (B,) = Σ_h max(0, δ − Φ(T_object_palm h)), hand points (B, N, 3) in the palm frame."""
    R, t = T_object_palm[:, :3, :3], T_object_palm[:, :3, 3]
    x = hand_points @ R.transpose(1, 2) + t[:, None]
    return torch.relu(margin - obj.signed_distance(x.reshape(-1, 3)).view(x.shape[:2])).sum(1)


def self_penetration_energy(
    link_poses: torch.Tensor, centres: torch.Tensor, pairs: list[tuple[int, int]], margin: float
) -> torch.Tensor:
    """E_spen (B,) = Σ_{(i,j) ∈ pairs} max(0, ε − ‖k_i − k_j‖)², k_i = T_palm_link_i c_i."""
    if not pairs:
        return link_poses.new_zeros(link_poses.shape[0])
    k = (link_poses[..., :3, :3] @ centres[..., None]).squeeze(-1) + link_poses[..., :3, 3]
    i, j = torch.tensor(pairs).T
    return torch.relu(margin - torch.linalg.vector_norm(k[:, i] - k[:, j], dim=-1)).square().sum(1)


# Energies against hand-computed values -----------------------------------------------------------


def test_contact_distance_energy_by_hand():
    hand = torch.tensor([[[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.0, 0.2, 0.0]]])
    hand_links = torch.tensor([0, 0, 1])
    targets = torch.tensor([[[0.09, 0.0, 0.0], [0.0, 0.2, 0.03], [5.0, 5.0, 5.0], [1.0, 0.0, 0.0]]])
    links = torch.tensor([[0, 1, 0, 2]])
    valid = torch.tensor([[True, True, False, True]])  # the third is padding, link 2 has no points
    energy = contact_distance_energy(targets, links, valid, hand, hand_links)
    assert energy.shape == (1,)
    torch.testing.assert_close(energy, torch.tensor([0.01**2 + 0.03**2]))


def test_contact_distance_uses_only_the_assigned_link():
    hand = torch.tensor([[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]])
    targets = torch.tensor([[[0.0, 0.0, 0.0]]])
    energy = contact_distance_energy(
        targets, torch.tensor([[1]]), torch.tensor([[True]]), hand, torch.tensor([0, 1])
    )
    torch.testing.assert_close(energy, torch.tensor([1.0]))


def test_link_frame_search_in_small_chunks_matches_brute_force(tiny_hand, monkeypatch):
    import goag.plan.optimize as optimize

    q, targets, links, valid = _problem_inputs(tiny_hand)
    q = q.detach()
    want = contact_distance_energy(
        targets, links, valid, tiny_hand.handprint_at(q)[0], tiny_hand.handprint.link_index
    )
    monkeypatch.setattr(optimize, "_SEARCH_CHUNK", 7)
    search = _LinkFrameTargets(targets, links, valid, tiny_hand.handprint, len(tiny_hand.link_names))
    got, _, _ = search.value_and_gradient(tiny_hand.link_poses(q), None, False)
    torch.testing.assert_close(got, want, rtol=1e-5, atol=1e-8)


def test_penetration_energy_by_hand(sphere):
    # Palm at x = 0.1 in the object frame: palm point (-0.1, 0, 0) is the centre of the ball.
    T = translation(0.1)
    hand = torch.tensor([[[-0.1, 0.0, 0.0], [-0.08, 0.0, 0.0], [-0.07, 0.01, 0.0], [0.0, 0.0, 0.0]]])
    energy = penetration_energy(sphere, T, hand)
    phi = sphere.signed_distance(hand[0] + torch.tensor([0.1, 0.0, 0.0]))
    torch.testing.assert_close(energy, torch.relu(-phi).sum()[None])
    ball = 3 * SPHERE_RADIUS - 0.02 - math.hypot(0.03, 0.01)  # the same for an exact ball
    torch.testing.assert_close(energy, torch.tensor([ball]), atol=3e-3, rtol=0)


def test_penetration_margin_by_hand(sphere):
    # Points 1 mm outside, on and 2 mm inside the ball, with a clearance of 3 mm.
    T = translation(0.0)
    r = SPHERE_RADIUS
    hand = torch.tensor([[[r + 0.001, 0.0, 0.0], [0.0, r, 0.0], [0.0, 0.0, r - 0.002], [0.2, 0.0, 0.0]]])
    phi = sphere.signed_distance(hand[0])
    energy = penetration_energy(sphere, T, hand, margin=0.003)
    torch.testing.assert_close(energy, torch.relu(0.003 - phi).sum()[None])
    torch.testing.assert_close(energy, torch.tensor([0.002 + 0.003 + 0.005]), atol=5e-4, rtol=0)
    assert penetration_energy(sphere, T, hand).item() == pytest.approx(0.002, abs=5e-4)


def test_penetration_energy_zero_far_and_positive_inside(tiny_hand, sphere):
    q = tiny_hand.open_q[None]
    points, _ = tiny_hand.surface_at(q)
    assert penetration_energy(sphere, FAR, points).item() == 0.0
    # Put the ball's centre on finger1's tip: that link is inside it.
    tip = tiny_hand.link_poses(q)[0, tiny_hand.link_index("finger1_tip"), :3, 3]
    inside = penetration_energy(sphere, translation(*(-tip).tolist()), points)
    assert inside.item() > 0.01


def test_self_penetration_energy_by_hand():
    poses = torch.eye(4).repeat(1, 3, 1, 1)
    poses[0, 1, :3, 3] = torch.tensor([0.01, 0.0, 0.0])
    poses[0, 2, :3, 3] = torch.tensor([0.0, 0.05, 0.0])
    # Link 2 is turned by 90° about z: its centre (0.05, 0, 0) lands at (0, 0.1, 0).
    poses[0, 2, :3, :3] = torch.tensor([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    centres = torch.tensor([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.05, 0.0, 0.0]])
    pairs = [(0, 1), (0, 2)]
    energy = self_penetration_energy(poses, centres, pairs, margin=0.03)
    torch.testing.assert_close(energy, torch.tensor([(0.03 - 0.01) ** 2]))
    assert self_penetration_energy(poses, centres, [], margin=0.03).item() == 0.0
    fast, _ = _self_penetration(poses, centres, torch.tensor(pairs), 0.03, False)
    torch.testing.assert_close(fast, energy)
    none, gradient = _self_penetration(poses, centres, torch.zeros(0, 2, dtype=torch.long), 0.03, True)
    assert none.item() == 0.0 and gradient is not None and not gradient.any()


def test_joint_limit_energy_by_hand():
    lower, upper = torch.zeros(3), torch.ones(3)
    q = torch.tensor([[2.0, -1.0, 0.5], [3.0, 3.0, 0.5], [0.0, 1.0, 0.5]])
    torch.testing.assert_close(joint_limit_energy(q, lower, upper), torch.tensor([2.0, math.sqrt(8.0), 0.0]))


def test_link_box_centres_are_bounding_box_centres(tiny_hand):
    centres = link_box_centres(tiny_hand)
    assert centres.shape == (len(tiny_hand.link_names), 3)
    # finger1_proximal: a 3 cm box whose origin is shifted 1.5 cm along z.
    torch.testing.assert_close(
        centres[tiny_hand.link_index("finger1_proximal")], torch.tensor([0.0, 0.0, 0.015])
    )


# Gradients by finite differences (float64) ------------------------------------------------------


def test_contact_distance_gradient():
    generator = torch.Generator().manual_seed(1)
    hand = torch.rand(2, 12, 3, generator=generator, dtype=torch.float64, requires_grad=True)
    targets = torch.rand(2, 5, 3, generator=generator, dtype=torch.float64, requires_grad=True)
    hand_links = torch.arange(12) % 3
    links = torch.randint(0, 3, (2, 5), generator=generator)
    valid = torch.ones(2, 5, dtype=torch.bool)
    assert torch.autograd.gradcheck(
        lambda t, h: contact_distance_energy(t, links, valid, h, hand_links), (targets, hand)
    )


def test_penetration_gradient(sphere):
    generator = torch.Generator().manual_seed(2)
    hand = (torch.rand(2, 8, 3, generator=generator, dtype=torch.float64) - 0.5) * 0.08
    hand.requires_grad_(True)
    T = translation(0.005, 0.002, -0.003, batch=2).double()
    assert penetration_energy(sphere, T, hand).min() > 0
    assert torch.autograd.gradcheck(lambda h: penetration_energy(sphere, T, h), (hand,), atol=1e-5)


def test_self_penetration_gradient():
    generator = torch.Generator().manual_seed(3)
    poses = torch.eye(4, dtype=torch.float64).repeat(2, 4, 1, 1)
    poses[..., :3, 3] = torch.rand(2, 4, 3, generator=generator, dtype=torch.float64) * 0.03
    poses.requires_grad_(True)
    centres = torch.rand(4, 3, generator=generator, dtype=torch.float64) * 0.01
    pairs = [(0, 1), (0, 2), (1, 3), (2, 3)]
    assert self_penetration_energy(poses, centres, pairs, 0.04).min() > 0
    assert torch.autograd.gradcheck(lambda p: self_penetration_energy(p, centres, pairs, 0.04), (poses,))


def test_joint_limit_gradient():
    q = torch.tensor([[2.0, -1.0, 0.5, 1.7], [0.5, 0.2, -0.3, 0.9]], dtype=torch.float64, requires_grad=True)
    lower, upper = torch.zeros(4, dtype=torch.float64), torch.ones(4, dtype=torch.float64)
    assert torch.autograd.gradcheck(lambda x: joint_limit_energy(x, lower, upper), (q,))
    inside = torch.full((1, 4), 0.5, dtype=torch.float64, requires_grad=True)
    joint_limit_energy(inside, lower, upper).sum().backward()
    assert torch.equal(inside.grad, torch.zeros_like(inside))  # no NaN from the norm of zero


# The optimiser's fast paths against the reference energies --------------------------------------


def _problem_inputs(gripper: Gripper, batch: int = 3):
    generator = torch.Generator().manual_seed(4)
    q = gripper.sample_q(batch, generator)
    points, _ = gripper.handprint_at(q)
    index = torch.randint(0, points.shape[1], (batch, 6), generator=generator)
    targets = points.gather(1, index[..., None].expand(-1, -1, 3)) + 0.01
    links = gripper.handprint.link_index[index]
    valid = torch.rand(batch, 6, generator=generator) > 0.3
    q_eval = gripper.sample_q(batch, generator).requires_grad_(True)
    return q_eval, targets, links, valid


def _one_term(term: str, **settings) -> OptimizeConfig:
    """Settings whose total is the one term ``term`` (weight 1), so that its gradient is the total's."""
    names = ("dist", "pen", "spen", "joints", "cross")
    weights = {f"weight_{name}": float(name == term) for name in names}
    return OptimizeConfig(**settings, **weights)


def _value_and_gradient(problem: _Problem, q: torch.Tensor) -> tuple[Energies, torch.Tensor]:
    energies, gradient, _ = problem.energies_and_gradient(q.detach(), None, True)
    assert gradient is not None
    return energies, gradient


@pytest.mark.parametrize("where", ["surface", "handprint"])
def test_problem_energies_equal_the_reference_energies(tiny_hand, sphere, where):
    q, targets, links, valid = _problem_inputs(tiny_hand)
    tip = tiny_hand.link_poses(q)[:, tiny_hand.link_index("finger1_distal"), :3, 3].detach()
    T = translation(0.0, batch=3)
    T[:, :3, 3] = -tip  # the ball around finger1's distal phalanx
    template = tiny_hand.surface if where == "surface" else tiny_hand.handprint
    hand = tiny_hand.handprint_at(q)[0]
    dist = contact_distance_energy(targets, links, valid, hand, tiny_hand.handprint.link_index)
    points = tiny_hand.surface_at(q)[0] if where == "surface" else hand
    pen = penetration_energy(sphere, T, points)
    spen = self_penetration_energy(
        tiny_hand.link_poses(q), link_box_centres(tiny_hand), tiny_hand.collision_pairs, 0.025
    )
    assert pen.min() > 0 and len(template.points) == points.shape[1]
    for term, want in (("dist", dist), ("pen", pen), ("spen", spen)):
        problem = _Problem(
            tiny_hand, sphere, T, targets, links, valid, _one_term(term, penetration_samples=None)
        )
        # E_pen on any template: the optimiser's surface samples, or the handprint, as the paper's.
        problem.penetration = _PosedTemplate(template, len(tiny_hand.link_names), None)
        fast, gradient = _value_and_gradient(problem, q)
        torch.testing.assert_close(getattr(fast, term), want.detach(), rtol=1e-5, atol=1e-7)
        (grad_ref,) = torch.autograd.grad(want.sum(), q, retain_graph=True)
        torch.testing.assert_close(gradient, grad_ref, rtol=1e-4, atol=1e-6)


def test_crossing_energy_equals_the_reference_and_uncrosses_the_fingers(load_gripper, sphere):
    # Index and middle finger bent and spread towards each other: their links cross.
    allegro = load_gripper("allegro")
    q = allegro.open_q.clone()
    for joint, value in {"joint_0.0": -0.3, "joint_4.0": 0.3, "joint_1.0": 0.6, "joint_5.0": 0.6}.items():
        q[allegro.joint_names.index(joint)] = value
    q = allegro.clamp_q(q[None]).requires_grad_(True)
    pairs = allegro.collision_pairs
    # Reference: every pair by the coarse test the optimiser uses, autograd through all of it.
    poses = allegro.link_poses(q)[0]
    a, b = torch.tensor(pairs).T
    depth = allegro.pair_penetration_at(poses[a], poses[b], a, b, coarse=True)
    want = depth.clamp(min=0.0).sum()[None]
    assert want.item() > 0.01
    targets = torch.zeros(1, 1, 3)
    links = torch.zeros(1, 1, dtype=torch.long)
    valid = torch.zeros(1, 1, dtype=torch.bool)
    cfg = _one_term("cross")
    problem = _Problem(allegro, sphere, FAR[0], targets, links, valid, cfg)
    fast, gradient = _value_and_gradient(problem, q)
    torch.testing.assert_close(fast.cross, want.detach(), rtol=1e-5, atol=1e-7)
    (grad_ref,) = torch.autograd.grad(want.sum(), q)
    torch.testing.assert_close(gradient, grad_ref, rtol=1e-4, atol=1e-6)
    # Descending E_cross alone takes the fingers apart.
    result = optimize_grasps(allegro, sphere, FAR[0], targets, links, valid, cfg, q_init=q.detach())
    assert allegro.pair_penetration(result.q, pairs).max() <= 0.001


def test_problem_penetration_with_a_margin_equals_the_reference(tiny_hand, sphere):
    q, targets, links, valid = _problem_inputs(tiny_hand)
    tip = tiny_hand.link_poses(q)[:, tiny_hand.link_index("finger1_distal"), :3, 3].detach()
    T = translation(0.0, batch=3)
    T[:, :3, 3] = -tip + torch.tensor([0.0, 0.0, SPHERE_RADIUS + 0.004])  # ball just below the tip
    cfg = _one_term("pen", penetration_samples=None, penetration_margin=0.01)
    fast, gradient = _value_and_gradient(_Problem(tiny_hand, sphere, T, targets, links, valid, cfg), q)
    want = penetration_energy(sphere, T, tiny_hand.surface_at(q)[0], margin=0.01)
    assert want.min() > 0
    torch.testing.assert_close(fast.pen, want.detach(), rtol=1e-5, atol=1e-7)
    (grad_ref,) = torch.autograd.grad(want.sum(), q)
    torch.testing.assert_close(gradient, grad_ref, rtol=1e-4, atol=1e-6)


def test_penetration_margin_keeps_a_clearance(tiny_hand, sphere):
    # A target at the centre of a ball in front of finger1 pulls the finger onto the ball: without a
    # clearance it stops on the surface, with one it stops about that far out.
    q = tiny_hand.open_q[None]
    tip = tiny_hand.link_poses(q)[0, tiny_hand.link_index("finger1_distal"), :3, 3]
    centre = tip + 0.05 * torch.tensor(tiny_hand.config.palm_normal, dtype=torch.float32)
    T = translation(*(-centre).tolist())
    link = torch.tensor([[tiny_hand.link_index("finger1_distal")]])
    closest = []
    for margin in (0.0, 0.004):
        cfg = OptimizeConfig(
            iterations=200,
            penetration_samples=None,
            penetration_margin=margin,
        )
        result = optimize_grasps(
            tiny_hand, sphere, T, centre[None, None], link, torch.ones(1, 1, dtype=torch.bool), cfg
        )
        x = tiny_hand.surface_at(result.q)[0] @ T[0, :3, :3].T + T[0, :3, 3]
        closest.append(sphere.signed_distance(x).min().item())
        assert result.q[0, 0] > 0.05  # the finger did close
    assert abs(closest[0]) < 0.001 and closest[1] > 0.003


def test_penetration_subset_is_rescaled(tiny_hand, sphere):
    q, targets, links, valid = _problem_inputs(tiny_hand)
    T = translation(-0.03, 0.0, -0.03, batch=3)
    full = _Problem(tiny_hand, sphere, T, targets, links, valid, OptimizeConfig(penetration_samples=None))
    part = _Problem(tiny_hand, sphere, T, targets, links, valid, OptimizeConfig(penetration_samples=64))
    subset = part.penetration
    assert len(subset.points) == 64 and subset.scale == len(tiny_hand.surface.points) / 64
    posed = subset.posed(tiny_hand.link_poses(q))
    want = subset.scale * penetration_energy(sphere, T, posed)
    got = part.energies_and_gradient(q.detach(), None, False)[0].pen
    torch.testing.assert_close(got, want.detach(), rtol=1e-5, atol=1e-7)
    assert full.energies_and_gradient(q.detach(), None, False)[0].pen.sum() > 0


def test_incremental_search_equals_fresh_search(tiny_hand):
    q, targets, links, valid = _problem_inputs(tiny_hand)
    search_targets = _LinkFrameTargets(targets, links, valid, tiny_hand.handprint, len(tiny_hand.link_names))
    search = None
    path = torch.linspace(0, 1, 25)[:, None, None] * (tiny_hand.upper - tiny_hand.lower)
    for offset in path:
        poses = tiny_hand.link_poses(tiny_hand.clamp_q(q.detach() * 0.2 + offset))
        incremental, search = search_targets.residuals(poses, search)
        fresh, _ = search_targets.residuals(poses, None)
        torch.testing.assert_close(incremental, fresh)


def test_inside_test_on_a_grid_that_is_not_cubic():
    shape, spacing = (20, 24, 28), np.array([0.004, 0.0035, 0.003])
    origin = -0.5 * spacing * (np.array(shape) - 1)
    axes = [origin[a] + spacing[a] * np.arange(shape[a]) for a in range(3)]
    nodes = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)
    values = (np.linalg.norm(nodes, axis=-1) - 0.02).astype(np.float32)
    ball = GraspObject(
        name="ball",
        points=np.zeros((1, 3), dtype=np.float32),
        normals=np.ones((1, 3), dtype=np.float32),
        sdf_grid=SdfGrid(values=values, origin=origin, spacing=spacing),
    )
    inside = _InsideCandidates(ball, torch.device("cpu"))
    assert isinstance(inside.upper, torch.Tensor)
    x = (torch.rand(20000, 3, generator=torch.Generator().manual_seed(6)) - 0.5) * 0.1
    grid_from_object = inside.grid_from_object
    assert grid_from_object is not None
    maybe = inside(x @ grid_from_object[:3, :3].T + grid_from_object[:3, 3])
    phi = ball.signed_distance(x)
    assert (phi < 0).sum() > 100 and maybe[phi < 0].all() and not maybe[phi > 0.01].any()


@pytest.mark.parametrize("name", ["sphere", "small_cube", "mug"])
def test_inside_test_never_misses_a_point_inside(name):
    T = torch.tensor(
        [[0.0, -1.0, 0.0, 0.02], [0.6, 0.0, -0.8, -0.01], [0.8, 0.0, 0.6, 0.03], [0.0, 0.0, 0.0, 1.0]]
    )
    obj = load_object(OBJECTS / f"{name}.obj").transformed(T)  # a grid seen from a rotated frame
    generator = torch.Generator().manual_seed(5)
    surface = torch.as_tensor(obj.points[:2000])
    x = torch.cat(
        [
            surface + 0.004 * torch.randn(2000, 3, generator=generator),
            surface[:500] * 1.5 + 0.03 * torch.rand(1),
        ]
    )
    inside = _InsideCandidates(obj, torch.device("cpu"))
    grid_from_object = inside.grid_from_object
    assert grid_from_object is not None
    u = x @ grid_from_object[:3, :3].T + grid_from_object[:3, 3]
    maybe = inside(u)
    phi = obj.signed_distance(x)
    assert (phi < 0).sum() > 100
    assert maybe[phi < 0].all()
    assert not maybe[phi > 0.02].any()  # and it does cull


# The optimiser ----------------------------------------------------------------------------------


@pytest.mark.parametrize("margin", [0.0, 0.01])
def test_written_out_gradient_equals_autograd_through_the_reference_energies(tiny_hand, sphere, margin):
    # Every term active: targets off the hand, the ball around finger1's distal phalanx, fingers
    # close enough to self-penetrate, and joint values beyond the limits.
    q, targets, links, valid = _problem_inputs(tiny_hand)
    q = q.detach()
    q[0] = tiny_hand.upper + 0.1
    q[1, 0] = tiny_hand.lower[0] - 0.2
    tip = tiny_hand.link_poses(q)[:, tiny_hand.link_index("finger1_distal"), :3, 3]
    T = translation(0.0, batch=3)
    T[:, :3, 3] = -tip
    cfg = OptimizeConfig(penetration_margin=margin, self_penetration_margin=0.06, penetration_samples=None)
    problem = _Problem(tiny_hand, sphere, T, targets, links, valid, cfg)
    leaf = q.clone().requires_grad_(True)
    poses = tiny_hand.link_poses(leaf)
    terms = {
        "dist": contact_distance_energy(
            targets, links, valid, tiny_hand.handprint_at(leaf)[0], tiny_hand.handprint.link_index
        ),
        "pen": penetration_energy(sphere, T, tiny_hand.surface_at(leaf)[0], margin),
        "spen": self_penetration_energy(poses, link_box_centres(tiny_hand), tiny_hand.collision_pairs, 0.06),
        "joints": joint_limit_energy(leaf, tiny_hand.lower, tiny_hand.upper),
    }
    total = (
        cfg.weight_dist * terms["dist"]
        + cfg.weight_pen * terms["pen"]
        + cfg.weight_spen * terms["spen"]
        + cfg.weight_joints * terms["joints"]
    )
    (want,) = torch.autograd.grad(total.sum(), leaf)
    written, gradient, _ = problem.energies_and_gradient(q, None, True)
    for term, value in terms.items():
        assert value.min() > 0 or term == "joints"
        torch.testing.assert_close(getattr(written, term), value.detach(), rtol=1e-5, atol=1e-8)
    assert terms["joints"][:2].min() > 0
    torch.testing.assert_close(written.total, total.detach(), rtol=1e-5, atol=1e-8)
    assert gradient is not None
    torch.testing.assert_close(gradient, want, rtol=1e-4, atol=1e-5)
    values, none, _ = problem.energies_and_gradient(q, None, False)
    assert none is None and torch.equal(values.total, written.total)


def test_batched_equals_one_by_one(tiny_hand, sphere):
    q_start, targets, links, valid = _problem_inputs(tiny_hand)
    T = translation(-0.02, 0.0, -0.06, batch=3)  # the ball touches the fingers
    cfg = OptimizeConfig(iterations=25)
    batched = optimize_grasps(tiny_hand, sphere, T, targets, links, valid, cfg, q_init=q_start.detach())
    for b in range(3):
        alone = optimize_grasps(
            tiny_hand,
            sphere,
            T[b : b + 1],
            targets[b : b + 1],
            links[b : b + 1],
            valid[b : b + 1],
            cfg,
            q_init=q_start.detach()[b],
        )
        torch.testing.assert_close(batched.q[b : b + 1], alone.q, atol=1e-5, rtol=0)
        torch.testing.assert_close(
            batched.energies.total[b : b + 1], alone.energies.total, atol=1e-6, rtol=1e-4
        )


def test_reaches_targets_on_the_handprint_of_a_known_configuration(load_gripper, sphere):
    allegro = load_gripper("allegro")
    q_star = (0.5 * allegro.lower + 0.5 * allegro.upper)[None]
    # A configuration the optimiser may reach: no two links inside each other (E_cross = 0).
    assert allegro.pair_penetration(q_star, allegro.collision_pairs).max() < 0
    fingers = ["link_3.0", "link_7.0", "link_11.0", "link_15.0", "link_2.0", "link_14.0"]
    targets, links = handprint_targets(allegro, q_star, fingers)
    valid = torch.ones(links.shape, dtype=torch.bool)
    history: list[float] = []
    result = optimize_grasps(
        allegro,
        sphere,
        FAR,
        targets,
        links,
        valid,
        OptimizeConfig(record_history=True),
        callback=lambda step, q, e: history.append(e.dist.item()),
    )
    start = optimize_grasps(allegro, sphere, FAR, targets, links, valid, OptimizeConfig(iterations=0))
    assert start.contact_distance.item() > 0.02
    assert result.contact_distance.item() < 0.1 * start.contact_distance.item()
    assert result.contact_distance.item() < 0.005
    assert result.energies.total.item() < 0.01 * result.history[0].total.item()
    assert len(history) == len(result.history) == 151


def test_joints_stay_within_limits(tiny_hand, sphere):
    # Targets far beyond reach pull every joint against its limits; the start is outside them.
    targets = torch.tensor([[[0.5, 0.3, -0.2], [0.5, -0.3, -0.2], [0.5, 0.5, 0.2]]])
    links = torch.tensor([[tiny_hand.link_index(n) for n in ("finger1_tip", "finger2_tip", "thumb_tip")]])
    valid = torch.ones(1, 3, dtype=torch.bool)
    seen = []
    q_init = torch.tensor([[2.0, -1.0, 0.5, 1.7, 0.3]])
    result = optimize_grasps(
        tiny_hand,
        sphere,
        FAR,
        targets,
        links,
        valid,
        OptimizeConfig(iterations=60),
        q_init=q_init,
        callback=lambda step, q, e: seen.append(q),
    )
    for q in [result.q, *seen]:
        assert (q >= tiny_hand.lower).all() and (q <= tiny_hand.upper).all()
    assert result.energies.joints.item() == 0.0
    unclamped = optimize_grasps(
        tiny_hand,
        sphere,
        FAR,
        targets,
        links,
        valid,
        OptimizeConfig(iterations=0, clamp_to_limits=False),
        q_init=q_init,
    )
    expected = math.sqrt(0.5**2 + 0.2**2) + 1.0  # limits [0, 1.5]: 0.5 and 0.2 above, 1.0 below
    torch.testing.assert_close(unclamped.energies.joints, torch.tensor([expected]))


def test_pushes_a_penetrating_finger_out(tiny_hand, sphere):
    q = torch.tensor([[0.3, 0.3, 0.3, 0.3, 0.3]])
    tip = tiny_hand.link_poses(q)[0, tiny_hand.link_index("finger1_distal"), :3, 3]
    T = translation(*(-tip + torch.tensor([-0.03, 0.0, 0.0])).tolist())
    none = torch.zeros(1, 0, dtype=torch.long)
    result = optimize_grasps(
        tiny_hand, sphere, T, torch.zeros(1, 0, 3), none, none.bool(), OptimizeConfig(iterations=80), q_init=q
    )
    start = optimize_grasps(
        tiny_hand, sphere, T, torch.zeros(1, 0, 3), none, none.bool(), OptimizeConfig(iterations=0), q_init=q
    )
    assert start.max_penetration.item() > 0.005
    assert result.max_penetration.item() < 0.3 * start.max_penetration.item()
    assert result.energies.dist.item() == 0.0 and math.isnan(result.contact_distance.item())


def test_result_layout_history_and_callback(tiny_hand, sphere):
    q, targets, links, valid = _problem_inputs(tiny_hand)
    calls = []
    result = optimize_grasps(
        tiny_hand,
        sphere,
        FAR[0],
        targets,
        links,
        valid,
        OptimizeConfig(iterations=5, record_history=True),
        callback=lambda step, q, e: calls.append((step, q.shape, type(e))),
    )
    assert [c[0] for c in calls] == list(range(6)) and all(c[1] == (3, 5) and c[2] is Energies for c in calls)
    assert len(result.history) == 6 and all(e.total.shape == (3,) for e in result.history)
    assert set(Energies._fields) == {"total", "dist", "pen", "spen", "joints", "cross"}
    for term in result.energies:
        assert term.shape == (3,) and not term.requires_grad
    assert result.q.shape == (3, 5) and result.T_object_palm.shape == (3, 4, 4)
    assert result.max_penetration.shape == result.contact_distance.shape == result.best_step.shape == (3,)
    best = torch.stack([e.total for e in result.history]).min(dim=0).values
    torch.testing.assert_close(result.energies.total, best)
    quiet = optimize_grasps(tiny_hand, sphere, FAR[0], targets, links, valid, OptimizeConfig(iterations=5))
    assert quiet.history == []
    last = optimize_grasps(
        tiny_hand, sphere, FAR[0], targets, links, valid, OptimizeConfig(iterations=5, keep_best=False)
    )
    assert (last.best_step == 5).all()


def test_optimises_a_hand_whose_wrist_moves_the_palm(wristed_hand, sphere):
    # Targets on the base link, which in the palm frame only the wrist moves, and on the finger:
    # per link the handprint points of largest and smallest y and of largest z, posed at q_star.
    q_star = torch.tensor([[0.6, 0.8]])
    template = wristed_hand.handprint
    index = []
    for name in ("base", "finger"):
        columns = (template.link_index == wristed_hand.link_index(name)).nonzero(as_tuple=True)[0]
        points = template.points[columns]
        index += [columns[i] for i in (points[:, 1].argmax(), points[:, 1].argmin(), points[:, 2].argmax())]
    chosen = torch.stack(index)
    targets = wristed_hand.handprint_at(q_star)[0][:, chosen]
    links = template.link_index[chosen][None]
    valid = torch.ones(links.shape, dtype=torch.bool)
    start = optimize_grasps(wristed_hand, sphere, FAR, targets, links, valid, OptimizeConfig(iterations=0))
    result = optimize_grasps(wristed_hand, sphere, FAR, targets, links, valid, OptimizeConfig())
    assert start.contact_distance.item() > 0.005
    assert result.contact_distance.item() < 0.2 * start.contact_distance.item()
    assert abs(result.q[0, 0].item() - 0.6) < 0.05  # the wrist found its angle


def test_smoke_every_registered_gripper(registered, sphere):
    q, targets, links, valid = _problem_inputs(registered, batch=2)
    result = optimize_grasps(
        registered,
        sphere,
        translation(0.0, 0.0, -0.08, batch=2),
        targets,
        links,
        valid,
        OptimizeConfig(iterations=3),
    )
    assert result.q.shape == (2, registered.num_joints)
    assert all(torch.isfinite(term).all() for term in result.energies)


def test_rejects_bad_input(tiny_hand, sphere):
    targets, links, valid = (
        torch.zeros(2, 3, 3),
        torch.zeros(2, 3, dtype=torch.long),
        torch.ones(2, 3, dtype=torch.bool),
    )
    with pytest.raises(GoagError, match="targets"):
        optimize_grasps(tiny_hand, sphere, FAR[0], targets[0], links, valid)
    with pytest.raises(GoagError, match="target_links"):
        optimize_grasps(tiny_hand, sphere, FAR[0], targets, links + 99, valid)
    with pytest.raises(GoagError, match="target_valid"):
        optimize_grasps(tiny_hand, sphere, FAR[0], targets, links, valid.float())
    with pytest.raises(GoagError, match="T_object_palm"):
        optimize_grasps(tiny_hand, sphere, torch.eye(4).repeat(3, 1, 1), targets, links, valid)
    with pytest.raises(GoagError, match="q_init"):
        optimize_grasps(tiny_hand, sphere, FAR[0], targets, links, valid, q_init=torch.zeros(3, 5))
    # Padding may carry any label (the data pipeline uses -1).
    optimize_grasps(
        tiny_hand, sphere, FAR[0], targets, links - 1, valid & False, OptimizeConfig(iterations=1)
    )


@pytest.mark.parametrize(
    "bad",
    [
        {"lr": 0.0},
        {"iterations": -1},
        {"weight_pen": -1.0},
        {"penetration_samples": 0},
        {"self_penetration_margin": -0.1},
    ],
)
def test_config_validation(bad):
    with pytest.raises(GoagError):
        OptimizeConfig(**bad)


def test_release_defaults():
    cfg = OptimizeConfig()
    assert (cfg.lr, cfg.iterations) == (0.02, 150)
    assert (cfg.weight_dist, cfg.weight_pen, cfg.weight_spen, cfg.weight_joints) == (1.0, 50.0, 0.1, 1.0)
