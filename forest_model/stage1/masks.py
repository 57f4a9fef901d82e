# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Instance masks: from label maps, from a pluggable segmenter, and resized to the model grid."""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import cv2
import numpy as np

from forest_model.errors import InvalidInputError

__all__ = [
    'MaskSource',
    'label_ids',
    'labels_or_segment',
    'mask_boxes',
    'masks_from_labels',
    'resize_masks',
]


@runtime_checkable
class MaskSource(Protocol):
    """A segmenter: RGB image -> instance label map.

    Any callable with this signature works, for example::

        class MaskDinoSegmenter:
            def __call__(self, rgb: np.ndarray) -> np.ndarray:
                # rgb: (H, W, 3) uint8 -> (H, W) uint16, 0 = background, 1..N = instances
                ...
    """

    def __call__(self, rgb: np.ndarray) -> np.ndarray: ...


def label_ids(labels: np.ndarray) -> np.ndarray:
    """Return the sorted non-zero label ids present in a label map, int64 (N,)."""
    counts = np.bincount(np.asarray(labels).ravel())
    counts[:1] = 0
    return np.flatnonzero(counts).astype(np.int64)


def masks_from_labels(labels: np.ndarray, ids: np.ndarray | None = None) -> np.ndarray:
    """Split an (H, W) label map into (N, H, W) bool masks, in sorted label-id order.

    :param ids: label_ids(labels) when already known.
    """
    labels = np.asarray(labels)
    if labels.ndim != 2:
        raise InvalidInputError(f'labels: expected an (H, W) label map, got shape {labels.shape}')
    ids = label_ids(labels) if ids is None else ids
    return labels[None, :, :] == ids[:, None, None]  # (N, H, W)


def labels_or_segment(rgb: np.ndarray, labels: np.ndarray | None, segmenter: MaskSource | None,
                   field: str) -> np.ndarray:
    """Return the label map for an image: the given one, else the segmenter's.

    :param field: name used in the error message ('pre_labels', 'post_labels').
    :raises InvalidInputError: when there is neither a label map nor a segmenter.
    """
    if labels is not None:
        return np.asarray(labels)
    if segmenter is None:
        raise InvalidInputError(
            f'{field}: the event has no instance masks and no segmenter is configured '
            '(record mask topics in the bag or pass a MaskSource)')
    out = np.asarray(segmenter(rgb))
    if out.shape != rgb.shape[:2]:
        raise InvalidInputError(
            f'{field}: segmenter returned shape {out.shape}, expected {rgb.shape[:2]}')
    return out


def resize_masks(masks: np.ndarray, resolution: int) -> np.ndarray:
    """Resize (N, H, W) bool masks to (N, R, R) bool on the grid covering the same extent.

    Area interpolation thresholded at 0.5, so small items keep their coverage; an item that
    would vanish keeps its single most-covered cell.
    """
    n = masks.shape[0]
    if n == 0:
        return np.zeros((0, resolution, resolution), dtype=bool)
    frac = np.empty((n, resolution, resolution), dtype=np.float32)
    planes = masks.astype(np.float32)  # (N, H, W)
    for k0 in range(0, n, 4):  # cv2 area resize takes up to 4 channels at once
        chans = cv2.merge(list(planes[k0:k0 + 4]))  # (H, W, <=4), cheaper than a transpose
        small = cv2.resize(chans, (resolution, resolution), interpolation=cv2.INTER_AREA)
        frac[k0:k0 + 4] = np.moveaxis(small.reshape(resolution, resolution, -1), -1, 0)
    out = frac >= 0.5  # (N, R, R) coverage threshold
    for k in np.flatnonzero(~out.reshape(n, -1).any(axis=1)):
        if frac[k].max() > 0:
            out[k].flat[int(np.argmax(frac[k]))] = True
    return out


def mask_boxes(masks: np.ndarray) -> np.ndarray:
    """Bounding boxes of (N, H, W) masks in normalized image coords, (N, 4) float64.

    Rows are [x1, y1, x2, y2] with pixel edges mapped to [0, 1]; an empty mask gives NaNs.
    """
    n, h, w = masks.shape
    out = np.full((n, 4), np.nan)
    rows = masks.any(axis=2)  # (N, H)
    cols = masks.any(axis=1)  # (N, W)
    for k in range(n):
        ys, xs = np.flatnonzero(rows[k]), np.flatnonzero(cols[k])
        if ys.size:
            out[k] = (xs[0] / w, ys[0] / h, (xs[-1] + 1) / w, (ys[-1] + 1) / h)
    return out
