# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""The pymunk engine's steps of a bin's chain: bin, pre-fill, items, the two cameras."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from forest_model.sim.family import BASE, FAMILIES, CellSetting
from forest_model.sim.opening import fill_x
from forest_model.sim.protocol import Engine
from forest_model.sim.pymunk.catalogue import sample_bin, sample_item
from forest_model.sim.pymunk.render import render_bin, render_induct
from forest_model.sim.pymunk.world import CM, PhysicsConfig, StowWorld

__all__ = ['ENGINE', 'cell_physics', 'fill_bin', 'new_world', 'world_pieces']


def cell_physics(cell: CellSetting, physics: PhysicsConfig) -> PhysicsConfig:
    """The physics and actuation settings of a cell, on top of ``physics``."""
    if cell == BASE:
        return physics
    return replace(physics, place_sigma=cell.place_sigma, angle_sigma_deg=cell.angle_sigma_deg,
                   plank_speed=cell.plank_speed, elasticity=cell.elasticity,
                   soft_stiffness=cell.soft_stiffness, wall_spring=cell.wall_spring,
                   release_gap_cm=cell.release_gap_cm, plank_friction=cell.plank_friction)


def new_world(rng: np.random.Generator, cell: CellSetting,
              physics: PhysicsConfig | None = None) -> StowWorld:
    """A bin of the cell (drawn from ``rng``) as an empty world."""
    bin_spec = sample_bin(rng, cell)
    return StowWorld(bin_spec, config=cell_physics(cell, physics or PhysicsConfig()))


def world_pieces(world: StowWorld) -> list[tuple[int, object, list]]:
    """Render input: per item (uid, spec, [(x, y, angle, pw, ph, tex_x0, tex_y0)]) in cm."""
    out = []
    for it in world.items:
        w, h = it.spec.width_m * CM, it.spec.height_m * CM
        n = len(it.bodies)
        plist = []
        for k, b in enumerate(it.bodies):
            if n == 1:
                tx0, ty0 = 0.0, 0.0
            elif w >= h:
                tx0, ty0 = k * it.piece_w, 0.0
            else:
                tx0, ty0 = 0.0, h - (k + 1) * it.piece_h
            plist.append((float(b.position.x), float(b.position.y), float(b.angle),
                          it.piece_w, it.piece_h, tx0, ty0))
        out.append((it.uid, it.spec, plist))
    return out


def fill_bin(world: StowWorld, rng: np.random.Generator, cell: CellSetting = BASE) -> None:
    """Pre-existing items of the cell: dropped into free gaps until the target fill
    fraction (0.05 to the cell's fill_max)."""
    target = rng.uniform(0.05, cell.fill_max) * world.W
    for _ in range(14):
        occupied = sum(b - a for a, b in world.occupied_intervals())
        if occupied >= target:
            break
        spec = sample_item(rng, cell)
        if spec.height_m * CM > world.H - 1.0:
            continue
        x = fill_x(world.free_gaps(), spec.width_m * CM + 0.4, rng)
        if x is None:
            continue
        item = world.add_item(spec, x / CM, (spec.height_m * CM / 2 + 0.3) / CM,
                              float(np.radians(rng.normal(0, 2))))
        world.settle()
        x0, _, x1, y1 = world.item_extent(item)
        if x0 < -1 or x1 > world.W + 1 or y1 > world.H:
            world.remove_item(item)
    world.settle()


def _render_bin(world: StowWorld, height_px: int, rng: np.random.Generator, textures: dict,
                cell: CellSetting):
    return render_bin(world.bin, world_pieces(world), height_px, rng, textures=textures,
                      cell=cell)


def _render_induct(world: StowWorld, spec, rng: np.random.Generator, cell: CellSetting):
    return render_induct(spec, rng, cell)


def _render_station(world: StowWorld, spec, induct: np.ndarray, rng: np.random.Generator,
                    cell: CellSetting) -> tuple[np.ndarray | None, None]:
    """In the frontal-plane world the induct camera already sees the face the bin camera
    will: the side camera's view is the same image. Its items have no depth, so no catalogue
    record."""
    return (induct.copy() if cell.side_camera else None), None


ENGINE = Engine('pymunk', FAMILIES, new_world, fill_bin, sample_item, _render_bin,
                _render_induct, render_station=_render_station)
