# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""The item catalogue: shapes, masses and frictions driven by the six ARMBench attributes."""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from forest_model.sim.family import BASE, CellSetting
from forest_model.types import ItemProps

__all__ = ['BinSpec', 'ItemSpec', 'KINDS', 'sample_bin', 'sample_item']

#: Item families and their draw weights.
KINDS = {'book': 0.22, 'tall': 0.14, 'flat': 0.12, 'box': 0.22, 'round': 0.12, 'soft': 0.18}
_TEXTURES = ('stripes', 'noise', 'label', 'plain', 'checker')


@dataclass(frozen=True)
class ItemSpec:
    """One item, seen from the front: its side face is width x height (meters)."""

    kind: str  # one of KINDS; 'round' is a circle of diameter width, 'soft' a jointed chain
    width_m: float
    height_m: float
    mass_kg: float
    friction: float
    props: ItemProps
    color: tuple[int, int, int]
    texture: str
    tex_seed: int
    segments: int = 1  # soft items: number of chain links along the long axis

    def to_dict(self) -> dict:
        """Plain-data form (snapshot)."""
        d = asdict(self)
        d['props'] = asdict(self.props)
        d['color'] = list(self.color)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> ItemSpec:
        """Inverse of to_dict."""
        d = dict(d)
        d['props'] = ItemProps(**d['props'])
        d['color'] = tuple(int(c) for c in d['color'])
        return cls(**d)


@dataclass(frozen=True)
class BinSpec:
    """A fabric bin opening (meters); compliant bins have spring-mounted side walls."""

    width_m: float
    height_m: float
    compliant: bool
    wall_friction: float
    tex_seed: int
    color: tuple[int, int, int]


def sample_bin(rng: np.random.Generator, cell: CellSetting = BASE) -> BinSpec:
    """Draw a bin of the cell (base: width 0.30-0.60 m, height 0.25-0.40 m, half of them
    with fabric walls)."""
    color = tuple(int(c) for c in rng.integers(*cell.bin_color, 3))
    return BinSpec(float(np.float32(rng.uniform(*cell.bin_width_m))),
                   float(np.float32(rng.uniform(*cell.bin_height_m))),
                   bool(rng.random() < cell.compliant_p),
                   float(rng.uniform(0.3, 0.7)), int(rng.integers(2**31)), color)  # type: ignore[arg-type]


def _color(rng: np.random.Generator, tray: tuple[int, int, int]) -> tuple[int, int, int]:
    # Keep away from the induct tray colour: the base tray is a saturated green.
    green = tray == BASE.tray_rgb
    while True:
        c = rng.integers(20, 250, 3)
        if green and not (c[1] > 120 and c[1] - max(c[0], c[2]) > 50):
            return int(c[0]), int(c[1]), int(c[2])
        if not green and float(np.abs(c - np.asarray(tray)).max()) > 60:
            return int(c[0]), int(c[1]), int(c[2])


def sample_item(rng: np.random.Generator, cell: CellSetting = BASE) -> ItemSpec:
    """Draw an item from the catalogue of the cell (base: sizes in meters, masses
    0.05-3.6 kg)."""
    kinds = cell.kinds
    kind = str(rng.choice(list(kinds), p=np.array(list(kinds.values())) / sum(kinds.values())))
    segments = 1
    if kind == 'book':
        w, h = rng.uniform(0.015, 0.06), rng.uniform(0.15, 0.30)
        density, friction = 700.0, rng.uniform(0.4, 0.7)
        props = ItemProps(rigid=True, square=True, conveyable=True)
    elif kind == 'tall':
        w, h = rng.uniform(0.03, 0.07), rng.uniform(0.20, 0.36)
        density, friction = 350.0, rng.uniform(0.3, 0.6)
        props = ItemProps(rigid=True, conveyable=bool(rng.random() < 0.6),
                          fragile=bool(rng.random() < 0.4))
    elif kind == 'flat':
        w, h = rng.uniform(0.14, 0.30), rng.uniform(0.02, 0.06)
        density, friction = 500.0, rng.uniform(0.3, 0.6)
        props = ItemProps(rigid=True, square=True, conveyable=bool(rng.random() < 0.7))
    elif kind == 'box':
        w, h = rng.uniform(0.06, 0.20), rng.uniform(0.06, 0.22)
        density, friction = 250.0, rng.uniform(0.35, 0.7)
        props = ItemProps(rigid=True, square=True, conveyable=bool(rng.random() < 0.8),
                          fragile=bool(rng.random() < 0.25))
    elif kind == 'round':
        w = rng.uniform(0.05, 0.15)
        h = w
        density, friction = 400.0, rng.uniform(0.2, 0.5)
        props = ItemProps(rigid=True, round=True, conveyable=bool(rng.random() < 0.3),
                          fragile=bool(rng.random() < 0.3))
    else:  # soft: poly bags, clothing; long axis vertical or horizontal
        a, b = rng.uniform(0.10, 0.30), rng.uniform(0.03, 0.08)
        w, h = (a, b) if rng.random() < 0.5 else (b, a)
        density, friction = 200.0, rng.uniform(0.5, 0.9)
        segments = int(rng.integers(4, 7))
        props = ItemProps(rigid=False, foldable=True, conveyable=bool(rng.random() < 0.5))
    if cell.size_scale != 1.0:
        w, h = w * cell.size_scale, h * cell.size_scale
    if cell.friction_shift != 0.0:
        friction = float(np.clip(friction + cell.friction_shift, 0.05, 1.2))
    # Mass from the face area times a nominal depth of 0.12 m, clipped to the workcell range.
    area = np.pi * w * w / 4 if kind == 'round' else w * h
    density *= cell.density_scale
    mass = float(np.clip(area * 0.12 * density * rng.uniform(0.6, 1.6), 0.05, 3.6))
    return ItemSpec(kind, float(w), float(h), mass, float(friction), props,
                    _color(rng, cell.tray_rgb),
                    str(rng.choice(_TEXTURES)), int(rng.integers(2**31)), segments)
