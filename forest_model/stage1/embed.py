# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Per-instance visual embeddings behind one interface: an OpenCV descriptor and DINOv2."""

from __future__ import annotations

from dataclasses import dataclass
import os
from pathlib import Path
from typing import Protocol, runtime_checkable

import cv2
import numpy as np

from forest_model.errors import CheckpointError, ConfigError

__all__ = [
    'DINOV2_ENV',
    'DinoV2Embedder',
    'EMBEDDERS',
    'Embedder',
    'OpenCVDescriptor',
    'default_dinov2_path',
    'make_embedder',
]

#: Environment variable naming the local DINOv2 ViT-S/14 state dict.
DINOV2_ENV = 'FOREST_DINOV2_WEIGHTS'


@runtime_checkable
class Embedder(Protocol):
    """Visual embedding of each instance: (H, W, 3) uint8 + (N, H, W) bool -> (N, D) float32.

    Rows are L2-normalized, so a dot product is the cosine similarity.
    """

    def embed(self, rgb: np.ndarray, masks: np.ndarray) -> np.ndarray: ...


def _l2(x: np.ndarray) -> np.ndarray:
    norm = np.linalg.norm(x, axis=-1, keepdims=True)
    return (x / np.maximum(norm, 1e-12)).astype(np.float32)


def _crop(mask: np.ndarray) -> tuple[slice, slice] | None:
    ys, xs = np.nonzero(mask)
    if ys.size == 0:
        return None
    return slice(ys.min(), ys.max() + 1), slice(xs.min(), xs.max() + 1)


def _label_image(masks: np.ndarray) -> np.ndarray:
    """(N, H, W) bool -> (H, W) int64 label image, 0 = background, later masks on top."""
    lab = np.zeros(masks.shape[1:], dtype=np.int64)
    for k in range(masks.shape[0]):
        lab[masks[k]] = k + 1
    return lab


@dataclass(frozen=True)
class OpenCVDescriptor:
    """Colour + texture descriptor of each item's crop, robust to brightness changes.

    Colour: a hue x saturation histogram (HSV ignores the value channel, so a global light
    change moves little) plus a normalized-chroma histogram. Texture: a magnitude-weighted
    gradient-orientation histogram shifted to its dominant bin (rotation invariant) and a
    histogram of gradient magnitude relative to the item's mean brightness. Each block is
    square-rooted (Hellinger) and L2-normalized before weighting.
    """

    hue_bins: int = 16
    sat_bins: int = 4
    chroma_bins: int = 6
    orient_bins: int = 8
    mag_bins: int = 6
    colour_weight: float = 1.0
    chroma_weight: float = 0.7
    texture_weight: float = 0.6
    #: Images are subsampled by an integer step so that their longer side is at most this
    #: (colour and texture statistics barely change; unless an item would vanish).
    max_side: int = 160

    @property
    def dim(self) -> int:
        return (self.hue_bins * self.sat_bins + self.chroma_bins ** 2 + self.orient_bins
                + self.mag_bins)

    def embed(self, rgb: np.ndarray, masks: np.ndarray) -> np.ndarray:
        n = masks.shape[0]
        if n == 0:
            return np.zeros((0, self.dim), dtype=np.float32)
        # All instances at once: one label image, per-pixel bin indices, one bincount per block.
        step = -(-max(masks.shape[1:]) // self.max_side)
        lab = _label_image(masks[:, ::step, ::step])  # (H / step, W / step)
        if step > 1:
            if np.count_nonzero(np.bincount(lab.ravel(), minlength=n + 1)[1:]) == n:
                rgb = np.ascontiguousarray(rgb[::step, ::step])
            else:  # an item would vanish: full resolution
                lab = _label_image(masks)  # (H, W)
        hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)  # (H, W, 3); H in [0, 180)
        hue = np.minimum(hsv[..., 0].astype(np.int64) * self.hue_bins // 180, self.hue_bins - 1)
        hs_idx = hue * self.sat_bins + hsv[..., 1].astype(np.int64) * self.sat_bins // 256
        rgbf = rgb.astype(np.float32)
        total = rgbf.sum(axis=2) + 1.0  # (H, W)
        cb = self.chroma_bins
        r_bin = np.minimum((rgbf[..., 0] / total * cb).astype(np.int64), cb - 1)
        g_bin = np.minimum((rgbf[..., 1] / total * cb).astype(np.int64), cb - 1)
        gray = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY).astype(np.float32)
        gx = cv2.Sobel(gray, cv2.CV_32F, 1, 0, ksize=3)
        gy = cv2.Sobel(gray, cv2.CV_32F, 0, 1, ksize=3)
        mag = np.hypot(gx, gy)  # (H, W)
        # Texture only from pixels whose 4 neighbours belong to the same item (no outline).
        inner = lab.copy()
        inner[1:, :][lab[1:, :] != lab[:-1, :]] = 0
        inner[:-1, :][lab[:-1, :] != lab[1:, :]] = 0
        inner[:, 1:][lab[:, 1:] != lab[:, :-1]] = 0
        inner[:, :-1][lab[:, :-1] != lab[:, 1:]] = 0
        inner[0, :] = inner[-1, :] = 0
        inner[:, 0] = inner[:, -1] = 0
        ang = (np.arctan2(gy, gx) % np.pi) / np.pi  # orientation in [0, 1)
        o_idx = np.minimum((ang * self.orient_bins).astype(np.int64), self.orient_bins - 1)
        area_inner = np.bincount(inner.ravel(), minlength=n + 1)
        mean_gray = np.bincount(inner.ravel(), weights=gray.ravel(), minlength=n + 1) / \
            np.maximum(area_inner, 1)
        rel = mag / (mean_gray[inner] + 8.0)  # brightness-relative gradient strength
        m_idx = np.minimum((rel * self.mag_bins / 2.0).astype(np.int64), self.mag_bins - 1)

        def per_item(labels, idx, bins, weights=None):
            flat = labels.ravel() * bins + idx.ravel()
            w = None if weights is None else weights.ravel()
            return np.bincount(flat, weights=w, minlength=(n + 1) * bins).reshape(n + 1, bins)[1:]

        # Items too thin for an interior use their outline pixels for texture.
        tex_lab = np.where(np.isin(lab, np.flatnonzero(area_inner[1:] == 0) + 1), lab, inner)
        orient = per_item(tex_lab, o_idx, self.orient_bins, mag)  # (N, orient_bins)
        shift = np.argmax(orient, axis=1)
        cols = (np.arange(self.orient_bins)[None, :] + shift[:, None]) % self.orient_bins
        orient = np.take_along_axis(orient, cols, axis=1)  # dominant orientation first
        blocks = [(per_item(lab, hs_idx, self.hue_bins * self.sat_bins), self.colour_weight),
                  (per_item(lab, r_bin * cb + g_bin, cb * cb), self.chroma_weight),
                  (orient, self.texture_weight * 0.5),
                  (per_item(tex_lab, m_idx, self.mag_bins), self.texture_weight * 0.5)]
        parts = []
        for hist, weight in blocks:
            h = np.sqrt(hist / np.maximum(hist.sum(axis=1, keepdims=True), 1e-12))
            parts.append(weight * h / np.maximum(np.linalg.norm(h, axis=1, keepdims=True), 1e-12))
        return _l2(np.concatenate(parts, axis=1))


def default_dinov2_path() -> Path:
    """Where DinoV2Embedder looks for weights: $FOREST_DINOV2_WEIGHTS, else torch hub cache."""
    env = os.environ.get(DINOV2_ENV)
    if env:
        return Path(env).expanduser()
    return Path('~/.cache/torch/hub/checkpoints/dinov2_vits14_pretrain.pth').expanduser()


class DinoV2Embedder:
    """DINOv2 ViT-S/14 CLS embedding of each item's masked crop; weights from disk only.

    :param weights: state dict path; default :func:`default_dinov2_path`.
    :raises CheckpointError: naming the expected path when the file is absent (never
        downloads).
    """

    def __init__(self, weights: str | Path | None = None, *, device: str = 'cpu',
                 input_size: int = 224):
        path = Path(weights).expanduser() if weights is not None else default_dinov2_path()
        if not path.is_file():
            raise CheckpointError(
                f'DINOv2 weights not found at {path}; place dinov2_vits14_pretrain.pth there '
                f'or set {DINOV2_ENV} to its path (weights are never downloaded)')
        import torch  # optional: only the DINOv2 embedder needs torch; stage 1 runs without it

        from forest_model.stage1.dinov2 import vit_small_14  # optional: imports torch

        self._torch = torch
        self.device = torch.device(device)
        self.input_size = int(input_size)
        state = torch.load(path, map_location='cpu', weights_only=True)
        self.model = vit_small_14()
        try:
            self.model.load_state_dict(state)
        except RuntimeError as exc:
            raise CheckpointError(f'{path}: not a DINOv2 ViT-S/14 state dict ({exc})') from exc
        self.model.eval().to(self.device)

    def embed(self, rgb: np.ndarray, masks: np.ndarray) -> np.ndarray:
        torch = self._torch
        if masks.shape[0] == 0:
            return np.zeros((0, self.model.embed_dim), dtype=np.float32)
        s = self.input_size
        mean = np.array([0.485, 0.456, 0.406], np.float32) * 255
        std = np.array([0.229, 0.224, 0.225], np.float32) * 255
        crops = np.zeros((masks.shape[0], s, s, 3), dtype=np.float32)
        for k, mask in enumerate(masks):
            box = _crop(mask)
            if box is None:
                continue
            crop = np.where(mask[box][..., None], rgb[box], mean.astype(np.uint8))
            crops[k] = cv2.resize(crop, (s, s), interpolation=cv2.INTER_LINEAR)
        x = torch.from_numpy((crops - mean) / std).permute(0, 3, 1, 2)  # (N, 3, s, s)
        with torch.no_grad():
            feats = self.model(x.to(self.device))  # (N, 384)
        return _l2(feats.cpu().numpy())


#: Names accepted by make_embedder (and the --embedder flag).
EMBEDDERS = ('opencv', 'dinov2')


def make_embedder(name: str = 'opencv') -> Embedder:
    """Build an embedder by name: 'opencv' (default) or 'dinov2' (local weights only)."""
    if name == 'opencv':
        return OpenCVDescriptor()
    if name == 'dinov2':
        return DinoV2Embedder()
    raise ConfigError(f'embedder: expected one of {EMBEDDERS}, got {name!r}')
