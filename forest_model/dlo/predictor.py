# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""A trained DLO predictor: its plain-dict checkpoint, loading, and scoring candidate posts."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
import torch

from forest_model.dlo.encoders import MaskEncoder, PoolMaskEncoder, VaeMaskEncoder
from forest_model.dlo.model import (
    DloConfig,
    DloInputs,
    DloNet,
    collate_inputs,
    encode_candidates,
)
from forest_model.errors import CheckpointError, InvalidInputError
from forest_model.world.checkpoint import FORMAT_DLO, VERSION, load_checkpoint
from forest_model.world.vae import vae_from_state

__all__ = ['DloPredictor']


def _encoder_from_state(cfg: DloConfig, state: dict) -> MaskEncoder:
    if cfg.encoder == 'pool':
        return PoolMaskEncoder(cfg.resolution, int(state.get('grid', 16)))
    if cfg.encoder == 'vae':
        return VaeMaskEncoder(vae_from_state(state), cfg.resolution)
    raise CheckpointError(f'encoder: unknown kind {cfg.encoder!r}')


class DloPredictor:
    """A trained DLO predictor: frozen encoders + DloNet, ready to score candidate posts."""

    def __init__(self, net: DloNet, encoder: MaskEncoder, *, bin_width_m: float,
                 device: str = 'cpu', meta: dict | None = None):
        self.net = net.to(device).eval()
        self.encoder = encoder
        self.cfg = net.cfg
        self.bin_width_m = float(bin_width_m)
        self.device = device
        self.meta = dict(meta or {})

    @property
    def resolution(self) -> int:
        return self.cfg.resolution

    def checkpoint(self, encoder_state: dict, **extra: Any) -> dict:
        """The plain-dict checkpoint (world/checkpoint.py: save_checkpoint, load_checkpoint)."""
        return {'format': FORMAT_DLO, 'version': VERSION, 'config': asdict(self.cfg),
                'model': {k: v.detach().cpu() for k, v in self.net.state_dict().items()},
                'encoder': encoder_state, 'bin_width_m': self.bin_width_m,
                'meta': {**self.meta, **extra}}

    @classmethod
    def load(cls, path: str | Path, device: str = 'cpu') -> DloPredictor:
        """Load a DLO checkpoint; CheckpointError when missing, broken or mismatched."""
        ckpt = load_checkpoint(path, FORMAT_DLO, required=('model', 'bin_width_m'))
        try:
            cfg = DloConfig(**ckpt['config'])
            net = DloNet(cfg)
            net.load_state_dict(ckpt['model'])
        except (RuntimeError, TypeError, ValueError) as exc:
            raise CheckpointError(f'checkpoint: {str(path)!r} does not match its config '
                                  f'({exc})') from exc
        encoder = _encoder_from_state(cfg, ckpt.get('encoder', {}))
        return cls(net, encoder, bin_width_m=ckpt['bin_width_m'], device=device,
                   meta=ckpt.get('meta', {}))

    @torch.no_grad()
    def predict_fraction(self, inputs: Sequence[DloInputs]) -> np.ndarray:
        """DLO / bin width for pre-encoded inputs, (N,) float64."""
        out = []
        for i in range(0, len(inputs), 256):
            chunk = collate_inputs(inputs[i:i + 256])
            batch = {k: v.to(self.device) for k, v in chunk.items()}
            out.append(self.net(batch).cpu().numpy())
        return np.concatenate(out).astype(np.float64) if out else np.zeros(0)

    def predict_batch(self, pre_rgb: Sequence[np.ndarray], pre_slots: Sequence[np.ndarray],
                      post_slots: Sequence[np.ndarray],
                      bin_width_m: float | Sequence[float] | None = None) -> np.ndarray:
        """DLO in meters for N examples (e.g. one pre state with N candidate posts), (N,)."""
        if not (len(pre_rgb) == len(pre_slots) == len(post_slots)):
            raise InvalidInputError('predict_batch: pre_rgb, pre_slots, post_slots lengths '
                                    f'differ: {len(pre_rgb)}, {len(pre_slots)}, '
                                    f'{len(post_slots)}')
        inputs: list[DloInputs] = []
        i = 0
        while i < len(post_slots):      # a run of examples sharing one pre state: encoded once
            j = i + 1
            while j < len(post_slots) and pre_rgb[j] is pre_rgb[i] \
                    and pre_slots[j] is pre_slots[i]:
                j += 1
            inputs += encode_candidates(self.encoder, self.cfg, pre_rgb[i], pre_slots[i],
                                        post_slots[i:j])
            i = j
        width = self.bin_width_m if bin_width_m is None else bin_width_m
        return self.predict_fraction(inputs) * np.asarray(width, dtype=np.float64)

    def predict(self, pre_rgb: np.ndarray, pre_slots: np.ndarray, post_slots: np.ndarray,
                *, bin_width_m: float | None = None) -> float:
        """DLO in meters for one pre state and one candidate post state."""
        return float(self.predict_batch([pre_rgb], [pre_slots], [post_slots], bin_width_m)[0])
