# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""The stow world simulator: engines side by side (``pymunk/``: a frontal-plane fabric bin
in 2D; ``bullet/``: a 3D stow cell seen through perspective cameras) sharing the generation
loop, the world families, the planner and the bag schema."""

from forest_model.sim.engines import ENGINE_FAMILIES, engine, families_of
from forest_model.sim.generate import (
                                       PHENOMENA,
                                       SimConfig,
                                       branch_outcomes,
                                       generate_events,
                                       phenomenon_rates,
                                       simulate_bin,
)
from forest_model.sim.planner import plan_intent
from forest_model.sim.pymunk.catalogue import BinSpec, ItemSpec, sample_bin, sample_item
from forest_model.sim.pymunk.render import INDUCT_PX_PER_M, TRAY_RGB
from forest_model.sim.pymunk.world import PhysicsConfig, StowOutcome, StowWorld

__all__ = [
    'BinSpec',
    'ENGINE_FAMILIES',
    'INDUCT_PX_PER_M',
    'ItemSpec',
    'PHENOMENA',
    'SimConfig',
    'StowOutcome',
    'StowWorld',
    'TRAY_RGB',
    'PhysicsConfig',
    'branch_outcomes',
    'engine',
    'families_of',
    'generate_events',
    'phenomenon_rates',
    'plan_intent',
    'sample_bin',
    'sample_item',
    'simulate_bin',
]
