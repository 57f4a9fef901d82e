# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""The sampling config: how a trained world model turns noise into a prediction.

Set per call (WorldModel.predict), per node (foresight_node parameters), per evaluation
(`forest eval`) and per benchmark; a checkpoint carries the one its recipe chose.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields, replace
from typing import Any

from forest_model.errors import ConfigError

__all__ = ['PAPER_SAMPLING', 'RETIRED_FIELDS', 'SamplingConfig']

#: fields of earlier sampling configs that are gone (docs/experiments/
#: 2026-12-18-retired-knobs.md), with the one value that means what the code does now:
#: a stored config carrying that value loads (the field dropped), any other is refused.
RETIRED_FIELDS = {'sampler': 'ddim', 'direct_guidance': 1.0, 'sweep_guidance': 1.0}


@dataclass(frozen=True)
class SamplingConfig:
    """Steps, samples and decoding switches of one prediction."""

    #: denoiser passes of a chain started from pure noise (fewer at strength < 1).
    steps: int = 50
    #: samples per intent; with several, the medoid sample's masks are returned.
    samples: int = 1
    seed: int = 0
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

    def __post_init__(self):
        if int(self.steps) < 1:
            raise ConfigError(f'steps: expected >= 1, got {self.steps}')
        if int(self.samples) < 1:
            raise ConfigError(f'samples: expected >= 1, got {self.samples}')
        for name in ('direct_strength', 'sweep_strength'):
            value = float(getattr(self, name))
            if not 0.0 < value <= 1.0:
                raise ConfigError(f'{name}: must be in (0, 1], got {value}')
        for name in ('snap_iou', 'new_snap_iou'):
            value = float(getattr(self, name))
            if not 0.0 <= value <= 1.0:
                raise ConfigError(f'{name}: must be in [0, 1], got {value}')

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
        """The config of a plain dict (a checkpoint's 'sampling'); a retired field is dropped
        where it holds the value that means what the code does now, refused otherwise."""
        data = dict(data)
        for name, same in RETIRED_FIELDS.items():
            if name in data and data.pop(name) != same:
                raise ConfigError(f'sampling: {name} is retired (only {same!r} remains, '
                                  'docs/experiments/2026-12-18-retired-knobs.md)')
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ConfigError(f'sampling: unknown fields {unknown}')
        return cls(**data)

    def describe(self) -> str:
        """One line naming every setting (every reported figure names its protocol)."""
        return (f'{self.samples} sample(s) x {self.steps} steps (ddim, seed '
                f'{self.seed}), strength direct {self.direct_strength:g} / sweep '
                f'{self.sweep_strength:g}, prior-corrected decoding '
                f'{"on" if self.prior_decode else "off"}, keep-in-place '
                f'{self.snap_iou:g}' + (' (off)' if not self.snap_iou else '')
                + (f', new item kept at its prior from IoU {self.new_snap_iou:g}'
                   if self.new_snap_iou else ''))


#: the paper's protocol: one sample of 50 DDIM steps from pure noise, plain decoding.
PAPER_SAMPLING = SamplingConfig()
