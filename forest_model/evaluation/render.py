# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Building blocks of the reports: markdown number cells, figures without pyplot's global
state, instance masks in colour."""

from __future__ import annotations

from collections.abc import Sequence
import math

from matplotlib.figure import Figure
import numpy as np

__all__ = ['PALETTE', 'cell', 'colorize_slots', 'image_row', 'subplots']

#: slot k's colour is PALETTE[k % len(PALETTE)]; slot 0 (the new item) red.
PALETTE = np.array([[230, 40, 40], [40, 170, 80], [60, 110, 220], [240, 180, 30],
                    [160, 70, 200], [30, 190, 190], [250, 120, 170], [130, 130, 40],
                    [120, 200, 120], [90, 60, 30], [200, 120, 60], [100, 100, 180]],
                   dtype=np.uint8)


def cell(v: object, digits: int = 4) -> str:
    """A number as a markdown table cell: fixed digits, '-' for None, NaN and inf."""
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return '-'
    return f'{v:.{digits}f}'


def subplots(*grid: int, figsize: tuple[float, float], **kwargs: object) -> tuple:
    """A figure and its axes without pyplot's global state (freed with the figure object)."""
    fig = Figure(figsize=figsize)
    return fig, fig.subplots(*grid, **kwargs)


def colorize_slots(slots: np.ndarray) -> np.ndarray:
    """(S, R, R) bool -> (R, R, 3) uint8: new item (slot 0) red on top, others by slot."""
    r = slots.shape[-1]
    img = np.full((r, r, 3), 20, dtype=np.uint8)
    for k in range(slots.shape[0] - 1, -1, -1):
        img[slots[k]] = PALETTE[k % len(PALETTE)]
    return img


def image_row(axes: Sequence, images: Sequence[np.ndarray], titles: Sequence[str] | None,
              *, fontsize: int = 9) -> None:
    """Show one image per axis of a figure row, without ticks; titles over them if given."""
    for k, img in enumerate(images):
        ax = axes[k]
        ax.imshow(img, interpolation='nearest')
        ax.set_xticks([])
        ax.set_yticks([])
        if titles is not None:
            ax.set_title(titles[k], fontsize=fontsize)
