"""Force closure: hand-computed cases, friction cones, wrenches, per-link barycentres."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
import torch

from goag.plan.force_closure import (
    ForceClosureResult,
    FrictionConfig,
    contact_wrenches,
    force_closure_batch,
    friction_cone_edges,
    is_force_closure,
    link_barycentres,
)

CFG = FrictionConfig(mu=0.3)
HALF = 0.03  # box half-extent along x [m]
RADIUS = 0.04  # sphere radius [m]
X = np.array([1.0, 0.0, 0.0])


def _sphere_contacts(directions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    n = directions / np.linalg.norm(directions, axis=1, keepdims=True)
    return RADIUS * n, n


def _ring(elevations_deg: list[float]) -> np.ndarray:
    """Unit directions 120 degrees apart in azimuth, at the given elevations."""
    az = np.deg2rad([0.0, 120.0, 240.0])
    el = np.deg2rad(elevations_deg)
    return np.stack([np.cos(az) * np.cos(el), np.sin(az) * np.cos(el), np.sin(el)], axis=1)


TETRAHEDRON = np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]], dtype=float) / math.sqrt(3)

# Point contacts, mu = 0.3, object centred at the origin, torques about the contacts' mean.
CASES = {
    # Two antipodal point contacts: every r x f has zero component along the line joining them
    # (r is parallel to it), so the torque about that line is never resisted: the wrenches span
    # only 5 dimensions. Not in force closure in 6-D, whatever mu.
    "pinch_two_points": (np.array([[HALF, 0, 0], [-HALF, 0, 0]]), np.array([X, -X]), False),
    # Antipodal pinch with a pad patch on each face (two contacts per face, 2 cm apart along z):
    # opposite tangential forces at z = +-1 cm give the torque about x that a two-point pinch lacks;
    # the squeeze (normal forces) is an internal force strictly inside every cone. In closure.
    "pinch_two_patches": (
        np.array([[HALF, 0, 0.01], [HALF, 0, -0.01], [-HALF, 0, 0.01], [-HALF, 0, -0.01]]),
        np.array([X, X, -X, -X]),
        True,
    ),
    # Thumb on one face, two phalanges on the other: same argument with a 1 + 2 split.
    "pinch_one_against_two": (
        np.array([[HALF, 0, 0], [-HALF, 0, 0.01], [-HALF, 0, -0.01]]),
        np.array([X, -X, -X]),
        True,
    ),
    # All contacts on one face: every force pushes along -x, so no wrench with f_x > 0 is reachable.
    "one_face": (
        np.array([[HALF, 0.01, 0.01], [HALF, -0.01, 0.01], [HALF, 0.01, -0.01], [HALF, -0.01, -0.01]]),
        np.array([X, X, X, X]),
        False,
    ),
    # Three fingers 120 degrees apart on the equator of a sphere. The normals are coplanar and sum to
    # zero, so an equal squeeze is an internal force strictly inside every cone. The tangential forces
    # reach all of R^6: the horizontal tangents u_i give (f_x, f_y, tau_z = R sum b_i) through the
    # invertible 3x3 map [u_i; 1], the vertical tangents give (f_z, tau_x, tau_y) = (sum a_i,
    # -R sum a_i u_i) through the invertible [1; u_i] (three non-collinear points). Squeeze + any small
    # tangential load stays inside the cones, so every wrench is resisted: in closure for any mu > 0.
    "sphere_three_equator": (*_sphere_contacts(_ring([0.0, 0.0, 0.0])), True),
    # Same three fingers alternating 20 degrees above/below the equator: the normals no longer sum to
    # zero alone, but they still positively span R^3 together with friction; in closure.
    "sphere_three_alternating": (*_sphere_contacts(_ring([20.0, -20.0, 20.0])), True),
    # Four tetrahedral contacts: the normals alone positively span R^3; friction adds the torques.
    "sphere_tetrahedron": (*_sphere_contacts(TETRAHEDRON), True),
    # A single contact can only push.
    "single_contact": (np.array([[HALF, 0, 0]]), np.array([X]), False),
}


@pytest.mark.parametrize("name", list(CASES))
def test_case_table(name: str) -> None:
    points, normals, expected = CASES[name]
    result = is_force_closure(points, normals, cfg=CFG)
    assert isinstance(result, ForceClosureResult)
    assert result.passed is expected
    assert result.num_contacts == len(points)
    if expected:
        assert result.margin > CFG.tolerance
    else:
        assert result.margin <= CFG.tolerance


def test_one_face_margin_is_minus_distance_to_hull() -> None:
    """Every edge, hence every hull point, has f_x = -1/sqrt(1 + mu^2): distance >= 1/sqrt(1.09)."""
    points, normals, _ = CASES["one_face"]
    result = is_force_closure(points, normals, cfg=CFG)
    assert result.margin <= -1.0 / math.sqrt(1.0 + CFG.mu**2) + 1e-6


def test_single_contact_margin_is_exact_distance() -> None:
    """One contact at the reference point: wrenches [f_j, 0]; the nearest hull point is the cone axis
    mean -n cos(atan mu), at distance 1/sqrt(1 + mu^2); with mu = 0 it is the single wrench [-n, 0]."""
    points, normals, _ = CASES["single_contact"]
    assert is_force_closure(points, normals, cfg=CFG).margin == pytest.approx(-1 / math.sqrt(1.09), abs=1e-6)
    frictionless = replace(CFG, mu=0.0)
    assert is_force_closure(points, normals, cfg=frictionless).margin == pytest.approx(-1.0, abs=1e-6)


def test_antipodal_frictionless_fails_with_zero_margin() -> None:
    """mu = 0: the wrenches are [+-x, 0] (rank 1); the origin is their midpoint, on the flat hull."""
    points, normals, _ = CASES["pinch_two_points"]
    result = is_force_closure(points, normals, cfg=replace(CFG, mu=0.0))
    assert not result.passed
    assert result.margin == pytest.approx(0.0, abs=1e-9)


def test_sphere_frictionless_fails() -> None:
    """Without friction every force passes through the sphere's centre: no torque at all."""
    points, normals = _sphere_contacts(TETRAHEDRON)
    assert not is_force_closure(points, normals, cfg=replace(CFG, mu=0.0)).passed


def test_soft_finger_makes_two_point_pinch_pass() -> None:
    """Torsional friction about the normals supplies the missing torque about the pinch axis."""
    points, normals, _ = CASES["pinch_two_points"]
    assert is_force_closure(points, normals, cfg=replace(CFG, torsional_friction=0.005)).passed
    assert contact_wrenches(points, normals, cfg=replace(CFG, torsional_friction=0.005)).shape == (32, 6)


@pytest.mark.parametrize("name", ["sphere_tetrahedron", "sphere_three_equator", "pinch_two_patches"])
def test_margin_increases_with_mu(name: str) -> None:
    points, normals, _ = CASES[name]
    margins = [
        is_force_closure(points, normals, cfg=replace(CFG, mu=mu)).margin for mu in (0.1, 0.3, 0.5, 1.0)
    ]
    assert all(a < b for a, b in zip(margins, margins[1:], strict=False))


def test_closure_independent_of_reference_and_scale_margin_translation_invariant() -> None:
    points, normals, _ = CASES["sphere_three_alternating"]
    base = is_force_closure(points, normals, cfg=CFG)
    for center, scale in [((0.01, -0.02, 0.005), None), (None, 0.2), ((0.0, 0.0, 0.0), 0.01)]:
        assert is_force_closure(points, normals, center, replace(CFG, torque_scale=scale)).passed
    shifted = is_force_closure(points + np.array([0.3, -0.1, 2.0]), normals, cfg=CFG)
    assert shifted.margin == pytest.approx(base.margin, abs=1e-9)
    # Default rho = max ||p - c|| makes the margin independent of the object's size.
    assert is_force_closure(10 * points, normals, cfg=CFG).margin == pytest.approx(base.margin, abs=1e-9)


@pytest.mark.parametrize("mu", [0.0, 0.3, 0.5, 1.2])
def test_friction_cone_edges_angle(mu: float) -> None:
    rng = np.random.default_rng(0)
    normals = rng.normal(size=(5, 3))
    normals[0] = X  # the tangent-basis branch for normals along x
    unit = normals / np.linalg.norm(normals, axis=1, keepdims=True)
    edges = friction_cone_edges(3.0 * normals, mu, 8)
    assert edges.shape == (5, 8, 3)
    np.testing.assert_allclose(np.linalg.norm(edges, axis=-1), 1.0, atol=1e-12)
    cos = np.einsum("kej,kj->ke", edges, -unit)
    np.testing.assert_allclose(np.arccos(np.clip(cos, -1, 1)), math.atan(mu), atol=1e-7)
    tangential = edges - cos[..., None] * -unit[:, None, :]
    np.testing.assert_allclose(tangential.sum(axis=1), 0.0, atol=1e-12)  # evenly spread around -n


def test_contact_wrenches_torque_is_r_cross_f() -> None:
    rng = np.random.default_rng(1)
    points = rng.normal(size=(4, 3))
    normals = rng.normal(size=(4, 3))
    center = np.array([0.1, 0.2, -0.3])
    w = contact_wrenches(points, normals, center, replace(CFG, torque_scale=1.0))
    f = friction_cone_edges(normals, CFG.mu, CFG.num_edges)
    assert w.shape == (4 * 8, 6)
    np.testing.assert_allclose(w[:, :3], f.reshape(-1, 3))
    np.testing.assert_allclose(w[:, 3:], np.cross(np.repeat(points - center, 8, axis=0), f.reshape(-1, 3)))
    # Default scale: rho = max ||p - c||.
    rho = np.linalg.norm(points - center, axis=1).max()
    np.testing.assert_allclose(contact_wrenches(points, normals, center, CFG)[:, 3:], w[:, 3:] / rho)


def test_batch_equals_loop_and_accepts_torch() -> None:
    sets = [(p, n) for p, n, _ in CASES.values()]
    batch = force_closure_batch([(torch.as_tensor(p), torch.as_tensor(n)) for p, n in sets], cfg=CFG)
    _assert_batch_matches(batch, [is_force_closure(p, n, cfg=CFG) for p, n in sets])
    with pytest.raises(ValueError, match="centers"):
        force_closure_batch(sets, centers=[None], cfg=CFG)


def test_no_contacts_fails() -> None:
    result = is_force_closure(np.zeros((0, 3)), np.zeros((0, 3)), cfg=CFG)
    assert result == ForceClosureResult(False, -math.inf, 0)


@pytest.mark.parametrize(
    ("points", "normals", "match"),
    [
        (np.zeros((3, 2)), np.ones((3, 2)), "points"),
        (np.zeros((3, 3)), np.ones((2, 3)), "normals"),
        (np.full((3, 3), np.nan), np.ones((3, 3)), "NaN"),
        (np.zeros((3, 3)), np.zeros((3, 3)), "non-zero"),
    ],
)
def test_bad_inputs_raise(points: np.ndarray, normals: np.ndarray, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        is_force_closure(points, normals, cfg=CFG)


def test_bad_config_raises() -> None:
    with pytest.raises(ValueError, match="mu"):
        FrictionConfig(mu=-0.1)
    with pytest.raises(ValueError, match="num_edges"):
        FrictionConfig(num_edges=2)
    with pytest.raises(ValueError, match="torque_scale"):
        FrictionConfig(torque_scale=0.0)
    with pytest.raises(ValueError, match="center"):
        is_force_closure(*CASES["single_contact"][:2], center=(0.0, 0.0), cfg=CFG)


def test_link_barycentres_groups_and_projects() -> None:
    surface = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, 0, 1]], dtype=float)
    surface_normals = 2.0 * surface  # not unit: returned normals are normalised
    contacts = np.array(
        [
            [1.1, 0.0, 0.2],  # link 2: mean (1.0, 0.1, 0.0) -> (1, 0, 0)
            [0.9, 0.2, -0.2],
            [0.1, 0.9, 0.0],  # link 0: alone -> (0, 1, 0)
            [0.0, 0.0, 5.0],  # no link: ignored
            [-0.2, 0.0, 1.2],  # link 7: mean (-0.1, 0, 1.05) -> (0, 0, 1)
            [0.0, 0.0, 0.9],
        ]
    )
    labels = np.array([2, 2, 0, -1, 7, 7])
    points, normals, links = link_barycentres(contacts, labels, surface, surface_normals)
    np.testing.assert_array_equal(links, [0, 2, 7])
    np.testing.assert_allclose(points, surface[[2, 0, 3]])
    np.testing.assert_allclose(normals, surface[[2, 0, 3]])
    t_points, t_normals, t_links = link_barycentres(
        torch.as_tensor(contacts, dtype=torch.float32),
        torch.as_tensor(labels),
        torch.as_tensor(surface),
        torch.as_tensor(surface_normals),
    )
    assert isinstance(t_points, np.ndarray)
    np.testing.assert_array_equal(t_links, links)
    np.testing.assert_allclose(t_points, points)
    np.testing.assert_allclose(t_normals, normals)


def test_link_barycentres_empty_and_errors() -> None:
    surface = np.eye(3)
    points, normals, links = link_barycentres(np.zeros((2, 3)), np.array([-1, -1]), surface, surface)
    assert points.shape == (0, 3) and normals.shape == (0, 3) and links.shape == (0,)
    with pytest.raises(ValueError, match="link_labels"):
        link_barycentres(np.zeros((2, 3)), np.array([0, 1, 2]), surface, surface)
    with pytest.raises(ValueError, match="integers"):
        link_barycentres(np.zeros((2, 3)), np.array([0.5, 1.0]), surface, surface)
    with pytest.raises(ValueError, match="NaN"):
        link_barycentres(np.full((2, 3), np.nan), np.array([0, 1]), surface, surface)


def test_barycentres_feed_force_closure() -> None:
    """Three fingers on a sphere, each link touching a small patch: one barycentre per link, in closure."""
    rng = np.random.default_rng(2)
    surface = rng.normal(size=(4000, 3))
    surface /= np.linalg.norm(surface, axis=1, keepdims=True)
    centres = _ring([0.0, 0.0, 0.0])
    contacts = np.concatenate([c + 0.02 * rng.normal(size=(10, 3)) for c in centres])
    labels = np.repeat([4, 1, 9], 10)
    points, normals, links = link_barycentres(contacts, labels, RADIUS * surface, surface)
    assert links.tolist() == [1, 4, 9]
    assert is_force_closure(points, normals, cfg=CFG).passed


def test_fast_outside_test_agrees_with_the_wrench_hull():
    # The least-squares shortcut for sets whose origin is outside must give Qhull's verdict.
    from scipy.spatial import ConvexHull

    from goag.plan.force_closure import contact_wrenches

    rng = np.random.default_rng(3)
    passed = 0
    for _ in range(200):
        k = int(rng.integers(2, 6))
        normals = rng.normal(size=(k, 3))
        normals /= np.linalg.norm(normals, axis=1, keepdims=True)
        points = 0.04 * normals + 0.005 * rng.normal(size=(k, 3))  # on a sphere of 4 cm, roughly
        result = is_force_closure(points, normals, center=np.zeros(3))
        w = contact_wrenches(points, normals, np.zeros(3), FrictionConfig())
        try:
            offsets = ConvexHull(w).equations[:, -1]
            expected = bool(np.all(offsets < -FrictionConfig().tolerance))
        except Exception:
            expected = False
        assert result.passed == expected
        passed += expected
    assert 20 < passed < 180, "the random sets should mix passes and failures"


def test_link_barycentres_with_a_tree_equal_the_brute_force() -> None:
    from scipy.spatial import KDTree

    rng = np.random.default_rng(5)
    surface = rng.normal(size=(3000, 3))
    surface /= np.linalg.norm(surface, axis=1, keepdims=True)
    normals = surface * rng.uniform(0.5, 2.0, size=(3000, 1))  # not unit: both paths normalise
    tree = KDTree(surface)
    for _ in range(20):
        contacts = rng.normal(scale=0.8, size=(40, 3))
        labels = rng.integers(-1, 6, size=40)
        brute = link_barycentres(contacts, labels, surface, normals)
        fast = link_barycentres(contacts, labels, surface, normals, tree)
        for a, b in zip(brute, fast, strict=True):
            np.testing.assert_allclose(a, b, atol=1e-12)


def _assert_batch_matches(batch: list[ForceClosureResult], loop: list[ForceClosureResult]) -> None:
    """Same verdicts and sizes. A set the batch rejected by a separating plane reports a margin
    between the loop's (minus the exact distance) and 0; a set it accepted by the linear programme,
    one between the tolerance and the loop's exact margin."""
    assert [r.passed for r in batch] == [r.passed for r in loop]
    assert [r.num_contacts for r in batch] == [r.num_contacts for r in loop]
    for fast, exact in zip(batch, loop, strict=True):
        if fast.margin == pytest.approx(exact.margin, abs=1e-12):
            continue
        if fast.passed:
            assert CFG.tolerance < fast.margin <= exact.margin + 1e-9
        else:
            assert exact.margin - 1e-9 <= fast.margin < 0.0


@pytest.mark.parametrize("torsional", [0.0, 0.004])
def test_batch_agrees_with_the_loop_on_random_sets(torsional: float) -> None:
    rng = np.random.default_rng(4)
    cfg = replace(CFG, torsional_friction=torsional)
    sets, centers = [], []
    for _ in range(300):
        k = int(rng.integers(0, 7))
        normals = rng.normal(size=(k, 3))
        normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-9)
        sets.append((0.04 * normals + 0.005 * rng.normal(size=(k, 3)), normals))
        centers.append(rng.normal(scale=0.005, size=3) if k % 2 else None)
    batch = force_closure_batch(sets, centers, cfg)
    loop = [is_force_closure(p, n, c, cfg) for (p, n), c in zip(sets, centers, strict=True)]
    _assert_batch_matches(batch, loop)
    assert force_closure_batch(sets, centers, cfg, exact_margins=True) == loop
    rejected_fast = sum(
        not f.passed and f.margin != pytest.approx(e.margin, abs=1e-12)
        for f, e in zip(batch, loop, strict=True)
    )
    assert 20 < sum(r.passed for r in loop) < 280, "the random sets should mix passes and failures"
    assert rejected_fast > 50, "the separating-plane search should settle most failures"


def test_interior_certificates_bound_the_exact_margin() -> None:
    # Weights from the analytic centre, and from the linear programme where the centre proves
    # nothing, must give lower bounds of the hull's margin; on sets in force closure the centre
    # alone usually suffices, and a set whose origin lies on the hull's boundary is never certified.
    from scipy.spatial import ConvexHull

    from goag.plan.force_closure import _analytic_centre, _bound_from_weights, _inside_bound

    rng = np.random.default_rng(11)
    inside, by_centre = 0, 0
    for _ in range(150):
        k = int(rng.integers(3, 6))
        normals = rng.normal(size=(k, 3))
        normals /= np.linalg.norm(normals, axis=1, keepdims=True)
        w = contact_wrenches(0.04 * normals, normals, np.zeros(3), CFG)
        smallest = float(np.linalg.svd(w, compute_uv=False)[-1])
        offsets = ConvexHull(w).equations[:, -1]
        margin = float(np.min(-offsets)) if np.all(offsets < 0) else -1.0
        bound = _inside_bound(w, smallest, CFG.tolerance)
        assert bound <= max(margin, 0.0) + 1e-12
        if margin > 1e-3:
            inside += 1
            centre = _analytic_centre(w)
            assert centre is not None
            by_centre += _bound_from_weights(w, centre, smallest) > CFG.tolerance
            assert bound > CFG.tolerance
    assert inside > 20
    assert by_centre >= 0.9 * inside
    # A set in force closure shifted so that the origin sits on a facet of its hull: margin 0.
    points, normals = _sphere_contacts(TETRAHEDRON)
    w = contact_wrenches(points, normals, np.zeros(3), CFG)
    hull = ConvexHull(w)
    w = w - w[hull.simplices[0]].mean(axis=0)
    smallest = float(np.linalg.svd(w, compute_uv=False)[-1])
    assert smallest > 1e-3
    assert _inside_bound(w, smallest, CFG.tolerance) <= CFG.tolerance
