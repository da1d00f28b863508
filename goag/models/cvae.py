"""The contact CVAE: distance field F_P (M) -> contact field c^ (M) on the workspace basis.

Paper, "CVAE Architecture and Training": the encoder reads ``[F_P, c~]`` (M x 2) and predicts
the posterior q(z | F_P, c~) over a latent z of size psi; the decoder (FFHNet style, two
fully-connected residual blocks) reads ``[z, F_P]`` and predicts c^ in [0, 1]. At inference the
encoder is bypassed and z ~ N(0, I).

Grasp types (a deviation from the paper, which samples all types alike): with
``CVAEConfig.num_types`` = T > 0 the one-hot of the sample's grasp type (an index into the
taxonomy's types as the model was trained on them) joins both inputs, so that a user can ask for
the contacts of one type. T = 0 is the unconditioned model of checkpoints made before types.

Size at the defaults (M = 8192, psi = 128, hidden = 256): 8.75 M parameters, 17.5 MB when the
checkpoint stores them as float16 (:func:`goag.models.checkpoint.save_checkpoint` does by default).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal, NamedTuple

import torch
from torch import Tensor, nn

if TYPE_CHECKING:
    from jaxtyping import Float


@dataclass(frozen=True)
class CVAEConfig:
    """Architecture and loss constants of the contact CVAE (paper defaults)."""

    num_basis: int = 8192
    """M, the number of workspace basis points; must equal the workspace's."""
    latent_dim: int = 128
    """psi, the size of the latent z."""
    hidden_dim: int = 256
    """Width of the encoder and of the decoder's residual blocks."""
    num_res_blocks: int = 2
    """Fully-connected residual blocks in the decoder (the paper uses two)."""
    encoder_res_blocks: int = 1
    """Fully-connected residual blocks in the encoder, after its first layer."""
    norm: Literal["batch", "layer"] = "batch"
    """Normalisation inside the blocks and on the input fields: "batch" is FFHNet's BatchNorm
    (running statistics of the training fields are used at inference); "layer" normalises each
    sample on its own."""
    dropout: float = 0.0
    """Dropout probability inside the residual blocks."""
    beta: float = 0.01
    """Weight of the KL term in the loss."""
    free_bits: float = 0.0
    """KL "free bits" [nats per latent dimension]: the loss counts each dimension's batch-mean KL
    as at least this, so encoding up to it costs nothing (Kingma et al. 2016). 0 = the paper's
    plain beta * KL, which collapses the posterior on short CPU runs (z is then ignored and all
    samples of z give the same contacts); ``goag train`` uses 0.5."""
    alpha: float = 3.0
    """Attention factor of the reconstruction loss: basis point i is weighted by e^(alpha c_i)."""
    num_types: int = 0
    """T, the grasp types the model is conditioned on (their one-hot joins the encoder's and the
    decoder's input); 0: unconditioned."""


class CVAEOutput(NamedTuple):
    pred: Tensor
    """(B, M) predicted contact field c^ in [0, 1]."""
    mean: Tensor
    """(B, psi) posterior mean."""
    logvar: Tensor
    """(B, psi) posterior log-variance."""


class CVAELoss(NamedTuple):
    total: Tensor
    """Scalar, recon + beta * kl (each latent dimension's KL floored at ``free_bits``)."""
    recon: Tensor
    """Scalar, attention-weighted L2 reconstruction loss, mean over the batch."""
    kl: Tensor
    """Scalar, KL(q || N(0, I)) summed over latent dimensions, mean over the batch."""


def _norm(kind: str, features: int) -> nn.Module:
    return nn.BatchNorm1d(features) if kind == "batch" else nn.LayerNorm(features)


class ResBlock(nn.Module):
    """FFHNet's fully-connected residual block: relu(x + N(W2 drop(relu(N(W1 x)))))."""

    def __init__(self, features: int, norm: str, dropout: float) -> None:
        super().__init__()
        self.fc1 = nn.Linear(features, features)
        self.norm1 = _norm(norm, features)
        self.fc2 = nn.Linear(features, features)
        self.norm2 = _norm(norm, features)
        self.dropout = nn.Dropout(dropout)

    def forward(self, x: Tensor) -> Tensor:
        h = torch.relu(self.norm1(self.fc1(x)))
        h = self.norm2(self.fc2(self.dropout(h)))
        return torch.relu(x + h)


class CVAE(nn.Module):
    """Conditional VAE over contact fields, conditioned on a distance field."""

    def __init__(self, config: CVAEConfig = CVAEConfig()) -> None:
        super().__init__()
        self.config = config
        m, h, z, t = config.num_basis, config.hidden_dim, config.latent_dim, config.num_types
        self.encoder_input_norm = _norm(config.norm, 2 * m)
        self.encoder = nn.Sequential(
            nn.Linear(2 * m + t, h),
            _norm(config.norm, h),
            nn.ReLU(),
            *[ResBlock(h, config.norm, config.dropout) for _ in range(config.encoder_res_blocks)],
        )
        self.to_mean = nn.Linear(h, z)
        self.to_logvar = nn.Linear(h, z)
        self.decoder_field_norm = _norm(config.norm, m)
        self.decoder = nn.Sequential(
            nn.Linear(z + m + t, h),
            _norm(config.norm, h),
            nn.ReLU(),
            *[ResBlock(h, config.norm, config.dropout) for _ in range(config.num_res_blocks)],
            nn.Linear(h, m),
        )

    def _check(self, name: str, x: Tensor, width: int) -> None:
        if x.ndim != 2 or x.shape[1] != width:
            raise ValueError(f"{name} must have shape (B, {width}), got {tuple(x.shape)}")

    @property
    def typed(self) -> bool:
        """Whether the model is conditioned on grasp types (``config.num_types`` > 0)."""
        return self.config.num_types > 0

    def _type_input(self, grasp_type: Tensor | None, like: Tensor) -> list[Tensor]:
        """The one-hot (B, T) of ``grasp_type`` (B,) as an extra input, [] for an unconditioned model."""
        t = self.config.num_types
        if t == 0:
            if grasp_type is not None:
                raise ValueError(
                    "this CVAE was trained without grasp types (num_types = 0); retrain it to ask for one"
                )
            return []
        if grasp_type is None:
            raise ValueError(f"this CVAE is conditioned on {t} grasp types: grasp_type (B,) is required")
        if grasp_type.shape != (like.shape[0],):
            raise ValueError(f"grasp_type must have shape ({like.shape[0]},), got {tuple(grasp_type.shape)}")
        if len(grasp_type) and not (0 <= int(grasp_type.min()) and int(grasp_type.max()) < t):
            raise ValueError(
                f"grasp_type must index one of the {t} types, got values in "
                f"[{int(grasp_type.min())}, {int(grasp_type.max())}]"
            )
        return [nn.functional.one_hot(grasp_type.long().to(like.device), t).to(like.dtype)]

    def encode(
        self,
        field: Float[Tensor, "B M"],
        contact: Float[Tensor, "B M"],
        grasp_type: Tensor | None = None,
    ) -> tuple[Float[Tensor, "B psi"], Float[Tensor, "B psi"]]:
        """Posterior parameters (mean, logvar) of q(z | F_P, c~[, type])."""
        self._check("field", field, self.config.num_basis)
        self._check("contact", contact, self.config.num_basis)
        x = torch.stack([field, contact], dim=-1).flatten(1)  # (B, M, 2) -> (B, 2M)
        x = torch.cat([self.encoder_input_norm(x), *self._type_input(grasp_type, x)], dim=-1)
        h = self.encoder(x)
        return self.to_mean(h), self.to_logvar(h)

    def decode(
        self, field: Float[Tensor, "B M"], z: Float[Tensor, "B psi"], grasp_type: Tensor | None = None
    ) -> Float[Tensor, "B M"]:
        """Predicted contact field c^ in [0, 1] from a distance field, a latent and, for a typed
        model, the grasp type of each row (B,)."""
        self._check("field", field, self.config.num_basis)
        self._check("z", z, self.config.latent_dim)
        x = torch.cat([z, self.decoder_field_norm(field), *self._type_input(grasp_type, z)], dim=-1)
        return torch.sigmoid(self.decoder(x))

    def forward(
        self,
        field: Float[Tensor, "B M"],
        contact: Float[Tensor, "B M"],
        sample_posterior: bool = True,
        grasp_type: Tensor | None = None,
    ) -> CVAEOutput:
        """Reconstruct ``contact`` through the posterior.

        With ``sample_posterior`` z = mean + sigma * eps (reparameterisation, global RNG);
        without, z = mean (deterministic, used for validation metrics).
        """
        mean, logvar = self.encode(field, contact, grasp_type)
        z = mean + torch.exp(0.5 * logvar) * torch.randn_like(mean) if sample_posterior else mean
        return CVAEOutput(self.decode(field, z, grasp_type), mean, logvar)

    def sample(
        self,
        field: Float[Tensor, "B M"],
        num_samples: int,
        generator: torch.Generator | None = None,
        grasp_type: Tensor | None = None,
    ) -> Float[Tensor, "B S M"]:
        """Contact fields from the prior: z ~ N(0, I), S = ``num_samples`` per field (and type).

        ``generator`` may live on any device (z is drawn there and moved). Call ``model.eval()``
        first so that BatchNorm uses its running statistics.
        """
        self._check("field", field, self.config.num_basis)
        b, m = field.shape
        gen_device = generator.device if generator is not None else field.device
        z = torch.randn(b * num_samples, self.config.latent_dim, generator=generator, device=gen_device)
        z = z.to(device=field.device, dtype=field.dtype)
        fields = field.repeat_interleave(num_samples, dim=0)
        types = None if grasp_type is None else grasp_type.repeat_interleave(num_samples, dim=0)
        return self.decode(fields, z, types).view(b, num_samples, m)


def weighted_recon_loss(
    pred: Float[Tensor, "B M"], target: Float[Tensor, "B M"], alpha: float = 3.0
) -> Float[Tensor, " B"]:
    r"""Attention-weighted L2 per sample (paper Eq. 7).

    .. math:: L_i = \sqrt{\sum_j (c_j - \hat c_j)^2 e^{\alpha c_j} / \sum_k e^{\alpha c_k}}

    The normalised weights are a softmax of alpha * c (numerically stable for any alpha).
    """
    weights = torch.softmax(alpha * target, dim=-1)
    return ((pred - target).square() * weights).sum(-1).clamp_min(1e-12).sqrt()


def kl_per_dimension(mean: Float[Tensor, "B psi"], logvar: Float[Tensor, "B psi"]) -> Float[Tensor, "B psi"]:
    r"""KL(N(mean, e^logvar) || N(0, I)) of each latent dimension, per sample.

    .. math:: KL_d = -\tfrac12 (1 + \log\sigma_d^2 - \mu_d^2 - \sigma_d^2)
    """
    return -0.5 * (1.0 + logvar - mean.square() - logvar.exp())


def kl_divergence(mean: Float[Tensor, "B psi"], logvar: Float[Tensor, "B psi"]) -> Float[Tensor, " B"]:
    """KL(N(mean, e^logvar) || N(0, I)) per sample, summed over latent dimensions."""
    return kl_per_dimension(mean, logvar).sum(-1)


def cvae_loss(output: CVAEOutput, contact: Float[Tensor, "B M"], config: CVAEConfig) -> CVAELoss:
    """L = mean_b L_recon + beta * mean_b KL (paper Eq. 6), with optional free bits.

    With ``config.free_bits`` > 0 the KL term is sum_d max(mean_b KL_d, free_bits); the
    reported ``kl`` is always the plain KL.
    """
    recon = weighted_recon_loss(output.pred, contact, config.alpha).mean()
    per_dim = kl_per_dimension(output.mean, output.logvar)  # (B, psi)
    kl = per_dim.sum(-1).mean()
    penalty = per_dim.mean(0).clamp_min(config.free_bits).sum() if config.free_bits > 0 else kl
    return CVAELoss(recon + config.beta * penalty, recon, kl)


def contact_iou(
    pred: Float[Tensor, "*B M"], target: Float[Tensor, "*B M"], tau: float = 0.8
) -> Float[Tensor, " *B"]:
    """IoU of the sets {pred > tau} and {target > tau}; 1 where both are empty."""
    a, b = pred > tau, target > tau
    inter = (a & b).sum(-1).float()
    union = (a | b).sum(-1).float()
    return torch.where(union > 0, inter / union.clamp_min(1.0), torch.ones_like(union))


class Diversity(NamedTuple):
    std: Tensor
    """(B,) mean over basis points of the std of c^ across samples of z."""
    pairwise_iou: Tensor
    """(B,) mean IoU of {c^ > tau} between every pair of samples (1 = collapsed)."""
    best_iou: Tensor
    """(B,) best IoU of any prior sample with the target (NaN when no target is given)."""


def sample_diversity(
    samples: Float[Tensor, "B S M"], tau: float = 0.8, target: Tensor | None = None
) -> Diversity:
    """How different prior samples for the same input are (the model must not collapse)."""
    b, s, _ = samples.shape
    if s < 2:
        raise ValueError(f"diversity needs at least 2 samples per input, got {s}")
    std = samples.std(dim=1).mean(-1)
    masks = (samples > tau).float()
    inter = masks @ masks.transpose(1, 2)  # (B, S, S)
    sizes = masks.sum(-1)
    union = sizes[:, :, None] + sizes[:, None, :] - inter
    iou = torch.where(union > 0, inter / union.clamp_min(1.0), torch.ones_like(union))
    off_diagonal = ~torch.eye(s, dtype=torch.bool, device=samples.device)
    pairwise = iou[:, off_diagonal].mean(-1)
    if target is None:
        best = torch.full((b,), math.nan, device=samples.device)
    else:
        best = contact_iou(samples, target[:, None, :], tau).amax(-1)
    return Diversity(std, pairwise, best)


def num_parameters(model: nn.Module) -> int:
    """Number of trainable parameters."""
    return sum(p.numel() for p in model.parameters() if p.requires_grad)
