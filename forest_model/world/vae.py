# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""The mask autoencoder: a small KL autoencoder on single slot masks (paper section 3.3).

No pretrained VAE is reachable, so we train our own: 1 x R x R binary mask -> latent
c x R/8 x R/8 -> mask logits. Latents handed to the DiT are the posterior means, normalized
per channel by statistics measured on the training masks (like Stable Diffusion's scale).
The pre-stow RGB image does not go through this VAE: it is embedded by a conv patch encoder
trained end to end with the DiT (forest_model.world.tokens.RGBPatchEncoder).
"""

from __future__ import annotations

import os
from typing import Any

import torch
from torch import nn
import torch.nn.functional as F

from forest_model.errors import CheckpointError, ConfigError
from forest_model.world.checkpoint import FORMAT_VAE, FORMAT_WORLD, float_state, load_checkpoint
from forest_model.world.config import VAEConfig, WorldConfig

__all__ = ['MaskVAE', 'dice_loss', 'layout_of', 'load_vae', 'mask_iou', 'vae_from_state',
           'vae_loss']


def layout_of(conv: nn.Conv2d) -> torch.memory_format:
    """The memory layout of a convolution's weights (its inputs should share it)."""
    return (torch.contiguous_format if conv.weight.is_contiguous()
            else torch.channels_last)


class MaskVAE(nn.Module):
    """KL autoencoder for one slot mask at a time."""

    def __init__(self, config: VAEConfig):
        super().__init__()
        c = config.latent_channels
        w1, w2, w3 = config.widths
        self.encoder = nn.Sequential(
            nn.Conv2d(1, w1, 4, 2, 1), nn.SiLU(),    # R/2
            nn.Conv2d(w1, w2, 4, 2, 1), nn.SiLU(),   # R/4
            nn.Conv2d(w2, w3, 4, 2, 1), nn.SiLU(),   # R/8
            nn.Conv2d(w3, w3, 3, 1, 1), nn.SiLU(),
            nn.Conv2d(w3, 2 * c, 3, 1, 1),
        )
        self.decoder = nn.Sequential(
            nn.Conv2d(c, w3, 3, 1, 1), nn.SiLU(),
            nn.Conv2d(w3, w3, 3, 1, 1), nn.SiLU(),
            nn.ConvTranspose2d(w3, w2, 4, 2, 1), nn.SiLU(),  # R/4
            nn.ConvTranspose2d(w2, w1, 4, 2, 1), nn.SiLU(),  # R/2
            nn.ConvTranspose2d(w1, 8, 4, 2, 1), nn.SiLU(),   # R
            nn.Conv2d(8, 1, 3, 1, 1),
        )
        # Start with a narrow posterior (std ~0.05) so the decoder is not drowned in noise.
        with torch.no_grad():
            self.encoder[-1].bias[c:].fill_(-6.0)
        # Per-channel statistics of the posterior means (set after training).
        self.register_buffer('latent_mean', torch.zeros(c))
        self.register_buffer('latent_std', torch.ones(c))
        # Channels-last weights, and inputs in the weights' layout: oneDNN's convolutions run
        # 1.3-1.9x faster on CPU (bench/bench_world.py); loading a state dict keeps it.
        self.to(memory_format=torch.channels_last)

    def posterior(self, masks: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(N, R, R) bool/float masks -> mean, logvar, each (N, c, R/8, R/8)."""
        x = masks.float().unsqueeze(1) * 2 - 1        # (N, 1, R, R) in {-1, 1}
        # the layout read from the second convolution: the first has one input channel, and
        # its weights are contiguous in either layout
        out = self.encoder(x.contiguous(memory_format=layout_of(self.encoder[2]))).contiguous()
        mean, logvar = out.chunk(2, dim=1)
        return mean, logvar.clamp(-30.0, 20.0)

    def decode_raw(self, z: torch.Tensor) -> torch.Tensor:
        """Unnormalized latents (N, c, h, w) -> mask logits (N, R, R)."""
        z = z.contiguous(memory_format=layout_of(self.decoder[0]))
        return self.decoder(z).squeeze(1).contiguous()

    def forward(self, masks: torch.Tensor, generator: torch.Generator | None = None
                ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Reconstruct: returns logits (N, R, R), mean and logvar."""
        mean, logvar = self.posterior(masks)
        eps = torch.randn(mean.shape, generator=generator, device=mean.device)
        z = mean + torch.exp(0.5 * logvar) * eps
        return self.decode_raw(z), mean, logvar

    def _stats(self) -> tuple[torch.Tensor, torch.Tensor]:
        return self.latent_mean.view(1, -1, 1, 1), self.latent_std.view(1, -1, 1, 1)

    @torch.no_grad()
    def encode(self, masks: torch.Tensor) -> torch.Tensor:
        """(N, R, R) masks -> normalized latents (N, c, R/8, R/8) for the DiT."""
        mean, _ = self.posterior(masks)
        mu, sd = self._stats()
        return (mean - mu) / sd

    def decode(self, latents: torch.Tensor) -> torch.Tensor:
        """Normalized latents (N, c, h, w) -> mask logits (N, R, R)."""
        mu, sd = self._stats()
        return self.decode_raw(latents * sd + mu)

    @torch.no_grad()
    def fit_latent_stats(self, masks: torch.Tensor, batch: int = 512) -> None:
        """Measure per-channel mean and std of the posterior means over (N, R, R) masks."""
        means = torch.cat([self.posterior(masks[i:i + batch])[0]
                           for i in range(0, len(masks), batch)])       # (N, c, h, w)
        self.latent_mean.copy_(means.mean(dim=(0, 2, 3)))
        self.latent_std.copy_(means.std(dim=(0, 2, 3)).clamp_min(1e-4))


def dice_loss(logits: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Mean per-mask soft Dice loss; (N, R, R) logits and targets. Empty masks count 0."""
    p = torch.sigmoid(logits).flatten(1)
    t = target.float().flatten(1)
    inter = (p * t).sum(1)
    denom = p.sum(1) + t.sum(1)
    return (1 - (2 * inter + 1) / (denom + 1)).mean()


def vae_loss(logits: torch.Tensor, target: torch.Tensor, mean: torch.Tensor,
             logvar: torch.Tensor, kl_weight: float) -> tuple[torch.Tensor, dict]:
    """BCE + Dice + kl_weight * KL (per latent element); Dice keeps small items weighty."""
    bce = F.binary_cross_entropy_with_logits(logits, target.float())
    dice = dice_loss(logits, target)
    kl = 0.5 * (mean.pow(2) + logvar.exp() - 1 - logvar).mean()
    loss = bce + dice + kl_weight * kl
    return loss, {'bce': float(bce.detach()), 'dice': float(dice.detach()),
                  'kl': float(kl.detach())}


def mask_iou(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Per-mask IoU of (N, R, R) boolean masks, 1 where both are empty -> (N,)."""
    pred = pred.flatten(1).bool()
    target = target.flatten(1).bool()
    inter = (pred & target).sum(1).float()
    union = (pred | target).sum(1).float()
    return torch.where(union > 0, inter / union.clamp_min(1), torch.ones_like(union))


def vae_from_state(state: dict[str, Any], expected: VAEConfig | None = None,
                   source: str = 'mask VAE') -> MaskVAE:
    """The mask VAE of a plain state {'config': a WorldConfig dict, 'state': weights} (what a
    DLO checkpoint stores, or a VAE or world checkpoint's 'config' and 'vae'), in eval mode;
    ConfigError naming source when expected is given and the VAE is another."""
    got = WorldConfig.from_dict(state['config']).vae
    if expected is not None and got != expected:
        raise ConfigError(f'{source} holds a mask VAE for {got}, the model needs {expected}')
    vae = MaskVAE(got)
    vae.load_state_dict(float_state(state['state']))
    return vae.eval()


def load_vae(path: str | os.PathLike, expected: VAEConfig | None = None,
             source: str = '--vae') -> tuple[MaskVAE, dict[str, Any]]:
    """The mask VAE of a `forest train --stage vae` checkpoint or of a world checkpoint (the
    VAE it was trained on), loaded with weights_only=True and checked against expected.

    :returns: the VAE in eval mode and its plain state {'config', 'state'} (vae_from_state).
    """
    try:
        data = load_checkpoint(path, (FORMAT_VAE, FORMAT_WORLD), required=('vae',))
    except CheckpointError as exc:
        raise CheckpointError(f'{source}: {exc}') from exc
    if not isinstance(data['vae'], dict) or not isinstance(data['config'], dict):
        raise CheckpointError(f'{source}: {path} holds no mask VAE weights and config')
    state = {'config': dict(data['config']), 'state': dict(data['vae'])}
    return vae_from_state(state, expected, f'{source}: {path}'), state
