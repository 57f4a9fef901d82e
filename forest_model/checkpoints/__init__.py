# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""The shipped checkpoints (cpu preset) and where to find them."""

from pathlib import Path

__all__ = ['CHECKPOINT_DIR', 'default_dlo_path', 'default_value_path',
           'default_world_model_path']

CHECKPOINT_DIR = Path(__file__).resolve().parent


def default_world_model_path() -> Path:
    """The shipped cpu FOREST-J world model."""
    return CHECKPOINT_DIR / 'forest_cpu_j.pt'


def default_dlo_path() -> Path:
    """The shipped DLO predictor."""
    return CHECKPOINT_DIR / 'dlo_cpu.pt'


def default_value_path() -> Path:
    """The shipped pod value head (the planner's objective 'value')."""
    return CHECKPOINT_DIR / 'pod_value.pt'
