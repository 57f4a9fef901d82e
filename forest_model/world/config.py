# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""The model config: what rebuilds the mask VAE and the DiT from a checkpoint, with presets.

Training settings live in the recipe (train/recipes.py) and inference settings in the
sampling config (world/sampling.py); a checkpoint stores all three.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields, replace
from typing import Any

from forest_model.errors import ConfigError
from forest_model.settings import check, setting

__all__ = ['PRESETS', 'VARIANTS', 'VAEConfig', 'WorldConfig', 'preset']

#: FOREST-DI trains on direct inserts, FOREST-SI on sweep inserts, FOREST-J on both.
VARIANTS = {'DI': (0,), 'SI': (1,), 'J': (0, 1)}

#: fields of version-1 checkpoints' configs that are no longer architecture. Sampling ones
#: move to the sampling config (world/checkpoint.py); training-only ones are dropped, as
#: they do not change how a trained network predicts (docs/experiments/ has their record).
SAMPLING_FIELDS = ('sample_strength', 'sweep_strength', 'prior_decode', 'snap_iou')
TRAINING_FIELDS = ('kl_weight', 'loss_weighting', 'min_snr_gamma', 'train_t_max',
                   'train_t_power', 'mask_loss', 'mask_loss_t_min')


@dataclass(frozen=True)
class VAEConfig:
    """The mask VAE: R x R masks to c x R/8 x R/8 latents."""

    resolution: int = 64
    latent_channels: int = 4
    #: conv widths at R/2, R/4, R/8.
    widths: tuple[int, int, int] = (16, 32, 64)


@dataclass(frozen=True)
class WorldConfig:
    """Sizes and conditioning of the mask VAE (stage 2) and the DiT world model (stage 3).

    Token counts per stow: S * (latent/patch)^2 noisy tokens; condition tokens are
    (S - 1) pre-stow slots * the same, (R/rgb_patch)^2 RGB tokens, the new-item tokens and
    one property token.
    """

    name: str = 'cpu'
    #: model resolution R (masks are R x R).
    resolution: int = 64
    #: VAE latent channels c; the latent is c x R/8 x R/8.
    latent_channels: int = 4
    #: VAE conv widths at R/2, R/4, R/8.
    vae_widths: tuple[int, int, int] = (16, 32, 64)
    patch: int = setting(4, 'patch size p on the latent grid (must divide R / 8)', low=1,
                         metavar='P')
    #: side of one RGB patch in pixels (the conv patch encoder's total stride).
    rgb_patch: int = 16
    width: int = setting(128, 'DiT token width (a multiple of heads and of 4)', low=4,
                         metavar='N')
    depth: int = setting(4, 'DiT blocks', low=1, metavar='N')
    heads: int = 4
    mlp_ratio: float = 4.0
    #: most slots (new item + pre-existing items) a stow may have.
    max_slots: int = 16
    #: diffusion steps T of the (linear, DDPM/DiT) training schedule.
    diffusion_steps: int = 1000
    #: sampling clips the x_0 estimate to +-clip_sample (normalized latents have std 1).
    clip_sample: float = 5.0
    prediction: str = setting('epsilon', 'what the denoiser predicts (world/diffusion.py; the '
                              'paper: epsilon)', choices=('epsilon', 'v'))
    variant: str = setting('J', 'the stow modes the model is for (VARIANTS): FOREST-J trains '
                           'on both, DI on direct, SI on sweep inserts', choices=tuple(VARIANTS))
    use_rgb: bool = setting(True, 'pre-stow RGB tokens among the condition tokens')
    use_props: bool = setting(True, "the item's property token among the condition tokens")
    slot_prior: bool = setting(True, "each noisy post-slot token gets its slot's prior latent "
                               '(world/prior.py, tokens.py); beyond the paper')
    #: Old checkpoints load with False.
    residual_prior: bool = setting(
        True, 'diffuse the residual post latent - slot prior latent instead of the post latent '
        '(the paper) and add the prior back after sampling; beyond the paper')
    #: Old checkpoints load with False.
    intent_map: bool = setting(
        True, 'the placement and sweep boxes rasterized on the latent grid, embedded and added '
        'to the noisy and bin-state tokens; beyond the paper (its intents enter through AdaLN '
        'only)')
    #: Stored in the world checkpoint under 'placement'. Old checkpoints load with False.
    learned_prior: bool = setting(
        False, "the new item's slot prior is the learned placement U-Net's mask "
        '(world/placement.py) instead of copy-paste + gravity; beyond the paper. Needs '
        'slot_prior or residual_prior')

    def __post_init__(self):
        if self.resolution % 8:
            raise ConfigError(f'resolution: must be a multiple of 8, got {self.resolution}')
        if (self.resolution // 8) % self.patch:
            raise ConfigError(f'patch: {self.patch} does not divide the latent side '
                              f'{self.resolution // 8}')
        if self.resolution % self.rgb_patch or self.rgb_patch not in (4, 8, 16, 32):
            raise ConfigError(f'rgb_patch: must be 4, 8, 16 or 32 and divide R, got '
                              f'{self.rgb_patch}')
        if self.width % self.heads or self.width % 4:
            raise ConfigError(f'width: {self.width} must divide by heads={self.heads} and 4')
        if self.variant not in VARIANTS:
            raise ConfigError(f'variant: expected one of {sorted(VARIANTS)}, got '
                              f'{self.variant!r}')
        if self.prediction not in ('epsilon', 'v'):
            raise ConfigError(f'prediction: expected epsilon or v, got {self.prediction!r}')
        if not 2 <= self.max_slots <= 64:
            raise ConfigError(f'max_slots: expected 2..64, got {self.max_slots}')
        if self.learned_prior and not (self.slot_prior or self.residual_prior):
            raise ConfigError('learned_prior: a model without slot prior and residual prior '
                              'has no prior to learn')
        check(self)

    @property
    def vae(self) -> VAEConfig:
        return VAEConfig(self.resolution, self.latent_channels, tuple(self.vae_widths))

    @property
    def latent_size(self) -> int:
        """Side of the latent grid, R / 8."""
        return self.resolution // 8

    @property
    def tokens_per_slot(self) -> int:
        return (self.latent_size // self.patch) ** 2

    @property
    def patch_dim(self) -> int:
        """Length of one patchified latent token, c * p * p."""
        return self.latent_channels * self.patch * self.patch

    @property
    def modes(self) -> tuple[int, ...]:
        """Stow modes this variant trains on."""
        return VARIANTS[self.variant]

    @property
    def model_name(self) -> str:
        ablations = ''.join(s for s, on in (('-noRGB', self.use_rgb), ('-noProp', self.use_props))
                            if not on)
        return f'FOREST-{self.variant}{ablations} ({self.name})'

    def to_dict(self) -> dict[str, Any]:
        """Plain dict of builtins (for weights_only checkpoints)."""
        out = asdict(self)
        out['vae_widths'] = list(self.vae_widths)
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> WorldConfig:
        """The config of a checkpoint. Version-1 configs also held sampling and training
        fields: those are ignored here (world/checkpoint.py moves the sampling ones), and
        options since removed fail unless they were off."""
        data = dict(data)
        for name in SAMPLING_FIELDS + TRAINING_FIELDS:
            data.pop(name, None)
        removed = {'schedule': 'linear', 'geometry_map': False}
        for name, off in removed.items():
            value = data.pop(name, off)
            if value != off:
                raise ConfigError(f'config: the model uses {name}={value!r}, which this '
                                  f'version no longer supports (docs/experiments/)')
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ConfigError(f'config: unknown fields {unknown}')
        data.setdefault('residual_prior', False)      # checkpoints from before the fields
        data.setdefault('intent_map', False)
        if 'vae_widths' in data:
            data['vae_widths'] = tuple(int(w) for w in data['vae_widths'])
        return cls(**data)

    def with_(self, **changes: Any) -> WorldConfig:
        return replace(self, **changes)


PRESETS: dict[str, WorldConfig] = {
    # Trains on a 2-core CPU in about an hour (make_checkpoint.sh: the placement prior, then
    # 8000 world steps on 2 DDP processes); answers 50 steps in well under a second.
    'cpu': WorldConfig(prediction='v', learned_prior=True),
    # The paper's size: ~50M parameters at R = 128 (GPU).
    'paper': WorldConfig(name='paper', resolution=128, vae_widths=(32, 64, 128), patch=2,
                         rgb_patch=16, width=512, depth=8, heads=8, max_slots=16),
}


def preset(name: str, **changes: Any) -> WorldConfig:
    """Return the named preset with changes applied."""
    if name not in PRESETS:
        raise ConfigError(f'preset: expected one of {sorted(PRESETS)}, got {name!r}')
    return replace(PRESETS[name], **changes)
