# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""The induct camera of a cell as command-line options (Stage1Config's induct settings), for
every command that runs stage 1 on bags: build-dataset, eval, paper-tables."""

from __future__ import annotations

import argparse

from forest_model.settings import add_arguments
from forest_model.stage1.build import Stage1Config

__all__ = ['INDUCT_SETTINGS', 'add_induct_arguments']

#: the Stage1Config settings of a cell's induct camera.
INDUCT_SETTINGS = ('induct_px_per_m', 'induct_threshold', 'item_views')


def add_induct_arguments(parser: argparse.ArgumentParser) -> None:
    """--induct-px-per-m, --induct-threshold and --item-views (Stage1Config)."""
    add_arguments(parser, Stage1Config, INDUCT_SETTINGS)
