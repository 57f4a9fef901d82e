# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""The shipped checkpoints (cpu preset) and where to find them: the default model and the
pymunk model it was fine-tuned from (forest_cpu_j.pt, dlo_cpu.pt)."""

from pathlib import Path

__all__ = ['CHECKPOINT_DIR', 'default_dlo_path', 'default_value_path',
           'default_world_model_path']

CHECKPOINT_DIR = Path(__file__).resolve().parent


def default_world_model_path() -> Path:
    """The default world model: cpu FOREST-J fine-tuned on both stow worlds (the recipe
    both-worlds, from forest_cpu_j.pt, the pymunk model beside it)."""
    return CHECKPOINT_DIR / 'forest_both-worlds_j.pt'


def default_dlo_path() -> Path:
    """The default DLO predictor (the recipe both-worlds', from dlo_cpu.pt)."""
    return CHECKPOINT_DIR / 'dlo_both-worlds.pt'


def default_value_path() -> Path:
    """The shipped pod value head (the planner's objective 'value')."""
    return CHECKPOINT_DIR / 'pod_value.pt'
