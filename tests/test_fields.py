"""Aligned distance, distance field and contact field."""

import math

import pytest
import torch

from goag.hand.fields import (
    FieldConfig,
    contact_field,
    contact_from_distance,
    distance_field,
    negate_normals,
    pair_cost,
    pair_cost_matrix,
)

RELEASE = FieldConfig()
PAPER = FieldConfig(distance="paper", contact="paper")


def _pad():
    """One pad point at the origin facing +z (outward normal)."""
    return torch.zeros(1, 1, 3), torch.tensor([[[0.0, 0.0, 1.0]]])


def test_release_distance_hand_computed():
    p, n = _pad()
    # Straight in front of the pad at 1 cm: cos = 1, cost = d, field = sqrt(0.01 / 0.1).
    w = torch.tensor([[0.0, 0.0, 0.01]])
    assert distance_field(p, n, w, RELEASE).item() == pytest.approx(math.sqrt(0.01 / 0.1), rel=1e-5)
    # Sideways at 1 cm: cos = 0, cost = d·e^γ.
    w = torch.tensor([[0.01, 0.0, 0.0]])
    assert distance_field(p, n, w, RELEASE).item() == pytest.approx(
        math.sqrt(0.01 * math.e**2 / 0.1), rel=1e-5
    )
    # Behind at 1 cm: cos = -1, cost = d·e^{2γ}.
    w = torch.tensor([[0.0, 0.0, -0.01]])
    assert distance_field(p, n, w, RELEASE).item() == pytest.approx(
        math.sqrt(0.01 * math.e**4 / 0.1), rel=1e-5
    )


def test_paper_distance_hand_computed():
    p, n = _pad()
    w = torch.tensor([[0.0, 0.0, 0.04]])
    expected = math.exp(2.0 * (1 - 0.04)) * math.sqrt(0.04)
    assert distance_field(p, n, w, PAPER).item() == pytest.approx(expected, rel=1e-5)


def test_sign_convention_pad_small_back_large():
    """A finger: a pad facing +z at z = 0 and its back facing -z at z = -0.02. A basis point
    just in front of the pad (where a touching object is) is near; one just outside the back of
    the finger is far."""
    points = torch.tensor([[[0.0, 0.0, 0.0], [0.0, 0.0, -0.02]]])
    normals = torch.tensor([[[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]]])
    front = torch.tensor([[0.0, 0.0, 0.005]])
    inside = torch.tensor([[0.0, 0.0, -0.01]])
    f_front = distance_field(points, normals, front).item()
    f_inside = distance_field(points, normals, inside).item()
    assert f_front < 0.25
    assert f_inside > 2 * f_front
    # Only the pad considered: a point behind it (in the finger, towards the back) is far.
    pad_only = distance_field(points[:, :1], normals[:, :1], torch.tensor([[0.0, 0.0, -0.005]])).item()
    assert pad_only > 5 * distance_field(points[:, :1], normals[:, :1], front).item()


def test_object_touching_pad_gives_the_same_small_distance():
    """An object surface touching the pad from above has outward normal -z; negated, it encodes
    like the pad: the basis point just in front of the pad (inside the object) is near for both."""
    pad_p, pad_n = _pad()
    obj_p = torch.zeros(1, 1, 3)
    obj_n = negate_normals(torch.tensor([[[0.0, 0.0, -1.0]]]))
    w = torch.tensor([[0.0, 0.0, 0.004]])
    assert distance_field(obj_p, obj_n, w).item() == pytest.approx(distance_field(pad_p, pad_n, w).item())


def test_fast_cost_matches_naive():
    g = torch.Generator().manual_seed(0)
    points = torch.rand(2, 50, 3, generator=g) * 0.1
    normals = torch.nn.functional.normalize(torch.randn(2, 50, 3, generator=g), dim=-1)
    basis = torch.rand(70, 3, generator=g) * 0.1
    for cfg in (RELEASE, PAPER):
        assert torch.allclose(
            pair_cost_matrix(points, normals, basis, cfg),
            pair_cost(points, normals, basis, cfg),
            rtol=1e-3,
            atol=1e-5,
        )


def test_chunking_does_not_change_the_field():
    g = torch.Generator().manual_seed(1)
    # float64: in float32 the matrix products of other shapes round differently by ~1e-5 on some CPUs.
    points = torch.rand(3, 400, 3, generator=g, dtype=torch.float64) * 0.1
    normals = torch.nn.functional.normalize(torch.randn(3, 400, 3, generator=g, dtype=torch.float64), dim=-1)
    basis = torch.rand(100, 3, generator=g, dtype=torch.float64) * 0.1
    small = FieldConfig(chunk_elements=1000)
    assert torch.allclose(
        distance_field(points, normals, basis), distance_field(points, normals, basis, small), atol=1e-10
    )


def test_contact_field_range_and_peak():
    g = torch.Generator().manual_seed(2)
    basis = torch.rand(500, 3, generator=g) * 0.2 - 0.1
    contacts = basis[:5][None] - torch.tensor([0.0, 0.0, 0.001])
    normals = torch.tensor([0.0, 0.0, 1.0]).expand(1, 5, 3)
    for cfg in (RELEASE, PAPER):
        c = contact_field(contacts, normals, basis, cfg)
        assert c.shape == (1, 500)
        assert (c >= 0).all() and (c <= 1).all()
        # Near 1 at the contact points, low far away.
        assert c[0, :5].min() > 0.85
        assert c[0, 5:].median() < c[0, :5].min()
    assert contact_field(contacts, normals, basis, RELEASE).max().item() == pytest.approx(1.0)


def test_contact_from_distance_monotone():
    d = torch.linspace(0.01, 3.0, 50)[None]
    for cfg in (RELEASE, PAPER):
        c = contact_from_distance(d, cfg)[0]
        assert (c[1:] <= c[:-1] + 1e-6).all()


def test_bad_shapes_raise_clear_errors():
    with pytest.raises(ValueError, match=r"shape \(B, P, 3\)"):
        distance_field(torch.zeros(4, 2), torch.zeros(4, 2), torch.zeros(3, 3))
    with pytest.raises(ValueError, match="empty"):
        distance_field(torch.zeros(1, 0, 3), torch.zeros(1, 0, 3), torch.zeros(3, 3))
    with pytest.raises(ValueError, match=r"\(M, 3\)"):
        distance_field(torch.zeros(1, 2, 3), torch.zeros(1, 2, 3), torch.zeros(3))
