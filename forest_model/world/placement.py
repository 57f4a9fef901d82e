# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""The learned placement prior: a small pixel-level U-Net that predicts where the new item
ends up, used as the new item's slot prior instead of copy-paste + gravity.

The DiT reads the slot prior of each post-stow slot and diffuses the residual to it
(world/prior.py): the nearer the prior is to the outcome, the less the coarse latent tokens
(4 per slot at the cpu preset, each 32 x 32 pixels) must move the item. Copy-paste + gravity
puts the item at the centre of its placement box; the U-Net sees the same inputs at pixel
level (the pre-existing items, the canonical item, the boxes, copy-paste with and without
gravity) and learns from the training stows where the item really rests, e.g. packed against
a neighbour or tipped onto it. It predicts the new item only; the pre-existing items' priors
stay their pre-stow masks (docs/experiments/2026-12-15-learned-placement-prior.md).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

import cv2
import numpy as np
import torch
from torch import nn
import torch.nn.functional as F

from forest_model.errors import ConfigError
from forest_model.geometry import copy_paste, copy_paste_gravity
from forest_model.world.checkpoint import float_state
from forest_model.world.vae import layout_of

__all__ = ['FEATURES', 'PlacementConfig', 'PlacementNet', 'placement_features',
           'placement_from_dict', 'placement_mask',
           'placement_probabilities', 'placement_to_dict', 'predict_placements',
           'project_to_item']

#: input planes of the network, in order (two coordinate planes are added inside it).
FEATURES = ('pre-existing items', 'copy-paste + gravity', 'copy-paste', 'placement box',
            'sweep box', 'sweep mode', 'canonical item')


@dataclass(frozen=True)
class PlacementConfig:
    """The U-Net's sizes: conv widths at R, R/2, R/4, R/8 (a bottleneck block at R/8)."""

    resolution: int = 64
    widths: tuple[int, int, int, int] = (16, 32, 64, 96)
    groups: int = 4
    #: return the item's own shape (the pasted canonical item, upright or turned a quarter)
    #: at the translation that best covers the U-Net's probabilities, instead of the U-Net's
    #: thresholded mask, which hedges over where the item may land by being ~20 % too wide
    #: (predict_placements). Networks stored without the field load with False.
    project: bool = True

    def __post_init__(self):
        if self.resolution % 8:
            raise ConfigError(f'placement resolution: must be a multiple of 8, got '
                              f'{self.resolution}')
        if len(self.widths) != 4 or any(w % self.groups for w in self.widths):
            raise ConfigError(f'placement widths: four multiples of groups={self.groups}, got '
                              f'{self.widths}')

    def to_dict(self) -> dict[str, Any]:
        out = asdict(self)
        out['widths'] = list(self.widths)
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> PlacementConfig:
        data = dict(data)
        data['widths'] = tuple(int(w) for w in data.get('widths', cls.widths))
        data.setdefault('project', False)           # networks from before the field
        return cls(**data)


def _box_plane(box: Sequence[float], resolution: int) -> np.ndarray:
    """(R, R) float32: 1 on every pixel the normalized box touches."""
    plane = np.zeros((resolution, resolution), np.float32)
    x1, y1, x2, y2 = (float(v) for v in box)
    c1, c2 = max(int(np.floor(x1 * resolution)), 0), int(np.ceil(x2 * resolution))
    r1, r2 = max(int(np.floor(y1 * resolution)), 0), int(np.ceil(y2 * resolution))
    plane[r1:r2, c1:c2] = 1.0
    return plane


def placement_features(pre_slots: np.ndarray, item: np.ndarray, intent: np.ndarray
                       ) -> np.ndarray:
    """(len(FEATURES), R, R) float32 input planes of one stow.

    :param pre_slots: (S, R, R) bool pre-stow slots (slot 0 empty).
    :param item: (R, R) bool canonical new-item mask.
    :param intent: (9,) StowIntent.as_vector().
    """
    pre_slots = np.asarray(pre_slots, dtype=bool)
    intent = np.asarray(intent, dtype=np.float64)
    res = pre_slots.shape[1]
    sweep = bool(intent[0] >= 0.5)
    occupied = pre_slots[1:].any(axis=0) if len(pre_slots) > 1 else np.zeros((res, res), bool)
    planes = [occupied, copy_paste_gravity(pre_slots, item, intent)[0],
              copy_paste(pre_slots, item, intent)[0], _box_plane(intent[1:5], res),
              _box_plane(intent[5:9], res) if sweep else np.zeros((res, res)),
              np.full((res, res), float(sweep)), np.asarray(item, dtype=bool)]
    return np.stack([np.asarray(p, dtype=np.float32) for p in planes])


def _block(c_in: int, c_out: int, groups: int) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(c_in, c_out, 3, padding=1), nn.GroupNorm(groups, c_out),
                         nn.SiLU(), nn.Conv2d(c_out, c_out, 3, padding=1),
                         nn.GroupNorm(groups, c_out), nn.SiLU())


class PlacementNet(nn.Module):
    """U-Net: (B, len(FEATURES), R, R) planes -> (B, R, R) logits of the new item's mask."""

    def __init__(self, config: PlacementConfig = PlacementConfig()):
        super().__init__()
        self.config = config
        w, g = config.widths, config.groups
        c = len(FEATURES) + 2                                     # + x and y coordinates
        self.down = nn.ModuleList()
        for width in w:
            self.down.append(_block(c, width, g))
            c = width
        self.mid = _block(c, c, g)
        self.up = nn.ModuleList()
        for width, skip in zip(reversed((w[0],) + tuple(w[:-1])), reversed(w)):
            self.up.append(_block(c + skip, width, g))
            c = width
        self.head = nn.Conv2d(c, 1, 1)
        self.to(memory_format=torch.channels_last)  # as MaskVAE: faster CPU convolutions

    def forward(self, planes: torch.Tensor) -> torch.Tensor:
        b, _, r, _ = planes.shape
        axis = torch.linspace(-1.0, 1.0, r, device=planes.device, dtype=planes.dtype)
        yy, xx = torch.meshgrid(axis, axis, indexing='ij')
        x = torch.cat([planes, xx.expand(b, 1, r, r), yy.expand(b, 1, r, r)], dim=1)
        x = x.contiguous(memory_format=layout_of(self.down[0][0]))
        skips = []
        for i, block in enumerate(self.down):
            x = block(x)
            skips.append(x)
            if i < len(self.down) - 1:
                x = F.max_pool2d(x, 2)
        x = self.mid(x)
        for block in self.up:
            skip = skips.pop()
            if x.shape[-1] != skip.shape[-1]:
                x = F.interpolate(x, size=skip.shape[-2:], mode='nearest')
            x = block(torch.cat([x, skip], dim=1))
        return self.head(x)[:, 0].contiguous()


def project_to_item(prob: np.ndarray, item: np.ndarray) -> np.ndarray | None:
    """(R, R) bool: the item's mask (its bounding-box crop, upright or turned a quarter) at
    the whole-pixel translation inside the grid that maximizes sum(prob - 0.5) over its
    pixels; None when the item is empty or fits the grid in neither orientation.

    :param prob: (R, R) occupancy probabilities of the new item.
    :param item: (R, R) bool, the item at bin pixel scale anywhere on the grid.
    """
    ys, xs = np.nonzero(item)
    if ys.size == 0:
        return None
    crop = np.asarray(item[ys.min():ys.max() + 1, xs.min():xs.max() + 1], dtype=np.float32)
    score_map = (np.asarray(prob, dtype=np.float32) - 0.5)
    best, out = -np.inf, None
    for tmpl in (crop, np.ascontiguousarray(np.rot90(crop))):
        if tmpl.shape[0] > prob.shape[0] or tmpl.shape[1] > prob.shape[1]:
            continue
        score = cv2.matchTemplate(score_map, tmpl, cv2.TM_CCORR)     # (R-h+1, R-w+1)
        _, top, _, (x, y) = cv2.minMaxLoc(score)
        if top > best:
            best = top
            out = np.zeros(prob.shape, dtype=bool)
            out[y:y + tmpl.shape[0], x:x + tmpl.shape[1]] = tmpl > 0.5
    return out


@torch.no_grad()
def placement_probabilities(net: PlacementNet, stows: Sequence[tuple[np.ndarray, np.ndarray,
                                                                     np.ndarray]],
                            chunk: int = 64) -> list[tuple[np.ndarray, np.ndarray]]:
    """The learned new-item prior of each (pre_slots, item, intent) with the U-Net's
    probabilities it came from: [((R, R) bool prior, (R, R) float32 probabilities)].

    The prior: with config.project the item's own shape where the U-Net's probabilities put
    it (project_to_item), else the U-Net's mask at probability 0.5; copy-paste + gravity's
    placement where that is empty (an item is always somewhere)."""
    net.eval()
    device = next(net.parameters()).device
    out: list[tuple[np.ndarray, np.ndarray]] = []
    for start in range(0, len(stows), chunk):
        part = stows[start:start + chunk]
        planes = torch.from_numpy(np.stack([placement_features(*s) for s in part]))
        probs = torch.sigmoid(net(planes.to(device))).float().cpu().numpy()
        out += [(placement_mask(prob, plane[1] > 0.5, net.config.project), prob)
                for plane, prob in zip(planes.numpy(), probs)]
    return out


def predict_placements(net: PlacementNet, stows: Sequence[tuple[np.ndarray, np.ndarray,
                                                                 np.ndarray]],
                       chunk: int = 64) -> list[np.ndarray]:
    """The learned new-item prior of each (pre_slots, item, intent): (R, R) bool (the masks
    of placement_probabilities)."""
    return [mask for mask, _ in placement_probabilities(net, stows, chunk)]


def placement_mask(prob: np.ndarray, cp_gravity: np.ndarray, project: bool) -> np.ndarray:
    """One stow's prior from the U-Net's (R, R) probabilities (predict_placements): the
    mask at 0.5, projected onto the item's shape with project, copy-paste + gravity's
    placement (which also gives the item's shape) where that is empty."""
    mask = prob > 0.5
    if project and mask.any():
        mask = project_to_item(prob, cp_gravity)
    return mask if mask is not None and mask.any() else np.asarray(cp_gravity, dtype=bool)


def placement_from_dict(data: dict[str, Any]) -> PlacementNet:
    """The placement network of a checkpoint's 'placement' entry ({'config', 'state'})."""
    net = PlacementNet(PlacementConfig.from_dict(data['config']))
    net.load_state_dict(float_state(data['state']))
    return net.eval()


def placement_to_dict(net: PlacementNet) -> dict[str, Any]:
    """The 'placement' entry of a checkpoint (float32 weights: 2.4 MB at the cpu preset)."""
    return {'config': net.config.to_dict(),
            'state': {k: v.detach().cpu().clone() for k, v in net.state_dict().items()}}
