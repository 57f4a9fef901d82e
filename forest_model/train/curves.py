# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Training-curve figures (PNG) from a run's history."""

from __future__ import annotations

from collections.abc import Sequence
import os

from matplotlib.figure import Figure
import numpy as np

__all__ = ['save_curves']


def _subplots(*grid: int, figsize: tuple[float, float], **kwargs):
    """A figure and its axes without pyplot's global state (freed with the figure object)."""
    fig = Figure(figsize=figsize)
    return fig, fig.subplots(*grid, **kwargs)


def save_curves(path: str | os.PathLike, loss: Sequence[Sequence[float]],
                evals: Sequence[Sequence[float]] = (), *, title: str = '',
                baseline: float | None = None,
                labels: tuple[str, str, str] = ('held-out N-IoU', 'held-out O-IoU',
                                                'copy-paste+gravity N-IoU')) -> None:
    """Loss (log scale, with a running mean) and, when given, two held-out figures by step
    (default N-IoU and O-IoU) with a baseline line."""
    steps = np.array([s for s, _ in loss], dtype=float)
    values = np.array([v for _, v in loss], dtype=float)
    cols = 2 if evals else 1
    fig, axes = _subplots(1, cols, figsize=(5 * cols, 3.6), squeeze=False)
    ax = axes[0, 0]
    ax.plot(steps, values, lw=0.6, alpha=0.4, label='loss')
    k = max(1, len(values) // 30)
    if len(values) > k:
        smooth = np.convolve(values, np.ones(k) / k, mode='valid')
        ax.plot(steps[k - 1:], smooth, lw=1.5, label=f'running mean ({k})')
    ax.set_yscale('log')
    ax.set_xlabel('step')
    ax.set_ylabel('training loss')
    ax.legend()
    if evals:
        ax = axes[0, 1]
        e = np.array(evals, dtype=float)
        ax.plot(e[:, 0], e[:, 1], 'o-', label=labels[0])
        ax.plot(e[:, 0], e[:, 2], 's-', label=labels[1])
        if baseline is not None and np.isfinite(baseline):
            ax.axhline(baseline, ls='--', c='gray', label=labels[2])
        ax.set_ylim(0, 1)
        ax.set_xlabel('step')
        ax.legend()
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
