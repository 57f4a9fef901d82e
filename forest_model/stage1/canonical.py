# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Slot-aligned states and the canonical new-item mask (centred, principal axis upright)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from forest_model.errors import InvalidInputError
from forest_model.types import ItemDimensions

__all__ = [
    'INDUCT_PX_PER_M',
    'INDUCT_THRESHOLD',
    'ITEM_SOURCES',
    'ITEM_VIEWS',
    'StationItem',
    'canonical_affine',
    'canonicalize_item',
    'canonicalize_rgb',
    'check_induct',
    'check_item_fits',
    'item_from_induct',
    'item_from_mask',
    'item_from_station',
    'face_from_top',
    'item_mask_from_induct',
    'segment_induct',
    'slot_states',
    'station_item_mask',
]

#: Below this eigenvalue ratio the principal axis is ill-defined (disc, square); the
#: minimum-area rectangle then fixes the orientation.
_ISOTROPY = 1.08


def slot_states(pre_masks: np.ndarray, post_masks: np.ndarray, post_of_pre: np.ndarray,
                new_post: int) -> tuple[np.ndarray, np.ndarray]:
    """Slot-aligned (S, R, R) pre and post states, S = N_pre + 1.

    Slot 0 is the new item (all False before), slot k >= 1 is pre item k - 1 (pre-stow label
    order) before and its matched post instance after.
    """
    n_pre, r = pre_masks.shape[0], pre_masks.shape[-1]
    pre_slots = np.zeros((n_pre + 1, r, r), dtype=bool)
    pre_slots[1:] = pre_masks
    order = np.concatenate([[new_post], np.asarray(post_of_pre, dtype=np.int64)])
    return pre_slots, post_masks[order].astype(bool)


def _angle_and_sign(xs: np.ndarray, ys: np.ndarray) -> tuple[float, float, float]:
    """Centroid and rotation (radians) that bring the principal axis upright."""
    cx, cy = xs.mean(), ys.mean()
    dx, dy = xs - cx, ys - cy
    cov = np.array([[np.mean(dx * dx), np.mean(dx * dy)], [np.mean(dx * dy), np.mean(dy * dy)]])
    evals, evecs = np.linalg.eigh(cov)  # ascending
    if evals[1] > _ISOTROPY * max(evals[0], 1e-9):
        major = evecs[:, 1]
        theta = np.arctan2(major[1], major[0])  # axis angle in image coords (y down)
    else:
        pts = np.stack([xs, ys], axis=1).astype(np.float32)
        (_, _), (w, h), deg = cv2.minAreaRect(pts)
        theta = np.deg2rad(deg) + (np.pi / 2 if h >= w else 0.0)
    rot = np.pi / 2 - theta  # rotate the axis onto +y
    c, s = np.cos(rot), np.sin(rot)
    # Resolve the 180 degree ambiguity: the heavier tail (third moment) goes down, then right.
    u = c * dx - s * dy
    v = s * dx + c * dy
    skew_v, skew_u = np.mean(v ** 3), np.mean(u ** 3)
    flip = skew_v < 0 if abs(skew_v) > 1e-3 * np.mean(v * v) ** 1.5 else skew_u < 0
    if flip:
        rot += np.pi
    return float(cx), float(cy), float(rot)


def canonical_affine(mask: np.ndarray, resolution: int) -> np.ndarray:
    """2x3 affine from mask pixel coords to an R x R canvas: centroid -> centre, axis upright.

    No scaling: one input pixel stays one canvas pixel.
    """
    ys, xs = np.nonzero(mask)
    if ys.size == 0:
        raise InvalidInputError('item mask: empty, cannot canonicalize')
    cx, cy, rot = _angle_and_sign(xs + 0.5, ys + 0.5)
    # A nearly axis-aligned item (the residual rotation moves no pixel by half a pixel) is
    # copied pixel for pixel: exact quarter turn, whole-pixel shift (centroid within half a
    # pixel of the centre). Resampling it half way between pixels would make the >= 0.5
    # threshold widen odd sizes by one pixel, or split a thin item into offset pieces.
    quarter = round(rot / (np.pi / 2))
    radius = np.sqrt(((xs + 0.5 - cx) ** 2 + (ys + 0.5 - cy) ** 2).max())
    snap = abs(rot - quarter * np.pi / 2) * radius <= 0.5
    if snap:
        rot = quarter * np.pi / 2
    c, s = np.cos(rot), np.sin(rot)
    if snap:
        c, s = float(np.round(c)), float(np.round(s))
    centre = resolution / 2.0
    # p' = Rot @ (p - centroid) + centre, in pixel-edge coordinates (cv2 uses pixel centres).
    rmat = np.array([[c, -s], [s, c]])
    shift = np.array([centre, centre]) - rmat @ np.array([cx, cy])
    shift = shift + rmat @ np.array([0.5, 0.5]) - 0.5
    if snap:
        shift = np.round(shift)
    return np.concatenate([rmat, shift[:, None]], axis=1).astype(np.float64)


def canonicalize_item(mask: np.ndarray, resolution: int | None = None) -> np.ndarray:
    """Canonical (R, R) bool item mask: centred on the canvas, principal axis upright.

    :param resolution: canvas side R; default the mask's own height (model grid masks).
    """
    mask = np.asarray(mask, dtype=bool)
    r = int(resolution or mask.shape[0])
    return _warp_mask(mask, canonical_affine(mask, r), r)


def _warp_mask(mask: np.ndarray, affine: np.ndarray, r: int) -> np.ndarray:
    warped = cv2.warpAffine(mask.astype(np.float32), affine, (r, r), flags=cv2.INTER_LINEAR,
                            borderValue=0.0)  # (R, R)
    return warped >= 0.5


def canonicalize_rgb(rgb: np.ndarray, mask: np.ndarray, resolution: int | None = None
                     ) -> np.ndarray:
    """The item's pixels moved by the same transform as canonicalize_item (zeros elsewhere)."""
    return _canonical_pair(rgb, mask, int(resolution or mask.shape[0]))[1]


def _canonical_pair(rgb: np.ndarray, mask: np.ndarray, r: int) -> tuple[np.ndarray, np.ndarray]:
    """canonicalize_item and canonicalize_rgb of one mask, with one affine."""
    mask = np.asarray(mask, dtype=bool)
    affine = canonical_affine(mask, r)
    warped = cv2.warpAffine(np.where(mask[..., None], rgb, 0).astype(np.uint8), affine, (r, r),
                            flags=cv2.INTER_LINEAR, borderValue=0)  # (R, R, 3)
    keep = _warp_mask(mask, affine, r)
    return keep, np.where(keep[..., None], warped, 0).astype(np.uint8)


#: Default item/tray colour distance (CIE Lab units) of the induct segmentation.
INDUCT_THRESHOLD = 40.0
#: Default induct camera scale of a cell, pixels per metre at the tray (a stage-1 setting:
#: a real cell sets its own; the simulator's base cell renders at this scale).
INDUCT_PX_PER_M = 400.0


def segment_induct(induct_rgb: np.ndarray, threshold: float = INDUCT_THRESHOLD) -> np.ndarray:
    """Segment the item from an induct image on a plain uniform tray: (H, W) bool.

    The tray colour is the median of the border pixels; the item is the largest connected
    region whose colour differs from it by more than ``threshold`` (Lab units).
    """
    if induct_rgb.ndim != 3 or induct_rgb.shape[2] != 3:
        raise InvalidInputError(f'induct_rgb: expected (H, W, 3), got {induct_rgb.shape}')
    lab = cv2.cvtColor(induct_rgb, cv2.COLOR_RGB2LAB).astype(np.float32)  # (H, W, 3)
    border = np.concatenate([lab[0], lab[-1], lab[:, 0], lab[:, -1]])
    dist = np.linalg.norm(lab - np.median(border, axis=0), axis=2)  # (H, W)
    fg = (dist > threshold).astype(np.uint8)
    fg = cv2.morphologyEx(fg, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
    n, comp, stats, _ = cv2.connectedComponentsWithStats(fg, connectivity=8)
    if n <= 1:
        raise InvalidInputError('induct_rgb: no item found on the tray background')
    best = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    item = (comp == best).astype(np.uint8)
    # Fill holes (item pixels that match the tray colour).
    contours, _ = cv2.findContours(item, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    cv2.drawContours(item, contours, -1, 1, thickness=cv2.FILLED)
    return item.astype(bool)


def _check_scales(induct_px_per_m: float, bin_width_m: float, bin_height_m: float) -> None:
    for name, value in (('induct_px_per_m', induct_px_per_m), ('bin_width_m', bin_width_m),
                        ('bin_height_m', bin_height_m)):
        if not (np.isfinite(value) and value > 0):
            raise InvalidInputError(f'{name}: must be a positive number, got {value}')


def _scaled_item(mask: np.ndarray, *, induct_px_per_m: float, bin_width_m: float,
                 bin_height_m: float, resolution: int) -> tuple[np.ndarray, tuple[int, int]]:
    """An induct-scale silhouette resized onto the bin's model grid: ((h, w) bool, (w, h))."""
    _check_scales(induct_px_per_m, bin_width_m, bin_height_m)
    if mask.ndim != 2 or not mask.any():
        raise InvalidInputError(f'item mask: expected a non-empty (H, W) mask, got {mask.shape}')
    h, w = mask.shape
    sx = resolution / (bin_width_m * induct_px_per_m)
    sy = resolution / (bin_height_m * induct_px_per_m)
    size = (max(1, int(round(w * sx))), max(1, int(round(h * sy))))
    small = cv2.resize(mask.astype(np.float32), size, interpolation=cv2.INTER_AREA) >= 0.5
    if not small.any():
        small = cv2.resize(mask.astype(np.uint8), size, interpolation=cv2.INTER_NEAREST) > 0
    if not small.any():
        raise InvalidInputError('item mask: item smaller than one model cell')
    return small, size


def item_from_mask(mask: np.ndarray, *, induct_px_per_m: float, bin_width_m: float,
                   bin_height_m: float, resolution: int) -> np.ndarray:
    """Canonical (R, R) bool mask of an item silhouette given at the induct image scale."""
    small, _ = _scaled_item(np.asarray(mask, dtype=bool), induct_px_per_m=induct_px_per_m,
                            bin_width_m=bin_width_m, bin_height_m=bin_height_m,
                            resolution=resolution)
    return canonicalize_item(small, resolution)


#: Plausibility of an induct image: at most this fraction of its border may differ from the
#: tray colour, and the item may cover at most this fraction of the image.
INDUCT_MAX_OFF_TRAY_BORDER = 0.25
INDUCT_MAX_ITEM_FRACTION = 0.9


def check_induct(induct_rgb: np.ndarray, threshold: float = INDUCT_THRESHOLD) -> np.ndarray:
    """Segment an induct image and check that it shows one plausible item on a tray.

    :returns: the (H, W) bool item mask (segment_induct).
    :raises InvalidInputError: not an (H, W, 3) image, no uniform tray at the border (noise,
        a wrong camera), no item, or an item that fills the image.
    """
    induct_rgb = np.asarray(induct_rgb)
    if induct_rgb.ndim != 3 or induct_rgb.shape[2] != 3 or induct_rgb.dtype != np.uint8:
        raise InvalidInputError(f'induct_image: expected (H, W, 3) uint8, got '
                                f'{induct_rgb.shape} {induct_rgb.dtype}')
    lab = cv2.cvtColor(induct_rgb, cv2.COLOR_RGB2LAB).astype(np.float32)       # (H, W, 3)
    border = np.concatenate([lab[0], lab[-1], lab[:, 0], lab[:, -1]])          # (B, 3)
    off_tray = float((np.linalg.norm(border - np.median(border, axis=0), axis=1)
                      > threshold).mean())
    if off_tray > INDUCT_MAX_OFF_TRAY_BORDER:
        raise InvalidInputError(f'induct_image: no uniform tray around the item ({off_tray:.0%} '
                                f'of the border differs from the tray colour, at most '
                                f'{INDUCT_MAX_OFF_TRAY_BORDER:.0%} expected)')
    mask = segment_induct(induct_rgb, threshold)
    if mask.mean() > INDUCT_MAX_ITEM_FRACTION:
        raise InvalidInputError(f'induct_image: the item covers {mask.mean():.0%} of the image '
                                f'(at most {INDUCT_MAX_ITEM_FRACTION:.0%}): no tray visible')
    return mask


def check_item_fits(mask: np.ndarray, px_per_m: float, bin_width_m: float,
                    bin_height_m: float, field: str) -> None:
    """Refuse an item (silhouette at induct scale) that fits the bin in no orientation."""
    ys, xs = np.nonzero(mask)
    if xs.size == 0:
        raise InvalidInputError(f'{field}: no item')
    w = (xs.max() - xs.min() + 1) / px_per_m
    h = (ys.max() - ys.min() + 1) / px_per_m
    if (w > bin_width_m or h > bin_height_m) and (h > bin_width_m or w > bin_height_m):
        raise InvalidInputError(f'{field}: item {w:.3f} x {h:.3f} m is larger than the bin '
                                f'({bin_width_m:.3f} x {bin_height_m:.3f} m)')


def item_from_induct(induct_rgb: np.ndarray, *, induct_px_per_m: float, bin_width_m: float,
                     bin_height_m: float, resolution: int, threshold: float = INDUCT_THRESHOLD
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Canonical (R, R) bool mask and (R, R, 3) uint8 RGB of the item in an induct image: the
    new item exactly as foresight_node, planner_node, plan-eval and stage 1 read it.

    The induct image is checked (check_induct: a plausible item on a uniform tray;
    check_item_fits: the item fits the bin in some orientation), segmented (``threshold``:
    the item/tray colour distance, Lab, of segment_induct), rescaled from
    ``induct_px_per_m`` pixels per metre to the bin's model grid (R cells across
    ``bin_width_m``, R down ``bin_height_m``) and canonicalized.

    :raises InvalidInputError: naming what is wrong with the image or the sizes.
    """
    _check_scales(induct_px_per_m, bin_width_m, bin_height_m)
    mask = check_induct(induct_rgb, threshold)
    check_item_fits(mask, induct_px_per_m, bin_width_m, bin_height_m, 'induct_image')
    return _item_pair(mask, induct_rgb, induct_px_per_m=induct_px_per_m,
                      bin_width_m=bin_width_m, bin_height_m=bin_height_m,
                      resolution=resolution)


def item_mask_from_induct(induct_rgb: np.ndarray, *, induct_px_per_m: float,
                          bin_width_m: float, bin_height_m: float, resolution: int,
                          threshold: float = INDUCT_THRESHOLD) -> np.ndarray:
    """The canonical (R, R) bool mask of item_from_induct (online, no post mask)."""
    mask, _ = item_from_induct(induct_rgb, induct_px_per_m=induct_px_per_m,
                               bin_width_m=bin_width_m, bin_height_m=bin_height_m,
                               resolution=resolution, threshold=threshold)
    return mask


#: Where the new item's canonical mask came from: the side camera's view of the face the bin
#: will see; the top view with its catalogue height (face_from_top); the top view alone.
ITEM_SOURCES = ('side', 'top+dimensions', 'top')
#: Stage1Config.item_views: what of the station is read beside the top view.
ITEM_VIEWS = ('side+dimensions', 'side', 'dimensions', 'top')


@dataclass(frozen=True)
class StationItem:
    """The new item as the induct station shows it: canonical (R, R) mask and (R, R, 3) RGB,
    the view it came from (ITEM_SOURCES) and why a better view was not used."""

    mask: np.ndarray
    rgb: np.ndarray
    source: str
    warnings: tuple[str, ...] = ()


def face_from_top(top_mask: np.ndarray, top_rgb: np.ndarray, edges_m: Sequence[float],
                  px_per_m: float) -> tuple[np.ndarray, np.ndarray]:
    """An estimate of the face the bin camera will see, from the top view and the catalogue
    edges: the top view's width (image x, the bin's width axis) by the catalogue edge that
    the top view does not show (of the three, the one left after the two closest to the top
    view's width and depth are matched to them).

    :returns: the (h, w) bool face (its bounding rectangle) and the top view's pixels
        resized to it, at the induct scale.
    """
    ys, xs = np.nonzero(top_mask)
    if xs.size == 0:
        raise InvalidInputError('induct_image: no item')
    x0, x1, y0, y1 = xs.min(), xs.max() + 1, ys.min(), ys.max() + 1
    seen = ((x1 - x0) / px_per_m, (y1 - y0) / px_per_m)                 # width, depth (m)
    edges = [float(e) for e in edges_m]
    # The assignment of two of the three edges to (width, depth) with the least relative
    # error leaves the height.
    best, height = np.inf, edges[0]
    for k in range(3):
        rest = [e for i, e in enumerate(edges) if i != k]
        for a, b in ((rest[0], rest[1]), (rest[1], rest[0])):
            err = abs(np.log(a / seen[0])) + abs(np.log(b / seen[1]))
            if err < best:
                best, height = err, edges[k]
    h_px = max(1, int(round(height * px_per_m)))
    face = np.ones((h_px, x1 - x0), dtype=bool)
    rgb = cv2.resize(np.ascontiguousarray(top_rgb[y0:y1, x0:x1]), (int(x1 - x0), h_px),
                     interpolation=cv2.INTER_AREA)
    return face, rgb


def item_from_station(induct_rgb: np.ndarray, *, side_rgb: np.ndarray | None = None,
                      dimensions: ItemDimensions | None = None, use_dimensions: bool = True,
                      induct_px_per_m: float, bin_width_m: float, bin_height_m: float,
                      resolution: int, threshold: float = INDUCT_THRESHOLD) -> StationItem:
    """The new item exactly as foresight_node, planner_node, plan-eval and stage 1 read it
    from the induct station: the side view when there is one and it shows an item; else,
    with catalogue edges (and ``use_dimensions``), the top view's face estimate
    (face_from_top); else the top view (item_from_induct). Both cameras share the induct
    scale ``induct_px_per_m``.

    A side view that shows no plausible item, or an item that fits the bin in no orientation,
    is passed over with a warning; the top view must be readable.

    :raises InvalidInputError: naming what is wrong with the top view or the sizes.
    """
    size = dict(induct_px_per_m=induct_px_per_m, bin_width_m=bin_width_m,
                bin_height_m=bin_height_m, resolution=resolution)
    warnings: list[str] = []
    if side_rgb is not None:
        try:
            mask = check_induct(side_rgb, threshold)
            check_item_fits(mask, induct_px_per_m, bin_width_m, bin_height_m,
                            'induct_side_image')
            return StationItem(*_item_pair(mask, side_rgb, **size), source='side')
        except InvalidInputError as exc:
            text = str(exc).split(': ', 1)[-1]   # its own field name goes: the side image's
            warnings.append(f'induct_side_image: {text}; the top view is used')
    _check_scales(induct_px_per_m, bin_width_m, bin_height_m)
    top = check_induct(induct_rgb, threshold)
    check_item_fits(top, induct_px_per_m, bin_width_m, bin_height_m, 'induct_image')
    if use_dimensions and dimensions is not None and dimensions.has_edges:
        face, rgb = face_from_top(top, np.asarray(induct_rgb), dimensions.edges_m,
                                  induct_px_per_m)
        try:
            check_item_fits(face, induct_px_per_m, bin_width_m, bin_height_m, 'dimensions')
            return StationItem(*_item_pair(face, rgb, **size), source='top+dimensions',
                               warnings=tuple(warnings))
        except InvalidInputError as exc:
            warnings.append(f'{exc}; the top view is used')
    return StationItem(*_item_pair(top, induct_rgb, **size), source='top',
                       warnings=tuple(warnings))


def _item_pair(mask: np.ndarray, rgb: np.ndarray, *, induct_px_per_m: float,
               bin_width_m: float, bin_height_m: float, resolution: int
               ) -> tuple[np.ndarray, np.ndarray]:
    small, size = _scaled_item(mask, induct_px_per_m=induct_px_per_m, bin_width_m=bin_width_m,
                               bin_height_m=bin_height_m, resolution=resolution)
    small_rgb = cv2.resize(np.asarray(rgb), size, interpolation=cv2.INTER_AREA)
    return _canonical_pair(small_rgb, small, int(resolution))


def station_item_mask(induct_rgb: np.ndarray, **kwargs: Any) -> np.ndarray:
    """The canonical (R, R) bool mask of item_from_station (online, no post mask)."""
    return item_from_station(induct_rgb, **kwargs).mask
