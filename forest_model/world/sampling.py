# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""The sampling config: how a trained world model turns noise into a prediction.

Set per call (WorldModel.predict), per node (foresight_node parameters), per evaluation
(`forest eval`) and per benchmark; a checkpoint carries the one its recipe chose.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields, replace
from typing import Any

from forest_model.errors import ConfigError
from forest_model.settings import check, setting

__all__ = ['PAPER_SAMPLING', 'RETIRED_FIELDS', 'SamplingConfig']

#: fields of earlier sampling configs that are gone (docs/experiments/
#: 2026-12-18-retired-knobs.md), with the one value that means what the code does now:
#: a stored config carrying that value loads (the field dropped), any other is refused.
RETIRED_FIELDS = {'sampler': 'ddim', 'direct_guidance': 1.0, 'sweep_guidance': 1.0}


@dataclass(frozen=True)
class SamplingConfig:
    """Steps, samples and decoding switches of one prediction."""

    steps: int = setting(50, 'denoising steps (DDIM) of a chain started from pure noise '
                         '(fewer run at strength < 1)', low=1, high=1000, metavar='N')
    samples: int = setting(1, 'samples per prediction: the masks of the sample that agrees '
                           'best with the others (the medoid) are returned', low=1, high=64,
                           metavar='N')
    seed: int = setting(0, 'sampling seed', low=0, high=2**31 - 1, metavar='S')
    direct_strength: float = setting(
        1.0, 'SDEdit strength of direct inserts: 1 starts the chain from pure noise (the '
        'paper), s < 1 from the slot prior noised to the timestep at fraction s of the chain, '
        'running only the last s of the steps', low=0.0, high=1.0, low_open=True, metavar='S',
        from_checkpoint=True)
    sweep_strength: float = setting(1.0, 'the same for sweep inserts', low=0.0, high=1.0,
                                    low_open=True, metavar='S', from_checkpoint=True)
    prior_decode: bool = setting(
        False, "prior-corrected decoding (world/model.py): a slot's probability is its prior "
        'mask plus what the decoder changes between the prior latent and the sampled one',
        from_checkpoint=True)
    snap_iou: float = setting(
        0.0, 'keep-in-place threshold: a pre-existing item predicted with IoU >= it to its '
        'pre-stow mask is returned as that mask (0 = off)', low=0.0, high=1.0, metavar='IOU',
        from_checkpoint=True)
    new_snap_iou: float = setting(
        0.0, "the new item's keep-at-prior threshold: a new item sampled with IoU >= it to its "
        'slot prior (copy-paste + gravity, or the learned placement prior) is returned as '
        'that prior mask (0 = off)', low=0.0, high=1.0, metavar='IOU', from_checkpoint=True)

    def __post_init__(self):
        check(self)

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
