# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""The bullet engine's steps of a bin's chain: bin, pre-fill, items, the two cameras."""

from __future__ import annotations

import math

import numpy as np
import pybullet as pb

from forest_model.sim.bullet.catalogue import BulletItemSpec, sample_bin, sample_item
from forest_model.sim.bullet.cell import BASE, FAMILIES, BulletCell
from forest_model.sim.bullet.render import render_bin, render_induct, render_induct_side
from forest_model.sim.bullet.world import BulletPhysics, BulletWorld
from forest_model.sim.opening import fill_x
from forest_model.sim.protocol import CM, Engine
from forest_model.sim.station import catalogue_dimensions
from forest_model.types import ItemDimensions

__all__ = ['ENGINE', 'fill_bin', 'new_world']


def new_world(rng: np.random.Generator, cell: BulletCell = BASE, physics: object = None
              ) -> BulletWorld:
    """A bin of the cell (drawn from ``rng``) as an empty world (``physics``: the pymunk
    engine's setting, not used here)."""
    return BulletWorld(sample_bin(rng, cell), cell, physics=BulletPhysics())


def fill_bin(world: BulletWorld, rng: np.random.Generator, cell: BulletCell = BASE) -> None:
    """Pre-existing items: set upright into free gaps, pushed to the back wall, until the
    target fill fraction (0.05 to the cell's fill_max)."""
    target = rng.uniform(0.05, cell.fill_max) * world.W
    for _ in range(12):
        occupied = sum(b - a for a, b in world.occupied_intervals())
        if occupied >= target:
            break
        spec = sample_item(rng, cell)
        if spec.height_m * CM > world.H - 1.0 or spec.depth_m > world.D - 0.02:
            continue
        x = fill_x(world.free_gaps(), spec.width_m * CM + 0.4, rng)
        if x is None:
            continue
        y = world.D - spec.depth_m / 2 - 0.004 - abs(rng.normal(0, 0.01))
        orn = pb.getQuaternionFromEuler((0.0, math.radians(rng.normal(0, 2)), 0.0))
        item = world.add_item(spec, (x / CM, y, spec.height_m / 2 + 0.003), orn)
        if world.overlaps(item.body):
            world.remove_item(item)
            continue
        world.settle(1.2)
        lo, hi = world.extent(item)
        if lo[0] < -0.01 or hi[0] > world.bin.width_m + 0.01 or hi[2] > world.bin.height_m:
            world.remove_item(item)
    world.settle(1.5)


def _close(world: BulletWorld) -> None:
    world.close()


def render_station(world: BulletWorld, spec: BulletItemSpec, induct: np.ndarray,
                   rng: np.random.Generator, cell: BulletCell
                   ) -> tuple[np.ndarray | None, ItemDimensions | None]:
    """The side camera's view (cells with ``side_camera``) and the catalogue's record."""
    dims = catalogue_dimensions((spec.width_m, spec.height_m, spec.depth_m), spec.mass_kg, rng,
                                missing=cell.dims_missing, noise=cell.dims_noise)
    side = render_induct_side(world, spec, rng, cell) if cell.side_camera else None
    return side, dims


ENGINE = Engine('bullet', FAMILIES, new_world, fill_bin, sample_item, render_bin,
                render_induct, _close, render_station)
