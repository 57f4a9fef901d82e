# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""The stow world simulator: a frontal-plane fabric bin on pymunk, rendered with OpenCV."""

from forest_model.sim.catalogue import BinSpec, ItemSpec, sample_bin, sample_item
from forest_model.sim.generate import (
                                       PHENOMENA,
                                       SimConfig,
                                       branch_outcomes,
                                       generate_events,
                                       phenomenon_rates,
                                       simulate_bin,
)
from forest_model.sim.planner import plan_intent
from forest_model.sim.render import INDUCT_PX_PER_M, TRAY_RGB
from forest_model.sim.world import PhysicsConfig, StowOutcome, StowWorld

__all__ = [
    'BinSpec',
    'INDUCT_PX_PER_M',
    'ItemSpec',
    'PHENOMENA',
    'SimConfig',
    'StowOutcome',
    'StowWorld',
    'TRAY_RGB',
    'PhysicsConfig',
    'branch_outcomes',
    'generate_events',
    'phenomenon_rates',
    'plan_intent',
    'sample_bin',
    'sample_item',
    'simulate_bin',
]
