"""The contact CVAE and the links mapper: shapes, losses, helpers, and that both can learn."""

from __future__ import annotations

import dataclasses
import math

import pytest
import torch

from goag.models import (
    CVAE,
    CVAEConfig,
    CVAEOutput,
    LinksMapper,
    LinksMapperConfig,
    ball_query,
    contact_iou,
    cvae_loss,
    farthest_point_sampling,
    kl_divergence,
    links_mapper_loss,
    num_parameters,
    sample_diversity,
    select_contact_points,
    weighted_recon_loss,
)


@pytest.fixture(autouse=True)
def one_thread():
    """Tiny tensors: several threads only contend on a shared two-core machine."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


TINY_CVAE = CVAEConfig(num_basis=64, latent_dim=8, hidden_dim=64)
TINY_MAPPER = LinksMapperConfig(
    num_links=4,
    sa1_points=16,
    sa1_radius=0.05,
    sa1_samples=8,
    sa1_mlp=(16, 32),
    sa2_points=4,
    sa2_radius=0.1,
    sa2_samples=8,
    sa2_mlp=(32, 32),
    fp2_mlp=(32,),
    fp1_mlp=(32, 32),
    dropout=0.0,
)


def synthetic_fields(n: int, m: int = 64, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Basis (M,3) and per sample a distance field to a random blob and a contact field near it."""
    g = torch.Generator().manual_seed(seed)
    basis = torch.rand(m, 3, generator=g) * 0.2 - 0.1
    centre = torch.rand(n, 1, 3, generator=g) * 0.2 - 0.1
    d = (basis[None] - centre).norm(dim=-1)  # (n, M)
    field = d / 0.1
    contact = torch.exp(-((d / 0.05) ** 2))
    return basis, field, contact


# ---------------------------------------------------------------- CVAE


def test_cvae_shapes_and_range():
    model = CVAE(TINY_CVAE)
    field, contact = torch.rand(5, 64), torch.rand(5, 64)
    out = model(field, contact)
    assert isinstance(out, CVAEOutput)
    assert out.pred.shape == (5, 64) and out.mean.shape == (5, 8) and out.logvar.shape == (5, 8)
    assert float(out.pred.detach().min()) >= 0.0 and float(out.pred.detach().max()) <= 1.0
    assert model.decode(field, torch.zeros(5, 8)).shape == (5, 64)
    model.eval()
    samples = model.sample(field, 3, torch.Generator().manual_seed(0))
    assert samples.shape == (5, 3, 64)
    again = model.sample(field, 3, torch.Generator().manual_seed(0))
    assert torch.equal(samples, again)


def test_cvae_rejects_wrong_shapes():
    model = CVAE(TINY_CVAE)
    with pytest.raises(ValueError, match=r"\(B, 64\)"):
        model(torch.rand(2, 63), torch.rand(2, 63))
    with pytest.raises(ValueError, match="z must have shape"):
        model.decode(torch.rand(2, 64), torch.rand(2, 9))


def test_cvae_eval_posterior_mean_is_deterministic_and_layer_norm_takes_one_sample():
    model = CVAE(TINY_CVAE).eval()
    field, contact = torch.rand(2, 64), torch.rand(2, 64)
    a = model(field, contact, sample_posterior=False).pred
    b = model(field, contact, sample_posterior=False).pred
    assert torch.equal(a, b)
    layer = CVAE(CVAEConfig(num_basis=64, latent_dim=8, hidden_dim=32, norm="layer"))
    assert layer(torch.rand(1, 64), torch.rand(1, 64)).pred.shape == (1, 64)


def test_default_cvae_size_fits_a_float16_checkpoint():
    n = num_parameters(CVAE())
    assert 8.5e6 < n < 9.0e6
    assert 2 * n < 25e6  # bytes as float16


def test_recon_loss_by_hand():
    # c = [1, 0], c^ = [0.5, 0], alpha = ln 2: weights e^(alpha c) = [2, 1] -> [2/3, 1/3].
    target = torch.tensor([[1.0, 0.0]])
    pred = torch.tensor([[0.5, 0.0]])
    loss = weighted_recon_loss(pred, target, alpha=math.log(2.0))
    assert loss.item() == pytest.approx(math.sqrt(0.25 * 2.0 / 3.0), rel=1e-6)


def test_recon_loss_of_perfect_prediction_is_zero_and_per_sample():
    target = torch.rand(3, 10)
    assert weighted_recon_loss(target, target).shape == (3,)
    assert torch.allclose(weighted_recon_loss(target, target), torch.zeros(3), atol=1e-5)


def test_recon_loss_weights_contacts_more():
    target = torch.tensor([[1.0, 0.0, 0.0, 0.0]])
    miss_contact = torch.tensor([[0.8, 0.0, 0.0, 0.0]])
    miss_free = torch.tensor([[1.0, 0.2, 0.0, 0.0]])
    assert weighted_recon_loss(miss_contact, target) > weighted_recon_loss(miss_free, target)


def test_kl():
    assert torch.allclose(kl_divergence(torch.zeros(4, 8), torch.zeros(4, 8)), torch.zeros(4))
    # mean 1 in each of 2 dims, unit variance: 0.5 * (1 + 1).
    assert kl_divergence(torch.ones(1, 2), torch.zeros(1, 2)).item() == pytest.approx(1.0)
    assert (kl_divergence(torch.randn(5, 3), torch.randn(5, 3)) >= 0).all()


def test_cvae_loss_combines_terms():
    target = torch.rand(4, 64)
    out = CVAEOutput(target.clone(), torch.ones(4, 8), torch.zeros(4, 8))
    losses = cvae_loss(out, target, TINY_CVAE)
    assert losses.recon.item() == pytest.approx(0.0, abs=1e-5)
    assert losses.kl.item() == pytest.approx(4.0)
    assert losses.total.item() == pytest.approx(losses.recon.item() + 0.01 * 4.0, abs=1e-6)


def test_free_bits_floor_each_latent_dimension():
    target = torch.rand(4, 64)
    mean = torch.zeros(4, 8)
    mean[:, 0] = 2.0  # KL 2 nats in dimension 0, 0 in the other 7
    out = CVAEOutput(target.clone(), mean, torch.zeros(4, 8))
    plain = cvae_loss(out, target, TINY_CVAE)
    floored = cvae_loss(out, target, dataclasses.replace(TINY_CVAE, free_bits=0.5))
    assert plain.kl.item() == pytest.approx(2.0) and floored.kl.item() == pytest.approx(2.0)
    assert floored.total.item() == pytest.approx(floored.recon.item() + 0.01 * (2.0 + 7 * 0.5), abs=1e-6)
    # Below the floor the KL gives no gradient: nothing pushes the posterior back to the prior.
    mean = torch.full((4, 8), 0.1, requires_grad=True)
    cvae_loss(
        CVAEOutput(target, mean, torch.zeros(4, 8)), target, dataclasses.replace(TINY_CVAE, free_bits=0.5)
    ).total.backward()
    assert mean.grad is not None and mean.grad.abs().max().item() == 0.0


def test_contact_iou_and_diversity():
    a = torch.tensor([[0.9, 0.9, 0.1, 0.1]])
    b = torch.tensor([[0.9, 0.1, 0.9, 0.1]])
    assert contact_iou(a, b).item() == pytest.approx(1 / 3)
    assert contact_iou(torch.zeros(1, 4), torch.zeros(1, 4)).item() == 1.0
    same = a[:, None].expand(1, 4, 4)
    div = sample_diversity(same, target=a)
    assert div.std.item() == pytest.approx(0.0)
    assert div.pairwise_iou.item() == pytest.approx(1.0)
    assert div.best_iou.item() == pytest.approx(1.0)
    mixed = torch.stack([a[0], b[0]])[None]  # (1, 2, 4)
    div = sample_diversity(mixed)
    assert div.pairwise_iou.item() == pytest.approx(1 / 3)
    assert div.std.item() > 0
    assert math.isnan(div.best_iou.item())


def test_cvae_overfits_a_tiny_set():
    torch.manual_seed(0)
    _, field, contact = synthetic_fields(8)
    model = CVAE(TINY_CVAE)
    optimizer = torch.optim.Adam(model.parameters(), lr=3e-3)
    losses = []
    for _ in range(60):
        loss = cvae_loss(model(field, contact), contact, TINY_CVAE)
        optimizer.zero_grad()
        loss.total.backward()
        optimizer.step()
        losses.append(loss.total.item())
    assert losses[-1] < 0.3 * losses[0]


# ---------------------------------------------------------------- links mapper


def test_select_contact_points_subsamples_when_many():
    basis = torch.rand(100, 3)
    contact = torch.zeros(2, 100)
    contact[:, :40] = 0.9
    labels = torch.arange(100).repeat(2, 1)
    sel = select_contact_points(
        basis, contact, labels, num_points=16, generator=torch.Generator().manual_seed(0)
    )
    assert sel.points.shape == (2, 16, 3) and sel.labels.shape == (2, 16) and sel.valid.shape == (2, 16)
    assert sel.valid.all()
    assert (sel.index < 40).all()
    assert all(len(set(row.tolist())) == 16 for row in sel.index)
    assert torch.equal(sel.labels, sel.index)
    assert torch.equal(sel.points, basis[sel.index])
    assert torch.allclose(sel.values, torch.full((2, 16), 0.9))
    other = select_contact_points(
        basis, contact, labels, num_points=16, generator=torch.Generator().manual_seed(1)
    )
    assert not torch.equal(sel.index, other.index)


def test_select_contact_points_pads_and_masks_when_few_or_none():
    basis = torch.rand(50, 3)
    contact = torch.zeros(2, 50)
    contact[0, [3, 7, 11]] = torch.tensor([0.8, 0.95, 1.0])
    contact[1, 0] = 0.75  # not above the threshold: row 1 has no contact
    labels = torch.full((2, 50), 2)
    sel = select_contact_points(basis, contact, labels, threshold=0.75, num_points=8)
    assert sel.valid[0].tolist() == [True] * 3 + [False] * 5
    assert set(sel.index[0].tolist()) == {3, 7, 11}  # the padding repeats kept points
    assert set(sel.index[0, :3].tolist()) == {3, 7, 11}
    assert sel.labels[0].tolist() == [2] * 3 + [-1] * 5
    assert not sel.valid[1].any() and (sel.labels[1] == -1).all()
    unlabelled = select_contact_points(basis, contact, None, num_points=8)
    assert (unlabelled.labels == -1).all()
    more_than_basis = select_contact_points(basis, contact, labels, num_points=64)
    assert more_than_basis.points.shape == (2, 64, 3) and int(more_than_basis.valid[0].sum()) == 3


def test_farthest_point_sampling_covers_clusters():
    centres = torch.tensor([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    points = (centres[:, None] + 0.01 * torch.randn(4, 10, 3)).reshape(1, 40, 3)
    index = farthest_point_sampling(points, 4)
    assert sorted((index[0] // 10).tolist()) == [0, 1, 2, 3]


def test_farthest_point_sampling_spreads_points_from_a_given_start():
    g = torch.Generator().manual_seed(0)
    clustered = torch.cat([torch.randn(500, 3, generator=g) * 0.001, torch.tensor([[1.0, 0.0, 0.0]])])
    index = farthest_point_sampling(clustered[None], 2, torch.tensor([7]))
    assert index[0].tolist() == [7, 500]  # the isolated point is the farthest from any other


def test_farthest_point_sampling_naive_reference():
    g = torch.Generator().manual_seed(1)
    points = torch.rand(3, 200, 3, generator=g)
    index = farthest_point_sampling(points, 20, torch.tensor([5, 0, 199]))
    assert index[:, 0].tolist() == [5, 0, 199]
    # Naive reference: each next point maximises its distance to the chosen set.
    for row, idx in zip(points, index.tolist(), strict=True):
        for k in range(1, 20):
            d = torch.cdist(row, row[idx[:k]]).min(dim=1).values
            assert d[idx[k]] == pytest.approx(d.max().item())


def test_farthest_point_sampling_of_repeated_points_returns_to_the_first():
    # A padded row (its points repeated) and a row of one point repeated: ties go to the first.
    points = 0.05 * torch.randn(2, 128, 3, generator=torch.Generator().manual_seed(2))
    points[0, 70:] = points[0, :58]
    points[1] = points[1, :1]
    index = farthest_point_sampling(points, 80)
    assert index[1].eq(0).all()
    assert len(set(index[0].tolist())) == 70 and index[0, 70:].eq(0).all()


def test_ball_query_keeps_the_ball_and_falls_back_to_nearest():
    points = torch.tensor([[[0.0, 0, 0], [0.01, 0, 0], [0.5, 0, 0], [1.0, 0, 0]]])
    centroids = torch.tensor([[[0.0, 0, 0], [0.8, 0, 0]]])
    index = ball_query(points, centroids, radius=0.05, num_samples=3)
    assert index.shape == (1, 2, 3)
    assert set(index[0, 0].tolist()) == {0, 1}
    assert index[0, 1].tolist() == [3, 3, 3]  # empty ball: the nearest point
    assert ball_query(points, centroids, 0.05, 6).shape == (1, 2, 6)  # more samples than points


def test_links_mapper_shapes_and_features():
    model = LinksMapper(TINY_MAPPER)
    assert model(torch.rand(3, 32, 3) * 0.1).shape == (3, 32, 4)
    with_contact = LinksMapper(LinksMapperConfig(**{**TINY_MAPPER.__dict__, "point_features": 1}))
    assert with_contact(torch.rand(2, 32, 3), torch.rand(2, 32, 1)).shape == (2, 32, 4)
    with pytest.raises(ValueError, match="features must have shape"):
        with_contact(torch.rand(2, 32, 3))
    with pytest.raises(ValueError, match="num_links"):
        LinksMapper(LinksMapperConfig())


def test_default_links_mapper_is_small():
    assert 1e5 < num_parameters(LinksMapper(LinksMapperConfig(num_links=16))) < 1e6


def test_links_mapper_loss_ignores_invalid_and_unlabelled():
    logits = torch.tensor([[[5.0, 0.0], [0.0, 5.0], [5.0, 0.0]]])
    labels = torch.tensor([[0, 0, -1]])
    valid = torch.tensor([[True, False, True]])
    loss = links_mapper_loss(logits, labels, valid)
    assert loss.accuracy.item() == 1.0
    assert loss.total.item() == pytest.approx(
        torch.nn.functional.cross_entropy(logits[0, :1], labels[0, :1]).item()
    )
    empty = links_mapper_loss(logits, torch.full((1, 3), -1))
    assert empty.total.item() == 0.0 and math.isnan(empty.accuracy.item())


def test_links_mapper_overfits_a_tiny_labelled_set():
    torch.manual_seed(0)
    points = torch.rand(8, 32, 3) * 0.2 - 0.1
    labels = (points[..., 0] > 0).long() * 2 + (points[..., 1] > 0).long()  # quadrant = link
    model = LinksMapper(TINY_MAPPER)
    optimizer = torch.optim.Adam(model.parameters(), lr=1e-2)
    for _ in range(60):
        loss = links_mapper_loss(model(points), labels)
        optimizer.zero_grad()
        loss.total.backward()
        optimizer.step()
    model.eval()
    with torch.no_grad():
        accuracy = links_mapper_loss(model(points), labels).accuracy.item()
    assert accuracy > 0.9


@pytest.mark.parametrize("point_features", [0, 1])
def test_links_mapper_in_evaluation_labels_each_row_on_its_own(point_features):
    """In evaluation the batch norms use their running statistics and dropout is off: a batch gives
    each row the logits it gets alone, and the same logits twice."""
    torch.manual_seed(0)
    model = LinksMapper(LinksMapperConfig(num_links=5, point_features=point_features))
    for layer in model.modules():  # trained-looking statistics and affine parameters
        if isinstance(layer, torch.nn.BatchNorm1d):
            layer.running_mean.uniform_(-1, 1)
            layer.running_var.uniform_(0.5, 2)
            torch.nn.init.uniform_(layer.weight, 0.5, 1.5)
            torch.nn.init.uniform_(layer.bias, -0.5, 0.5)
    points = torch.randn(3, 128, 3) * 0.04
    points[:, 100:] = points[:, :28]  # padding repeats points, as the selection does
    features = torch.rand(3, 128, 1) if point_features else None
    model.eval()
    with torch.no_grad():
        batched = model(points, features)
        for b in range(3):
            alone = model(points[b : b + 1], None if features is None else features[b : b + 1])
            torch.testing.assert_close(batched[b : b + 1], alone, rtol=1e-5, atol=1e-5)
        assert torch.equal(model(points, features), batched)
        model.train()
        assert not torch.allclose(model(points, features), batched, atol=1e-3)  # batch statistics
