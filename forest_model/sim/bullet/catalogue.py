# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""The bullet cell's items and bins: 3D sizes, materials, masses and the six attributes."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from forest_model.sim.bullet.cell import BASE, MATERIALS, BulletCell
from forest_model.types import ItemProps

__all__ = ['BulletBin', 'BulletItemSpec', 'sample_bin', 'sample_item']

_RIGID_MATERIALS = ('cardboard', 'glossy', 'rubber')


@dataclass(frozen=True)
class BulletItemSpec:
    """One item: width (x, along the opening), height (z) and depth (y, into the bin), m.

    ``cylinder`` lies with its axis along the depth (diameter = width = height); ``bottle``
    stands (diameter = width = depth); ``soft`` is a chain of ``segments`` boxes along its
    long frontal axis, hinged about the depth axis.
    """

    kind: str
    width_m: float
    height_m: float
    depth_m: float
    mass_kg: float
    material: str
    friction: float  # the material's, times the cell's friction_scale
    restitution: float
    props: ItemProps
    color: tuple[int, int, int]
    segments: int = 1
    tex_seed: int = 0


@dataclass(frozen=True)
class BulletBin:
    """A pod bin: opening width x height, depth (m); the retaining band; fabric colour."""

    width_m: float
    height_m: float
    depth_m: float
    band_height_m: float
    color: tuple[int, int, int]


def sample_bin(rng: np.random.Generator, cell: BulletCell = BASE) -> BulletBin:
    """Draw a bin of the cell."""
    h = float(np.float32(rng.uniform(*cell.bin_height_m)))
    color = tuple(int(c) for c in rng.integers(*cell.bin_color, 3))
    return BulletBin(float(np.float32(rng.uniform(*cell.bin_width_m))), h,
                     float(rng.uniform(*cell.bin_depth_m)), cell.band_height * h,
                     color)  # type: ignore[arg-type]


def _color(rng: np.random.Generator, material: str, tray: tuple[int, int, int]
           ) -> tuple[int, int, int]:
    """A colour that shows the material (cardboard tan-brown, glossy saturated and bright,
    rubber dark, fabric pale), kept away from the induct tray's."""
    for _ in range(100):
        if material == 'cardboard':
            base = np.array([rng.uniform(150, 215), rng.uniform(105, 160), rng.uniform(60, 105)])
        elif material == 'glossy':
            base = rng.uniform(30, 90, 3)
            base[int(rng.integers(3))] = rng.uniform(200, 250)
            base[int(rng.integers(3))] += rng.uniform(0, 120)
        elif material == 'rubber':
            base = rng.uniform(25, 75, 3)
        else:  # fabric
            base = rng.uniform(150, 235, 3)
        c = np.clip(base, 0, 255).astype(int)
        if float(np.abs(c - np.asarray(tray)).max()) > 60:
            break
    return int(c[0]), int(c[1]), int(c[2])


def sample_item(rng: np.random.Generator, cell: BulletCell = BASE) -> BulletItemSpec:
    """Draw an item of the cell: its kind, size, material and attributes."""
    kinds = cell.kinds
    kind = str(rng.choice(list(kinds), p=np.array(list(kinds.values())) / sum(kinds.values())))
    segments = 1
    if kind == 'box':
        w, h, d = rng.uniform(0.06, 0.20), rng.uniform(0.06, 0.20), rng.uniform(0.08, 0.22)
        density = 250.0
    elif kind == 'book':
        w, h, d = rng.uniform(0.015, 0.05), rng.uniform(0.15, 0.27), rng.uniform(0.10, 0.22)
        density = 700.0
    elif kind == 'cylinder':
        w = rng.uniform(0.05, 0.13)
        h, d = w, rng.uniform(0.10, 0.24)
        density = 400.0
    elif kind == 'bottle':
        w = rng.uniform(0.04, 0.09)
        h, d = rng.uniform(0.14, 0.27), w
        density = 500.0
    elif kind == 'flat':
        w, h, d = rng.uniform(0.14, 0.28), rng.uniform(0.02, 0.05), rng.uniform(0.12, 0.24)
        density = 500.0
    else:  # soft: a poly bag or clothing, its long axis across or upright
        a, b = rng.uniform(0.12, 0.26), rng.uniform(0.03, 0.07)
        w, h = (a, b) if rng.random() < 0.5 else (b, a)
        d = rng.uniform(0.10, 0.20)
        density = 200.0
        segments = int(rng.integers(4, 7))
    w, h, d = (float(v * cell.size_scale) for v in (w, h, d))
    if kind == 'soft':
        material = 'fabric'
    else:
        weights = np.asarray(cell.material_weights, np.float64)
        material = str(rng.choice(_RIGID_MATERIALS, p=weights / weights.sum()))
    volume = np.pi * w * w / 4 * (d if kind == 'cylinder' else h) if kind in (
        'cylinder', 'bottle') else w * h * d
    mass = float(np.clip(volume * density * cell.density_scale * rng.uniform(0.6, 1.4),
                         0.05, 3.6))
    fragile = kind in ('box', 'bottle') and bool(rng.random() < 0.3)
    props = ItemProps(rigid=kind != 'soft', round=kind in ('cylinder', 'bottle'),
                      square=kind in ('box', 'book', 'flat'), conveyable=mass < 2.0,
                      foldable=kind == 'soft', fragile=fragile)
    friction, restitution = MATERIALS[material]
    return BulletItemSpec(kind, w, h, d, mass, material, float(friction * cell.friction_scale),
                          restitution, props,
                          _color(rng, material, cell.tray_rgb), segments,
                          int(rng.integers(2**31)))
