# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""The DLO predictor of appendix D: pre RGB + pre masks + candidate post masks -> DLO (m).

Three input streams, each encoded by a frozen backbone, then learned projections, an
input-type embedding per stream, a class token, two self-attention transformer blocks and an
MLP head on the class token. Where the paper used frozen DINOv2 for all three streams:

- masks (pre-stow instance masks, candidate post-stow instance masks): the frozen encoder of
  our own mask VAE (forest_model/world/vae.py; its posterior mean, flattened, one token per
  item mask plus one token for the union of the stream's masks), or, when no VAE is given,
  a parameter-free frozen area-pooling encoder (each mask averaged to a 16 x 16 grid);
- pre-stow RGB: a parameter-free frozen encoder, the per-channel mean and standard deviation
  of each 16 x 16-pixel cell (one token per cell, with a learned position embedding). The
  world model's RGB path is trained jointly with its denoiser and is not a stand-alone
  backbone, so we do not borrow it.

Masks cover the bin opening in normalized coordinates, so the network predicts DLO as a
fraction of the bin width; ``predict`` multiplies by ``bin_width_m`` (the mean training bin
width when not given).
"""

from forest_model.dlo.encoders import (
    MaskEncoder,
    PoolMaskEncoder,
    VaeMaskEncoder,
    load_vae_encoder,
    rgb_tokens,
)
from forest_model.dlo.model import (
    DloConfig,
    DloInputs,
    DloNet,
    collate_inputs,
    encode_inputs,
    encode_samples,
)
from forest_model.dlo.predictor import DloPredictor

__all__ = [
    'DloConfig',
    'DloInputs',
    'DloNet',
    'DloPredictor',
    'MaskEncoder',
    'PoolMaskEncoder',
    'VaeMaskEncoder',
    'collate_inputs',
    'encode_inputs',
    'encode_samples',
    'load_vae_encoder',
    'rgb_tokens',
]
