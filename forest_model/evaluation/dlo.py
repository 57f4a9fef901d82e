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

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn
import torch.nn.functional as F

from forest_model.errors import CheckpointError, InvalidInputError

__all__ = [
    'DloConfig',
    'DloInputs',
    'DloNet',
    'DloPredictor',
    'MaskEncoder',
    'PoolMaskEncoder',
    'VaeMaskEncoder',
    'collate',
    'encode_inputs',
    'load_vae_encoder',
    'rgb_tokens',
]

CHECKPOINT_KIND = 'forest_dlo'
#: Token roles inside a mask stream: the union of the stream, the new item, a pre-existing item.
ROLE_UNION, ROLE_NEW, ROLE_OLD = 0, 1, 2


@dataclass(frozen=True)
class DloConfig:
    """Sizes of the DLO predictor (small: it trains on a 2-core CPU in minutes)."""

    resolution: int = 64
    feature_dim: int = 256  # frozen mask-encoder output size per mask
    d_model: int = 64
    n_heads: int = 4
    depth: int = 2
    mlp_ratio: int = 2
    encoder: str = 'pool'  # 'pool' or 'vae'
    #: side in pixels of one RGB cell (one token per cell).
    rgb_cell: int = 16
    dropout: float = 0.1

    @property
    def rgb_grid(self) -> int:
        return self.resolution // self.rgb_cell


# --- frozen backbones ----------------------------------------------------------------------


class MaskEncoder:
    """A frozen mask backbone: (N, R, R) bool -> (N, feature_dim) float32."""

    kind = 'base'
    feature_dim = 0

    def __call__(self, masks: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def state(self) -> dict:
        """Plain-data state stored in the DLO checkpoint to rebuild this encoder."""
        return {}


class PoolMaskEncoder(MaskEncoder):
    """Parameter-free: each mask area-averaged to a ``grid`` x ``grid`` occupancy map."""

    kind = 'pool'

    def __init__(self, resolution: int, grid: int = 16):
        if resolution % grid:
            raise InvalidInputError(f'resolution: {resolution} not divisible by grid {grid}')
        self.resolution, self.grid = resolution, grid
        self.feature_dim = grid * grid

    def __call__(self, masks: np.ndarray) -> np.ndarray:
        n, r = masks.shape[0], self.resolution
        k = r // self.grid
        cells = masks.reshape(n, self.grid, k, self.grid, k).astype(np.float32)
        return cells.mean(axis=(2, 4)).reshape(n, -1)  # (N, G*G)


class VaeMaskEncoder(MaskEncoder):
    """The frozen encoder of our mask VAE (forest_model.world.vae.MaskVAE): its normalized
    posterior mean (N, c, R/8, R/8), flattened."""

    kind = 'vae'

    def __init__(self, vae: nn.Module, resolution: int):
        self.vae = vae.eval()
        for p in self.vae.parameters():
            p.requires_grad_(False)
        self.resolution = resolution
        self.feature_dim = int(self.vae.encode(torch.zeros(1, resolution, resolution)).numel())

    @torch.no_grad()
    def __call__(self, masks: np.ndarray) -> np.ndarray:
        x = torch.from_numpy(np.ascontiguousarray(masks, dtype=np.float32))  # (N, R, R)
        return np.concatenate([self.vae.encode(x[i:i + 256]).flatten(1).numpy()
                               for i in range(0, len(x), 256)]).astype(np.float32)


def _vae_from_state(state: dict) -> nn.Module:
    from forest_model.world.config import WorldConfig
    from forest_model.world.vae import MaskVAE

    vae = MaskVAE(WorldConfig.from_dict(state['config']))
    vae.load_state_dict(state['state'])
    return vae


def load_vae_encoder(path: str | Path, resolution: int) -> tuple[VaeMaskEncoder, dict]:
    """Load the mask VAE from a `forest train --stage vae` (or world) checkpoint.

    :returns: the frozen encoder and the plain state stored in the DLO checkpoint.
    """
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f'--vae: no file at {path}')
    try:
        ckpt = torch.load(path, map_location='cpu', weights_only=True)
    except Exception as exc:
        raise CheckpointError(f'--vae: cannot read {path}: {exc}') from exc
    weights = ckpt.get('vae') if isinstance(ckpt, dict) else None
    if not isinstance(weights, dict):
        weights = ckpt.get('model') if isinstance(ckpt, dict) else None
    config = ckpt.get('vae_config', ckpt.get('config')) if isinstance(ckpt, dict) else None
    if not isinstance(weights, dict) or not isinstance(config, dict):
        raise CheckpointError(f'--vae: {path} holds no mask VAE weights and config')
    state = {'config': dict(config), 'state': dict(weights)}
    encoder = VaeMaskEncoder(_vae_from_state(state), resolution)
    return encoder, state


def rgb_tokens(pre_rgb: np.ndarray, grid: int) -> np.ndarray:
    """Frozen RGB encoder: per-cell channel mean and std on a grid x grid split, in [0, 1].

    :param pre_rgb: (R, R, 3) uint8.
    :returns: (grid * grid, 6) float32.
    """
    r = pre_rgb.shape[0]
    k = r // grid
    x = pre_rgb.astype(np.float32).reshape(grid, k, grid, k, 3) / 255.0
    mean = x.mean(axis=(1, 3))  # (G, G, 3)
    std = x.std(axis=(1, 3))  # (G, G, 3)
    return np.concatenate([mean, std], axis=-1).reshape(grid * grid, 6)


# --- inputs --------------------------------------------------------------------------------


@dataclass
class DloInputs:
    """Frozen-encoded inputs of one example."""

    rgb: np.ndarray  # (G*G, 6)
    pre: np.ndarray  # (N_pre + 1, F): union, then the pre-existing items
    pre_roles: np.ndarray  # (N_pre + 1,) int64
    post: np.ndarray  # (S + 1, F): union, new item, pre-existing items
    post_roles: np.ndarray  # (S + 1,) int64


def _check_inputs(pre_rgb: np.ndarray, pre_slots: np.ndarray, post_slots: np.ndarray,
                  resolution: int) -> None:
    r = resolution
    if pre_rgb.shape != (r, r, 3) or pre_rgb.dtype != np.uint8:
        raise InvalidInputError(f'pre_rgb: expected ({r}, {r}, 3) uint8, got '
                                f'{pre_rgb.shape} {pre_rgb.dtype}')
    for name, slots in (('pre_slots', pre_slots), ('post_slots', post_slots)):
        if slots.ndim != 3 or slots.shape[1:] != (r, r) or slots.shape[0] < 1:
            raise InvalidInputError(f'{name}: expected (S, {r}, {r}), got {slots.shape}')
    if pre_slots.shape[0] != post_slots.shape[0]:
        raise InvalidInputError(f'post_slots: {post_slots.shape[0]} slots, pre_slots has '
                                f'{pre_slots.shape[0]}')


def encode_inputs(encoder: MaskEncoder, cfg: DloConfig, pre_rgb: np.ndarray,
                  pre_slots: np.ndarray, post_slots: np.ndarray) -> DloInputs:
    """Run the frozen backbones on one example (slot 0 = new item, empty before the stow)."""
    pre_slots = np.asarray(pre_slots, dtype=bool)
    post_slots = np.asarray(post_slots, dtype=bool)
    _check_inputs(np.asarray(pre_rgb), pre_slots, post_slots, cfg.resolution)
    pre_masks = np.concatenate([pre_slots.any(axis=0)[None], pre_slots[1:]])  # (N_pre+1, R, R)
    post_masks = np.concatenate([post_slots.any(axis=0)[None], post_slots])  # (S+1, R, R)
    feats = encoder(np.concatenate([pre_masks, post_masks]))
    n_pre = pre_masks.shape[0]
    s = post_slots.shape[0]
    return DloInputs(
        rgb=rgb_tokens(np.asarray(pre_rgb), cfg.rgb_grid),
        pre=feats[:n_pre],
        pre_roles=np.array([ROLE_UNION] + [ROLE_OLD] * (n_pre - 1), dtype=np.int64),
        post=feats[n_pre:],
        post_roles=np.array([ROLE_UNION, ROLE_NEW] + [ROLE_OLD] * (s - 1), dtype=np.int64))


def collate(batch: Sequence[DloInputs]) -> dict[str, torch.Tensor]:
    """Pad a list of examples into tensors with validity masks."""
    def pad(arrays, roles):
        n = max(a.shape[0] for a in arrays)
        feats = np.zeros((len(arrays), n, arrays[0].shape[1]), dtype=np.float32)
        role = np.zeros((len(arrays), n), dtype=np.int64)
        valid = np.zeros((len(arrays), n), dtype=bool)
        for i, (a, r) in enumerate(zip(arrays, roles)):
            feats[i, :len(a)], role[i, :len(a)], valid[i, :len(a)] = a, r, True
        return torch.from_numpy(feats), torch.from_numpy(role), torch.from_numpy(valid)

    pre, pre_role, pre_valid = pad([b.pre for b in batch], [b.pre_roles for b in batch])
    post, post_role, post_valid = pad([b.post for b in batch], [b.post_roles for b in batch])
    return {'rgb': torch.from_numpy(np.stack([b.rgb for b in batch])),
            'pre': pre, 'pre_role': pre_role, 'pre_valid': pre_valid,
            'post': post, 'post_role': post_role, 'post_valid': post_valid}


# --- the network ---------------------------------------------------------------------------


class Block(nn.Module):
    """Pre-LN transformer block: self-attention over all tokens, then an MLP."""

    def __init__(self, cfg: DloConfig):
        super().__init__()
        d = cfg.d_model
        self.n_heads = cfg.n_heads
        self.norm1 = nn.LayerNorm(d)
        self.qkv = nn.Linear(d, 3 * d)
        self.proj = nn.Linear(d, d)
        self.norm2 = nn.LayerNorm(d)
        self.mlp = nn.Sequential(nn.Linear(d, cfg.mlp_ratio * d), nn.GELU(),
                                 nn.Linear(cfg.mlp_ratio * d, d))
        self.drop = nn.Dropout(cfg.dropout)

    def forward(self, x: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
        b, n, d = x.shape
        q, k, v = self.qkv(self.norm1(x)).view(b, n, 3, self.n_heads, d // self.n_heads) \
            .permute(2, 0, 3, 1, 4)  # each (B, H, N, d/H)
        mask = valid[:, None, None, :]  # (B, 1, 1, N): attend to real tokens only
        att = F.scaled_dot_product_attention(q, k, v, attn_mask=mask)  # (B, H, N, d/H)
        x = x + self.drop(self.proj(att.transpose(1, 2).reshape(b, n, d)))
        return x + self.drop(self.mlp(self.norm2(x)))


class DloNet(nn.Module):
    """Token fusion network on frozen features; outputs DLO / bin width."""

    def __init__(self, cfg: DloConfig):
        super().__init__()
        d = cfg.d_model
        self.cfg = cfg
        self.rgb_proj = nn.Linear(6, d)
        self.rgb_pos = nn.Parameter(torch.zeros(cfg.rgb_grid ** 2, d))
        self.mask_norm = nn.LayerNorm(cfg.feature_dim)
        self.mask_proj = nn.Linear(cfg.feature_dim, d)
        self.type_embed = nn.Parameter(torch.zeros(3, d))  # RGB, pre masks, post masks
        self.role_embed = nn.Embedding(3, d)
        self.cls = nn.Parameter(torch.zeros(1, 1, d))
        self.blocks = nn.ModuleList(Block(cfg) for _ in range(cfg.depth))
        self.head = nn.Sequential(nn.LayerNorm(d), nn.Linear(d, d), nn.GELU(), nn.Linear(d, 1))
        nn.init.normal_(self.rgb_pos, std=0.02)
        nn.init.normal_(self.type_embed, std=0.02)
        nn.init.normal_(self.cls, std=0.02)

    def forward(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        rgb = self.rgb_proj(batch['rgb']) + self.rgb_pos + self.type_embed[0]  # (B, G*G, d)
        pre = (self.mask_proj(self.mask_norm(batch['pre'])) + self.type_embed[1]
               + self.role_embed(batch['pre_role']))  # (B, P, d)
        post = (self.mask_proj(self.mask_norm(batch['post'])) + self.type_embed[2]
                + self.role_embed(batch['post_role']))  # (B, Q, d)
        b = rgb.shape[0]
        x = torch.cat([self.cls.expand(b, -1, -1), rgb, pre, post], dim=1)  # (B, L, d)
        ones = torch.ones(b, 1 + rgb.shape[1], dtype=torch.bool, device=x.device)
        valid = torch.cat([ones, batch['pre_valid'], batch['post_valid']], dim=1)  # (B, L)
        for block in self.blocks:
            x = block(x, valid)
        return self.head(x[:, 0]).squeeze(-1)  # (B,)


# --- loading and prediction ----------------------------------------------------------------


def _encoder_from_state(cfg: DloConfig, state: dict) -> MaskEncoder:
    if cfg.encoder == 'pool':
        return PoolMaskEncoder(cfg.resolution, int(state.get('grid', 16)))
    if cfg.encoder == 'vae':
        return VaeMaskEncoder(_vae_from_state(state), cfg.resolution)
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

    def checkpoint(self, encoder_state: dict, **extra) -> dict:
        """The plain-dict checkpoint (loadable with torch.load(weights_only=True))."""
        return {'kind': CHECKPOINT_KIND, 'config': asdict(self.cfg),
                'model': {k: v.detach().cpu() for k, v in self.net.state_dict().items()},
                'encoder': encoder_state, 'bin_width_m': self.bin_width_m,
                'meta': {**self.meta, **extra}}

    @classmethod
    def load(cls, path: str | Path, device: str = 'cpu') -> DloPredictor:
        path = Path(path)
        if not path.is_file():
            raise CheckpointError(f'DLO checkpoint: no file at {path}')
        try:
            ckpt = torch.load(path, map_location='cpu', weights_only=True)
        except Exception as exc:  # truncated or not a torch file
            raise CheckpointError(f'DLO checkpoint: cannot read {path}: {exc}') from exc
        if not isinstance(ckpt, dict) or ckpt.get('kind') != CHECKPOINT_KIND:
            raise CheckpointError(f'DLO checkpoint: {path} is not a {CHECKPOINT_KIND} file')
        cfg = DloConfig(**ckpt['config'])
        net = DloNet(cfg)
        net.load_state_dict(ckpt['model'])
        encoder = _encoder_from_state(cfg, ckpt.get('encoder', {}))
        return cls(net, encoder, bin_width_m=ckpt['bin_width_m'], device=device,
                   meta=ckpt.get('meta', {}))

    @torch.no_grad()
    def predict_fraction(self, inputs: Sequence[DloInputs]) -> np.ndarray:
        """DLO / bin width for pre-encoded inputs, (N,) float64."""
        out = []
        for i in range(0, len(inputs), 256):
            batch = {k: v.to(self.device) for k, v in collate(inputs[i:i + 256]).items()}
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
        inputs = [encode_inputs(self.encoder, self.cfg, r, p, q)
                  for r, p, q in zip(pre_rgb, pre_slots, post_slots)]
        width = self.bin_width_m if bin_width_m is None else bin_width_m
        return self.predict_fraction(inputs) * np.asarray(width, dtype=np.float64)

    def predict(self, pre_rgb: np.ndarray, pre_slots: np.ndarray, post_slots: np.ndarray,
                *, bin_width_m: float | None = None) -> float:
        """DLO in meters for one pre state and one candidate post state."""
        return float(self.predict_batch([pre_rgb], [pre_slots], [post_slots], bin_width_m)[0])
