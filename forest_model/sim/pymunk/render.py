# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""OpenCV rendering: frontal bin RGB, visible-instance label maps, induct images.

Induct simplification: the induct image shows the item's *side face* (the face the bin
camera sees, width x height) on a uniform tray of colour TRAY_RGB at INDUCT_PX_PER_M, so a
segmenter recovers the item's frontal shape and size by thresholding against the tray. A real
induct camera looks top-down at another face; we document this instead of faking depth.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from forest_model.sim.family import BASE, CellSetting
from forest_model.sim.opening import number_labels
from forest_model.sim.pymunk.catalogue import BinSpec, ItemSpec

__all__ = ['INDUCT_PX_PER_M', 'TRAY_RGB', 'item_texture', 'render_bin', 'render_induct']

INDUCT_PX_PER_M = BASE.induct_px_per_m
TRAY_RGB = BASE.tray_rgb


def item_texture(spec: ItemSpec, w_px: int, h_px: int) -> np.ndarray:
    """Procedural (h_px, w_px, 3) uint8 texture of an item's side face, from its tex_seed."""
    rng = np.random.default_rng(spec.tex_seed)
    w_px, h_px = max(w_px, 1), max(h_px, 1)
    base = np.array(spec.color, dtype=np.float32)
    tex = np.empty((h_px, w_px, 3), np.float32)
    tex[:] = base
    yy, xx = np.mgrid[0:h_px, 0:w_px].astype(np.float32)
    if spec.texture == 'stripes':
        period = rng.uniform(4, 14)
        theta = rng.uniform(0, math.pi)
        band = (np.sin((xx * math.cos(theta) + yy * math.sin(theta)) * 2 * math.pi / period) > 0)
        alt = rng.integers(20, 235, 3).astype(np.float32)
        tex[band] = 0.6 * base + 0.4 * alt
    elif spec.texture == 'checker':
        cell = int(rng.integers(4, 12))
        tex[((xx // cell + yy // cell) % 2).astype(bool)] *= 0.7
    elif spec.texture == 'noise':
        noise = rng.normal(0, 1, (max(h_px // 6, 2), max(w_px // 6, 2))).astype(np.float32)
        tex += 30 * cv2.resize(noise, (w_px, h_px), interpolation=cv2.INTER_CUBIC)[..., None]
    if spec.texture in ('label', 'stripes', 'plain') and w_px > 8 and h_px > 8:
        lw, lh = int(w_px * rng.uniform(0.3, 0.7)), int(h_px * rng.uniform(0.1, 0.3))
        x0, y0 = int(rng.integers(0, w_px - lw + 1)), int(rng.integers(0, h_px - lh + 1))
        tex[y0:y0 + lh, x0:x0 + lw] = (235, 235, 225)
        for k in range(1, 4):
            yl = y0 + k * lh // 4
            tex[yl:yl + 1, x0 + 2:x0 + lw - 2] = (30, 30, 30)
    # Edge shading so that touching items of similar colour remain separable.
    edge = np.minimum(np.minimum(xx, w_px - 1 - xx), np.minimum(yy, h_px - 1 - yy))
    tex *= (0.75 + 0.25 * np.clip(edge / 2.0, 0, 1))[..., None]
    return np.clip(tex, 0, 255).astype(np.uint8)


def _fabric(bin_spec: BinSpec, h: int, w: int, rng: np.random.Generator) -> np.ndarray:
    frng = np.random.default_rng(bin_spec.tex_seed)
    period = frng.uniform(3, 6)
    # Separable weave: the same float32 element-wise ops as on the full (h, w) grid.
    sx = np.sin(np.arange(w, dtype=np.float32) * 2 * math.pi / period)  # (w,)
    sy = np.sin(np.arange(h, dtype=np.float32) * 2 * math.pi / period)  # (h,)
    weave = 0.5 + 0.25 * (sx[None, :] + sy[:, None])  # (h, w)
    img = np.array(bin_spec.color, np.float32)[None, None] * (0.8 + 0.3 * weave[..., None])
    img += frng.normal(0, 2, (h, w, 1)).astype(np.float32)
    return img


def render_bin(bin_spec: BinSpec, pieces: list[tuple[int, ItemSpec, list]], height_px: int,
               rng: np.random.Generator, *, textures: dict | None = None,
               cell: CellSetting = BASE) -> tuple[np.ndarray, np.ndarray, dict[int, int]]:
    """Render the bin front.

    :param pieces: per item (uid, spec, [(x_cm, y_cm, angle, piece_w_cm, piece_h_cm,
        tex_x0_cm, tex_y0_cm), ...]) in physics coordinates (y up from the floor).
    :param rng: image-specific randomness: light, noise and the label numbering.
    :param cell: the bin camera (gain and gradient ranges, noise, blur, colour cast).
    :returns: rgb (H, W, 3) uint8, labels (H, W) uint16, uid -> label of visible items.
    """
    textures = {} if textures is None else textures
    W_cm, H_cm = bin_spec.width_m * 100, bin_spec.height_m * 100
    h = int(height_px)
    s = h / H_cm  # px per cm
    w = max(int(round(W_cm * s)), 1)
    fkey = ('fabric', h)
    if fkey not in textures:
        textures[fkey] = _fabric(bin_spec, h, w, rng)
    img = textures[fkey].copy()
    owner = np.zeros((h, w), np.intp)  # intp: bincount and take need no conversion
    for uid, spec, plist in pieces:
        key = (uid, h)
        if key not in textures:
            textures[key] = item_texture(spec, int(round(spec.width_m * 100 * s)),
                                         int(round(spec.height_m * 100 * s)))
        tex = textures[key]
        th, tw = tex.shape[:2]
        for x, y, ang, pw, ph, tx0, ty0 in plist:
            # texture pixel (u, v): u right, v down; local piece coords centred on the body.
            c, si = math.cos(ang), math.sin(ang)
            # Texture pixel (u, v) -> piece-local cm (lx, ly), y up, centred on the body:
            # lx = u / s + lx0, ly = -v / s + ly0; world (X, Y) = body + R(angle) @ (lx, ly);
            # image (col, row) = (X s - 0.5, (H_cm - Y) s - 0.5) in cv2 pixel-centre coords.
            m = np.zeros((2, 3))
            lx0, ly0 = 0.5 / s - tx0 - pw / 2, ph / 2 - (0.5 / s - ty0)
            # X = x + c*lx - si*ly ; Y = y + si*lx + c*ly ; lx = u/s + lx0 ; ly = -v/s + ly0
            m[0] = [c, si, (x + c * lx0 - si * ly0) * s - 0.5]
            m[1] = [-si, c, (H_cm - (y + si * lx0 + c * ly0)) * s - 0.5]
            u0, v0 = int(round(tx0 * s)), int(round(ty0 * s))
            u1 = min(tw, u0 + max(int(round(pw * s)), 1))
            v1 = min(th, v0 + max(int(round(ph * s)), 1))
            sub = tex[v0:v1, u0:u1]
            if sub.size == 0:
                continue
            mask = np.full(sub.shape[:2], 255, np.uint8)
            if spec.kind == 'round':
                mask = np.zeros(sub.shape[:2], np.uint8)
                cv2.ellipse(mask, (sub.shape[1] // 2, sub.shape[0] // 2),
                            (sub.shape[1] // 2, sub.shape[0] // 2), 0, 0, 360, 255, -1)
            m_sub = m.copy()
            m_sub[:, 2] += m[:, :2] @ np.array([u0, v0], float)
            corners = np.array([[0, 0], [sub.shape[1], 0], [0, sub.shape[0]],
                                [sub.shape[1], sub.shape[0]]], float) @ m_sub[:, :2].T
            corners += m_sub[:, 2]
            c0, r0 = np.maximum(np.floor(corners.min(axis=0)).astype(int) - 1, 0)
            c1, r1 = np.minimum(np.ceil(corners.max(axis=0)).astype(int) + 2, (w, h))
            if c1 <= c0 or r1 <= r0:
                continue
            m_sub[:, 2] -= (c0, r0)  # warp into the piece's bounding box only
            size = (int(c1 - c0), int(r1 - r0))
            warped = cv2.warpAffine(sub, m_sub, size, flags=cv2.INTER_LINEAR)
            wmask = cv2.warpAffine(mask, m_sub, size, flags=cv2.INTER_NEAREST) > 127
            np.copyto(img[r0:r1, c0:c1], warped, where=wmask[..., None])
            np.copyto(owner[r0:r1, c0:c1], uid, where=wmask)
    # Light: global gain, a horizontal gradient, sensor noise.
    gain = rng.uniform(*cell.gain) * (1 + rng.uniform(-cell.gradient, cell.gradient)
                                      * np.linspace(-1, 1, w))
    lit = img.astype(np.float64)  # (H, W, 3)
    if cell.blur_sigma > 0:
        lit = cv2.GaussianBlur(lit, (0, 0), cell.blur_sigma * h / 256.0)
    lit *= gain[None, :, None]
    if cell.colour_cast != BASE.colour_cast:
        lit *= np.asarray(cell.colour_cast)[None, None, :]
    lit += rng.normal(0, cell.noise_sigma, img.shape)
    rgb = np.clip(lit, 0, 255, out=lit).astype(np.uint8)
    labels, label_of = number_labels(owner, rng)
    return rgb, labels, label_of


def render_induct(spec: ItemSpec, rng: np.random.Generator, cell: CellSetting = BASE
                  ) -> np.ndarray:
    """Side face of the item on the cell's uniform tray at its induct scale (base: a green
    tray, INDUCT_PX_PER_M pixels per meter)."""
    w_px = max(int(round(spec.width_m * cell.induct_px_per_m)), 1)
    h_px = max(int(round(spec.height_m * cell.induct_px_per_m)), 1)
    margin = 12
    img = np.empty((h_px + 2 * margin, w_px + 2 * margin, 3), np.uint8)
    img[:] = cell.tray_rgb
    tex = item_texture(spec, w_px, h_px)
    roi = img[margin:margin + h_px, margin:margin + w_px]
    if spec.kind == 'round':
        mask = np.zeros((h_px, w_px), np.uint8)
        cv2.ellipse(mask, (w_px // 2, h_px // 2), (w_px // 2, h_px // 2), 0, 0, 360, 255, -1)
        roi[mask > 0] = tex[mask > 0]
    else:
        roi[:] = tex
    noisy = img.astype(np.float32) + rng.normal(0, cell.induct_noise, img.shape)
    return np.clip(noisy, 0, 255).astype(np.uint8)
