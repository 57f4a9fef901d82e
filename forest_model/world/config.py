# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""One frozen configuration for the mask VAE and the world model, with named presets."""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields, replace
from typing import Any

from forest_model.errors import ConfigError

__all__ = ['LOSS_WEIGHTINGS', 'PRESETS', 'VARIANTS', 'WorldConfig', 'preset']

#: FOREST-DI trains on direct inserts, FOREST-SI on sweep inserts, FOREST-J on both.
VARIANTS = {'DI': (0,), 'SI': (1,), 'J': (0, 1)}
LOSS_WEIGHTINGS = ('uniform', 'min_snr', 'x0')


@dataclass(frozen=True)
class WorldConfig:
    """Sizes of the mask VAE (stage 2) and the DiT world model (stage 3).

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
    #: weight of the KL term of the VAE loss (BCE + Dice + kl_weight * KL).
    kl_weight: float = 1e-5
    #: patch size p on the latent grid.
    patch: int = 4
    #: side of one RGB patch in pixels (the conv patch encoder's total stride).
    rgb_patch: int = 16
    width: int = 128
    depth: int = 4
    heads: int = 4
    mlp_ratio: float = 4.0
    #: most slots (new item + pre-existing items) a stow may have.
    max_slots: int = 16
    #: diffusion steps T of the training schedule.
    diffusion_steps: int = 1000
    #: 'linear' (DDPM/DiT, default) or 'cosine' beta schedule. The cosine schedule's tail
    #: (alpha-bar_999 = 2e-9) makes the first DDIM step amplify epsilon errors ~1000x, which
    #: wrecked our 25/50-step samples; linear's first 50-step jump amplifies them 1.5x.
    schedule: str = 'linear'
    #: sampling clips the x_0 estimate to +-clip_sample (normalized latents have std 1 and
    #: |z| < 4.5 on the sim masks).
    clip_sample: float = 5.0
    #: what the denoiser outputs: 'epsilon' (the paper) or 'v' (world/diffusion.py). A
    #: deviation from the paper for the cpu preset. Measured on the epsilon cpu model at
    #: 4000 steps: at t = 800 its epsilon-MSE was 0.0019 against 0.0013 for "the residual is
    #: zero", i.e. its x_0 estimate at high noise was worse than the prior it starts from,
    #: while train and held-out losses were equal (underfitting, not overfitting).
    prediction: str = 'epsilon'
    #: how the denoising MSE weighs the timesteps (world/diffusion.py): 'uniform' (plain MSE
    #: of the prediction, the paper), 'min_snr' (min-SNR-gamma, Hang et al. 2023) or 'x0'
    #: (every timestep weighted equally in x_0 terms; v-prediction only). The high-noise steps
    #: are where the stow's outcome is decided: min-SNR-5 gives them an x_0 weight of
    #: SNR < 0.03 for t > 600, and the cpu model trained with it fitted direct inserts worse
    #: than copy-paste+gravity even on its training stows (N-IoU 0.380 vs 0.406). Held-out
    #: N-IoU after 1000 / 4000 steps (same data and seed): min_snr 0.292 / 0.326, uniform
    #: 0.343 / 0.378, x0 0.358 / 0.381. On validation seed 6000 x0 was better on sweeps
    #: (0.322 vs 0.306) and worse on direct inserts (0.383 vs 0.396, O-IoU 0.909 vs 0.944):
    #: the cpu preset uses uniform v-MSE.
    loss_weighting: str = 'uniform'
    #: gamma of 'min_snr'.
    min_snr_gamma: float = 0.0
    #: J, DI or SI (see VARIANTS).
    variant: str = 'J'
    use_rgb: bool = True
    use_props: bool = True
    #: give each noisy post-slot token its slot's prior latent (world/prior.py, tokens.py).
    slot_prior: bool = True
    #: diffuse the residual x_0 = post latent - slot prior latent (per slot, in the same
    #: normalized latent space) instead of the post latent, and add the prior back after
    #: sampling. A deviation from the paper, which diffuses the post latent itself: the model
    #: starts from "nothing moves / copy-paste+gravity" and learns only the stow's effect
    #: (our post-latent model scored below its own prior: held-out N-IoU 0.24 vs 0.33).
    #: Checkpoints written before this field load with False (from_dict).
    residual_prior: bool = True
    #: spatial intent conditioning: the placement and sweep boxes rasterized on the latent
    #: grid (fraction of each cell covered), patchified and embedded, added to every noisy
    #: slot token and every bin-state token of the stow. A deviation from the paper, whose
    #: intents enter only through AdaLN (a global scale and shift), so a token learns where
    #: the sweep plank runs relative to itself only by decoding coordinates; we add the map
    #: the way the slot prior is added. Checkpoints written before this field load with False.
    intent_map: bool = True
    #: pixel-level geometry conditioning (off in both presets): a small conv net over the
    #: union of the pre-existing items, the new item's prior placement and the two intent
    #: boxes at the model resolution R, one feature per token position, added to the noisy
    #: and bin-state tokens like the intent map. Beyond the paper, whose bin state reaches
    #: the DiT only through the VAE latents (8x downsampled) and the RGB patches. At the cpu
    #: budget it did not beat the shipped model on validation (16 samples at 10 steps: N-IoU
    #: 0.471 / 0.390 against 0.486 / 0.400; docs/results/README.md).
    geometry_map: bool = False
    #: sampling strength in (0, 1]: 1 starts the reverse chain from pure noise (the paper);
    #: s < 1 starts it from the slot prior noised to the timestep at fraction s of the chain
    #: (SDEdit) and runs only the last s of the steps. Chosen on held-out stows after training.
    sample_strength: float = 1.0
    #: the sampling strength of sweep inserts; None: sample_strength. Sweeps move old items
    #: far from their prior, so their best strength is higher (validation in
    #: train/make_checkpoint.sh).
    sweep_strength: float | None = None
    #: prior-corrected decoding (world/model.py): a slot's probability is its prior mask plus
    #: what the decoder changes between the prior latent and the sampled one, so a slot the
    #: model leaves in place comes back pixel-exact instead of through the VAE's
    #: reconstruction error. On validation seed 6000 it raised direct O-IoU 0.926 -> 0.953.
    prior_decode: bool = True
    #: keep-in-place threshold (inference only; 0 = off): a pre-existing slot whose predicted
    #: mask overlaps its pre-stow mask with IoU >= snap_iou is returned as its pre-stow mask.
    #: The cpu model's small moves of an item are mostly decoder error: on validation seed
    #: 6000, 0.6 raised O-IoU 0.949 -> 0.965 (direct) and 0.499 -> 0.526 (sweep) with N-IoU
    #: within 0.001 (make_checkpoint.sh).
    snap_iou: float = 0.0
    #: training timesteps are drawn from [0, train_t_max * T): the noise levels sampling at
    #: strengths <= train_t_max ever visits (1 = the whole chain, as the paper trains).
    train_t_max: float = 1.0
    #: training timesteps have a density proportional to t^(train_t_power - 1): 1 is
    #: uniform (the paper), 2 draws the noisiest tenth of the chain 1.9x as often as
    #: uniform and the cleanest tenth 0.1x. The first steps of the reverse chain decide the
    #: stow's outcome (two steps from pure noise score as well as fifty); at the cpu budget
    #: 2 helped one-sample predictions and hurt the medoid (docs/results/README.md).
    train_t_power: float = 1.0
    #: weight of the decoded-mask loss (0 = off, the paper's plain denoising MSE): the x_0
    #: estimate of the new item's slot is decoded by the frozen mask VAE and scored against
    #: its true post-stow mask (BCE + Dice, the VAE's own reconstruction loss), on the stows
    #: of a step whose timestep is at least mask_loss_t_min * T. An option beyond the paper,
    #: off in both presets: the latent MSE weighs a 2-pixel shift of a thin item, which costs
    #: most of its IoU, like any other small latent error; the decoded loss weighs it as IoU
    #: does. At the cpu budget it did not beat the shipped model (docs/results/README.md).
    mask_loss: float = 0.0
    #: the lowest timestep fraction the decoded-mask loss applies at.
    mask_loss_t_min: float = 0.0

    def __post_init__(self):
        for name in ('sample_strength', 'sweep_strength'):
            value = getattr(self, name)
            if value is not None and not 0.0 < float(value) <= 1.0:
                raise ConfigError(f'{name}: must be in (0, 1], got {value}')
        if not 0.0 < float(self.train_t_max) <= 1.0:
            raise ConfigError(f'train_t_max: must be in (0, 1], got {self.train_t_max}')
        top = max(float(self.sample_strength), float(self.sweep_strength or 0.0))
        if top > float(self.train_t_max) + 1e-9:
            raise ConfigError(f'train_t_max: {self.train_t_max} is below the sampling strength '
                              f'{top}; sampling would start at untrained noise levels')
        if not float(self.train_t_power) > 0.0:
            raise ConfigError(f'train_t_power: must be > 0, got {self.train_t_power}')
        if float(self.mask_loss) < 0.0:
            raise ConfigError(f'mask_loss: must be >= 0, got {self.mask_loss}')
        if not 0.0 <= float(self.mask_loss_t_min) < 1.0:
            raise ConfigError(f'mask_loss_t_min: must be in [0, 1), got '
                              f'{self.mask_loss_t_min}')
        if not 0.0 <= float(self.snap_iou) <= 1.0:
            raise ConfigError(f'snap_iou: must be in [0, 1], got {self.snap_iou}')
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
        if self.min_snr_gamma < 0:
            raise ConfigError(f'min_snr_gamma: must be >= 0, got {self.min_snr_gamma}')
        if self.loss_weighting not in LOSS_WEIGHTINGS:
            raise ConfigError(f'loss_weighting: expected one of {LOSS_WEIGHTINGS}, got '
                              f'{self.loss_weighting!r}')
        if self.loss_weighting == 'min_snr' and not self.min_snr_gamma > 0:
            raise ConfigError('min_snr_gamma: loss_weighting min_snr needs gamma > 0')
        if self.loss_weighting == 'x0' and self.prediction != 'v':
            raise ConfigError('loss_weighting: x0 needs prediction v (the epsilon weight '
                              '1/SNR diverges at t = T)')
        if self.schedule not in ('cosine', 'linear'):
            raise ConfigError(f'schedule: expected cosine or linear, got {self.schedule!r}')
        if not 2 <= self.max_slots <= 64:
            raise ConfigError(f'max_slots: expected 2..64, got {self.max_slots}')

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
    def strengths(self) -> tuple[float, float]:
        """Sampling strength of (direct, sweep) inserts."""
        sweep = self.sample_strength if self.sweep_strength is None else self.sweep_strength
        return float(self.sample_strength), float(sweep)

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
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ConfigError(f'config: unknown fields {unknown}')
        data = dict(data)
        data.setdefault('residual_prior', False)      # checkpoints from before the fields
        data.setdefault('intent_map', False)
        data.setdefault('geometry_map', False)
        data.setdefault('loss_weighting', 'min_snr' if data.get('min_snr_gamma', 0) else 'uniform')
        if 'vae_widths' in data:
            data['vae_widths'] = tuple(int(w) for w in data['vae_widths'])
        return cls(**data)

    def with_(self, **changes) -> WorldConfig:
        return replace(self, **changes)


PRESETS: dict[str, WorldConfig] = {
    # Trains on a 2-core CPU in under an hour (make_checkpoint.sh: 8000 steps on 2 DDP
    # processes); answers 50 steps in well under a second.
    'cpu': WorldConfig(prediction='v'),
    # The paper's size: ~50M parameters at R = 128 (GPU).
    'paper': WorldConfig(name='paper', resolution=128, vae_widths=(32, 64, 128), patch=2,
                         rgb_patch=16, width=512, depth=8, heads=8, max_slots=16),
}


def preset(name: str, **changes) -> WorldConfig:
    """Return the named preset with changes applied."""
    if name not in PRESETS:
        raise ConfigError(f'preset: expected one of {sorted(PRESETS)}, got {name!r}')
    return replace(PRESETS[name], **changes)
