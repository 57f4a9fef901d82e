# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""What an item's material looks like: one procedural texture per material, tinted by the
item's colour in the renderer (cardboard speckle with a tape strip, glossy highlights,
rubber grip dots, fabric weave), and the bin's fabric."""

from __future__ import annotations

import math

import numpy as np

__all__ = ['MATERIAL_TEXTURES', 'fabric_texture', 'material_texture']

MATERIAL_TEXTURES = ('cardboard', 'glossy', 'rubber', 'fabric')
_SIZE = 128


def material_texture(material: str) -> np.ndarray:
    """(128, 128, 3) uint8 grey-level pattern of a material (multiplied by the item colour)."""
    rng = np.random.default_rng(MATERIAL_TEXTURES.index(material) + 11)
    yy, xx = np.mgrid[0:_SIZE, 0:_SIZE].astype(np.float32)
    if material == 'cardboard':
        tex = 0.88 + 0.08 * rng.standard_normal((_SIZE, _SIZE)).astype(np.float32)
        tex[52:76] = 0.98 + 0.02 * np.sin(xx[52:76] * 0.9)  # packing tape across
        tex[20:40, 70:116] = 1.0                              # a white label ...
        for row in (25, 30, 35):
            tex[row, 74:112] = 0.25                           # ... with printed lines
    elif material == 'glossy':
        band = np.sin((xx + yy) * 2 * math.pi / 40.0)
        tex = 0.8 + 0.2 * (band > 0.85) + 0.08 * np.sin(xx * 2 * math.pi / 128.0)
    elif material == 'rubber':
        dots = ((xx % 12 - 6) ** 2 + (yy % 12 - 6) ** 2) < 7
        tex = np.where(dots, 1.0, 0.7).astype(np.float32)
    else:  # fabric: weave
        weave = np.sin(xx * 2 * math.pi / 6.0) * np.sin(yy * 2 * math.pi / 6.0)
        tex = 0.85 + 0.12 * weave
    tex = np.clip(tex, 0.0, 1.0)
    return np.repeat((tex * 255).astype(np.uint8)[..., None], 3, axis=2)


def fabric_texture(seed: int) -> np.ndarray:
    """(128, 128, 3) uint8 weave of the bin's fabric walls (multiplied by the bin colour)."""
    rng = np.random.default_rng(seed)
    period = float(rng.uniform(5, 9))
    yy, xx = np.mgrid[0:_SIZE, 0:_SIZE].astype(np.float32)
    weave = 0.5 + 0.25 * (np.sin(xx * 2 * math.pi / period) + np.sin(yy * 2 * math.pi / period))
    tex = 0.8 + 0.2 * weave + 0.03 * rng.standard_normal((_SIZE, _SIZE))
    return np.repeat((np.clip(tex, 0, 1) * 255).astype(np.uint8)[..., None], 3, axis=2)
