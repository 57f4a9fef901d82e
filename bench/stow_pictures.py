# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""A picture sequence of stows from a bag: pre-stow image and masks, post-stow image and
masks, the induct view, one row per stow (the first direct and sweep inserts, successful or
failed, of the bag's first bins).

  .venv/bin/python bench/stow_pictures.py --bag bags/sample_bullet --out PNG [--stows 6]
"""

from __future__ import annotations

import argparse

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from forest_model.bag import iter_events  # noqa: E402


def _colour_labels(labels: np.ndarray, highlight: int = 0) -> np.ndarray:
    """(H, W) uint16 -> (H, W, 3) uint8, one colour per label; ``highlight`` drawn white."""
    pal = np.random.default_rng(3).integers(40, 230, (int(labels.max()) + 1, 3)).astype(np.uint8)
    pal[0] = 0
    if highlight:
        pal[highlight] = 255
    return pal[labels]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--bag', required=True)
    ap.add_argument('--out', required=True, help='PNG to write')
    ap.add_argument('--stows', type=int, default=6)
    args = ap.parse_args()
    chosen, modes = [], {0: 0, 1: 0, 'failed': 0}
    for ev in iter_events(args.bag):
        key = 'failed' if not ev.success else int(ev.intent.mode)
        quota = 1 if key == 'failed' else (args.stows - 1) // 2 + (key == 0)
        if modes[key] < quota:
            modes[key] += 1
            chosen.append(ev)
        if len(chosen) >= args.stows:
            break
    cols = ('pre-stow image', 'pre-stow masks', 'post-stow image',
            'post-stow masks (new item white)', 'induct view (top-down)')
    fig, axes = plt.subplots(len(chosen), 5, figsize=(13, 2.3 * len(chosen)),
                             gridspec_kw={'width_ratios': [1.3, 1.3, 1.3, 1.3, 0.8]})
    axes = np.atleast_2d(axes)
    for r, ev in enumerate(chosen):
        new = ev.ground_truth.new_item_post_label if ev.ground_truth else 0
        mode = 'direct' if int(ev.intent.mode) == 0 else 'sweep'
        outcome = 'ok' if ev.success else 'FAILED'
        panels = (ev.pre_rgb, _colour_labels(ev.pre_labels), ev.post_rgb,
                  _colour_labels(ev.post_labels, new), ev.induct_rgb)
        for c, img in enumerate(panels):
            ax = axes[r, c]
            ax.imshow(img, interpolation='nearest')
            ax.set_xticks([])
            ax.set_yticks([])
            if r == 0:
                ax.set_title(cols[c], fontsize=9)
        axes[r, 0].set_ylabel(f'{ev.stow_id.removeprefix("stow-")}\n{mode}, {outcome}',
                              fontsize=8)
        # The intent's placement box (and sweep box) on the pre-stow image.
        h, w = ev.pre_rgb.shape[:2]
        for box, colour in ((ev.intent.placement_box, 'yellow'), (ev.intent.sweep_box, 'cyan')):
            if box is None or int(ev.intent.mode) == 0 and colour == 'cyan':
                continue
            x1, y1, x2, y2 = box
            axes[r, 0].add_patch(plt.Rectangle((x1 * w - 0.5, y1 * h - 0.5), (x2 - x1) * w,
                                               (y2 - y1) * h, fill=False, ec=colour, lw=1))
    fig.suptitle(f'{args.bag}: stows (yellow: placement box, cyan: sweep box)', fontsize=10)
    fig.tight_layout()
    fig.savefig(args.out, dpi=110)
    print(f'wrote {args.out} ({len(chosen)} stows)')


if __name__ == '__main__':
    main()
