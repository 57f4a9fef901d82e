# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""The induct camera of a cell as command-line options (Stage1Config's induct fields), for
every command that runs stage 1 on bags: build-dataset, eval, paper-tables."""

from __future__ import annotations

import argparse

from forest_model.stage1.canonical import INDUCT_PX_PER_M, INDUCT_THRESHOLD

__all__ = ['add_induct_arguments']


def add_induct_arguments(parser: argparse.ArgumentParser) -> None:
    """--induct-px-per-m and --induct-threshold (Stage1Config.induct_px_per_m and
    .induct_threshold)."""
    parser.add_argument('--induct-px-per-m', type=float, metavar='PX',
                        help='induct camera scale in pixels per meter at the tray (default '
                             f"{INDUCT_PX_PER_M:g}, the default cell's and the simulator's "
                             "base world's); a real cell's induct camera sets its own")
    parser.add_argument('--induct-threshold', type=float, default=INDUCT_THRESHOLD,
                        metavar='LAB',
                        help='item/tray colour distance (CIE Lab) of the induct segmentation '
                             f'(default {INDUCT_THRESHOLD:g}; the tray colour is measured on '
                             'the image border)')
