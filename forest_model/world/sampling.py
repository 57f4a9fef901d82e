# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""The sampling config: how a trained world model turns noise into a prediction.

Set per call (WorldModel.predict), per node (foresight_node parameters), per evaluation
(`forest eval`) and per benchmark; a checkpoint carries the one its recipe chose.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields, replace
from typing import Any

from forest_model.errors import ConfigError
from forest_model.world.diffusion import ETA

__all__ = ['PAPER_SAMPLING', 'SAMPLERS', 'SamplingConfig']

SAMPLERS = tuple(ETA)


@dataclass(frozen=True)
class SamplingConfig:
    """Steps, samples and decoding switches of one prediction."""

    #: denoiser passes of a chain started from pure noise (fewer at strength < 1).
    steps: int = 50
    #: samples per intent; with several, the medoid sample's masks are returned.
    samples: int = 1
    seed: int = 0
    #: 'ddim' (deterministic, eta 0) or 'ddpm' (ancestral, eta 1).
    sampler: str = 'ddim'
    #: SDEdit strength in (0, 1] of direct inserts: 1 starts the chain from pure noise (the
    #: paper); s < 1 starts it from the slot prior noised to the timestep at fraction s of
    #: the chain and runs only the last s of the steps.
    direct_strength: float = 1.0
    #: the same for sweep inserts.
    sweep_strength: float = 1.0
    #: prior-corrected decoding (world/model.py): a slot's probability is its prior mask plus
    #: what the decoder changes between the prior latent and the sampled one.
    prior_decode: bool = False
    #: keep-in-place threshold (0 = off): a pre-existing slot predicted with IoU >= snap_iou
    #: to its pre-stow mask is returned as that mask.
    snap_iou: float = 0.0
    #: keep-at-prior threshold of the new item (0 = off): a new item sampled with IoU >=
    #: new_snap_iou to its slot prior (copy-paste + gravity, or the learned placement prior
    #: of a model with learned_prior) is returned as that prior mask; the pre-existing items
    #: keep the sample's.
    new_snap_iou: float = 0.0
    #: classifier-free guidance scale of direct inserts: the denoiser's output is
    #: uncond + w (cond - uncond), the unconditional branch on the null condition
    #: (StowBatch.without_condition); 1 = no guidance (one pass per step), w > 1 costs a
    #: second pass. Meaningful for models trained with condition dropout.
    direct_guidance: float = 1.0
    #: the same for sweep inserts.
    sweep_guidance: float = 1.0

    def __post_init__(self):
        if int(self.steps) < 1:
            raise ConfigError(f'steps: expected >= 1, got {self.steps}')
        if int(self.samples) < 1:
            raise ConfigError(f'samples: expected >= 1, got {self.samples}')
        if self.sampler not in SAMPLERS:
            raise ConfigError(f'sampler: expected one of {SAMPLERS}, got {self.sampler!r}')
        for name in ('direct_strength', 'sweep_strength'):
            value = float(getattr(self, name))
            if not 0.0 < value <= 1.0:
                raise ConfigError(f'{name}: must be in (0, 1], got {value}')
        for name in ('snap_iou', 'new_snap_iou'):
            value = float(getattr(self, name))
            if not 0.0 <= value <= 1.0:
                raise ConfigError(f'{name}: must be in [0, 1], got {value}')
        for name in ('direct_guidance', 'sweep_guidance'):
            value = float(getattr(self, name))
            if not 0.0 <= value <= 20.0:
                raise ConfigError(f'{name}: must be in [0, 20], got {value}')

    @property
    def guidance(self) -> tuple[float, float]:
        """Classifier-free guidance scale of (direct, sweep) inserts."""
        return float(self.direct_guidance), float(self.sweep_guidance)

    @property
    def guided(self) -> bool:
        """True when either mode is guided (a second denoiser pass per step)."""
        return self.guidance != (1.0, 1.0)

    @property
    def strengths(self) -> tuple[float, float]:
        """SDEdit strength of (direct, sweep) inserts."""
        return float(self.direct_strength), float(self.sweep_strength)

    def with_(self, **changes: Any) -> SamplingConfig:
        """A copy with the given fields changed; None values are left as they are."""
        return replace(self, **{k: v for k, v in changes.items() if v is not None})

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> SamplingConfig:
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ConfigError(f'sampling: unknown fields {unknown}')
        return cls(**data)

    def describe(self) -> str:
        """One line naming every setting (every reported figure names its protocol)."""
        return (f'{self.samples} sample(s) x {self.steps} steps ({self.sampler}, seed '
                f'{self.seed}), strength direct {self.direct_strength:g} / sweep '
                f'{self.sweep_strength:g}, prior-corrected decoding '
                f'{"on" if self.prior_decode else "off"}, keep-in-place '
                f'{self.snap_iou:g}' + (' (off)' if not self.snap_iou else '')
                + (f', new item kept at its prior from IoU {self.new_snap_iou:g}'
                   if self.new_snap_iou else '')
                + (f', guidance direct {self.direct_guidance:g} / sweep '
                   f'{self.sweep_guidance:g}' if self.guided else ''))


#: the paper's protocol: one sample of 50 DDIM steps from pure noise, plain decoding.
PAPER_SAMPLING = SamplingConfig()
