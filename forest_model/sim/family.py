# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""World families: what a stow cell varies, drawn per bin (domain randomization).

A :class:`CellSetting` is one concrete cell: its item mix and material, bins, robot
actuation, planner conventions, bin camera and induct camera. A :class:`WorldFamily` is a
distribution over settings, drawn once per bin from the bin's own seed, so a bag of a family
holds many cells. Three families:

- ``base``: the original stow world, every value fixed (``BASE``); its bags are bit for bit
  those of the simulator before families existed.
- ``randomized``: the training family; wide ranges around every value of ``base`` (``base``
  lies inside them).
- ``unseen``: the held-out family, never trained on and never used to choose anything. On
  the axes of :data:`UNSEEN_DISJOINT` its range lies outside ``randomized``'s by
  construction (tested); its induct camera has another scale (``UNSEEN.induct_px_per_m``,
  to be described to stage 1 with ``--induct-px-per-m``) and a blue tray.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields, replace
from typing import Any

import numpy as np

from forest_model.errors import ConfigError
from forest_model.stage1.canonical import INDUCT_PX_PER_M

__all__ = ['BASE', 'CellSetting', 'FAMILIES', 'RANDOMIZED', 'UNSEEN', 'UNSEEN_DISJOINT',
           'WorldFamily', 'check_families', 'draw_cell', 'family']

#: The base world's item families and draw weights (catalogue.KINDS).
_KIND_NAMES = ('book', 'tall', 'flat', 'box', 'round', 'soft')
_BASE_KIND_WEIGHTS = (0.22, 0.14, 0.12, 0.22, 0.12, 0.18)


@dataclass(frozen=True)
class CellSetting:
    """One concrete stow cell. Defaults: the base world's constants."""

    # Items: sizes (a factor on the catalogue's), family mix, material.
    size_scale: float = 1.0
    kind_weights: tuple[float, ...] = _BASE_KIND_WEIGHTS
    density_scale: float = 1.0
    friction_shift: float = 0.0
    elasticity: float = 0.05
    soft_stiffness: float = 300.0  # soft items' rotary spring per (kg cm)
    # Bins.
    bin_width_m: tuple[float, float] = (0.30, 0.60)
    bin_height_m: tuple[float, float] = (0.25, 0.40)
    compliant_p: float = 0.5
    wall_spring: float = 600.0  # fabric walls' spring stiffness
    bin_color: tuple[int, int] = (40, 110)  # fabric RGB range
    fill_max: float = 0.65  # pre-filled width fraction, up to
    # Robot actuation.
    place_sigma: float = 0.12
    angle_sigma_deg: float = 3.0
    release_gap_cm: float = 0.3  # release height above the placement box floor
    plank_speed: float = 30.0  # cm/s
    plank_friction: float = 0.3
    # Planner conventions: how the intent boxes relate to the item and the motion.
    p_sweep_anyway: float = 0.05
    box_factor: tuple[float, float] = (1.3, 3.0)  # placement box width / item width
    sweep_factor: tuple[float, float] = (1.5, 2.5)  # sweep travel / item width
    plank_depth: tuple[float, float] = (0.5, 0.9)  # plank reach, fraction of bin height
    # Bin camera.
    gain: tuple[float, float] = (0.85, 1.15)
    gradient: float = 0.12
    noise_sigma: float = 1.5
    blur_sigma: float = 0.0  # Gaussian blur in px at 256 px image height
    colour_cast: tuple[float, float, float] = (1.0, 1.0, 1.0)
    # Induct camera.
    induct_px_per_m: float = INDUCT_PX_PER_M  # stage 1's default
    tray_rgb: tuple[int, int, int] = (40, 170, 60)
    induct_noise: float = 1.0
    # The induct station's side camera: in this frontal-plane world it sees what the induct
    # camera sees (sim.pymunk.engine).
    side_camera: bool = True

    def to_dict(self) -> dict:
        """Plain data (lists for tuples)."""
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}

    @property
    def kinds(self) -> dict[str, float]:
        """Item family -> draw weight."""
        return dict(zip(_KIND_NAMES, self.kind_weights))


BASE = CellSetting()

#: A range (lo, hi) draws uniformly; a pair of ranges draws each end of a tuple setting;
#: a fixed value is taken as is.
Spec = dict[str, object]


@dataclass(frozen=True)
class WorldFamily:
    """A distribution over cells: setting name -> fixed value or uniform range.

    ``base`` is the cell every draw starts from: its dataclass is the engine's cell
    (:class:`CellSetting` for pymunk, ``sim.bullet.cell.BulletCell`` for bullet).
    """

    name: str
    ranges: tuple[tuple[str, object], ...] = ()
    kind_concentration: float = 0.0  # > 0: Dirichlet item mix around kind_weights
    kind_weights: tuple[float, ...] = _BASE_KIND_WEIGHTS
    tray_jitter: int = 0  # +- per channel on the tray colour
    base: Any = BASE

    def draw(self, rng: np.random.Generator) -> Any:
        """One cell of this family."""
        if not self.ranges and not self.kind_concentration and not self.tray_jitter:
            return replace(self.base, kind_weights=self.kind_weights)
        values: dict[str, object] = {}
        for name, spec in self.ranges:
            values[name] = _draw(spec, rng)
        weights = np.asarray(self.kind_weights, np.float64)
        if self.kind_concentration > 0:
            weights = rng.dirichlet(self.kind_concentration * weights / weights.sum())
            weights = np.maximum(weights, 0.02)  # every family stays possible
        values['kind_weights'] = tuple(float(w) for w in weights / weights.sum())
        cell = replace(self.base, **values)
        if self.tray_jitter:
            tray = np.array(cell.tray_rgb) + rng.integers(-self.tray_jitter,
                                                          self.tray_jitter + 1, 3)
            cell = replace(cell, tray_rgb=tuple(int(c) for c in np.clip(tray, 0, 255)))
        return cell

    @property
    def induct_px_per_m(self) -> float:
        """The family's induct camera scale (fixed in every family: a cell describes it)."""
        lo, hi = self.range_of('induct_px_per_m')
        assert lo == hi, 'induct_px_per_m: a fixed value per family'
        return lo

    def range_of(self, name: str) -> tuple[float, float]:
        """The (lo, hi) of a scalar setting in this family (fixed values: (v, v))."""
        spec = dict(self.ranges).get(name, getattr(self.base, name))
        flat = np.asarray(spec, dtype=np.float64).ravel()
        pad = self.tray_jitter if name == 'tray_rgb' else 0
        return float(flat.min()) - pad, float(flat.max()) + pad


def _draw(spec: object, rng: np.random.Generator) -> object:
    if isinstance(spec, tuple) and len(spec) == 2 and all(isinstance(s, tuple) for s in spec):
        return tuple(float(rng.uniform(*s)) for s in spec)  # each end of a range setting
    if isinstance(spec, tuple) and len(spec) == 2 and all(isinstance(s, float) for s in spec):
        return float(rng.uniform(*spec))
    return spec


RANDOMIZED = WorldFamily('randomized', ranges=(
    ('size_scale', (0.8, 1.2)),
    ('density_scale', (0.6, 1.6)),
    ('friction_shift', (-0.12, 0.12)),
    ('elasticity', (0.0, 0.15)),
    ('soft_stiffness', (150.0, 600.0)),
    ('bin_width_m', ((0.28, 0.32), (0.55, 0.64))),
    ('bin_height_m', ((0.24, 0.27), (0.37, 0.42))),
    ('compliant_p', (0.2, 0.8)),
    ('wall_spring', (300.0, 1200.0)),
    ('bin_color', (30, 130)),
    ('fill_max', (0.45, 0.75)),
    ('place_sigma', (0.05, 0.2)),
    ('angle_sigma_deg', (1.0, 5.0)),
    ('release_gap_cm', (0.2, 2.0)),
    ('plank_speed', (18.0, 42.0)),
    ('plank_friction', (0.15, 0.5)),
    ('p_sweep_anyway', (0.02, 0.12)),
    ('box_factor', ((1.1, 1.5), (2.2, 3.2))),
    ('sweep_factor', ((1.3, 1.7), (2.2, 2.8))),
    ('plank_depth', ((0.4, 0.6), (0.8, 0.95))),
    ('gain', ((0.75, 0.9), (1.1, 1.25))),
    ('gradient', (0.0, 0.2)),
    ('noise_sigma', (0.5, 4.0)),
    ('blur_sigma', (0.0, 0.9)),
    ('induct_noise', (0.5, 3.0)),
), kind_concentration=12.0, tray_jitter=15)

UNSEEN = WorldFamily('unseen', ranges=(
    ('size_scale', (1.22, 1.35)),
    ('density_scale', (1.7, 2.2)),
    ('friction_shift', (0.14, 0.2)),
    ('elasticity', (0.18, 0.25)),
    ('soft_stiffness', (650.0, 900.0)),
    ('bin_width_m', ((0.32, 0.36), (0.62, 0.68))),
    ('bin_height_m', ((0.26, 0.30), (0.40, 0.44))),
    ('compliant_p', 0.9),
    ('wall_spring', (1300.0, 1800.0)),
    ('bin_color', (140, 190)),
    ('fill_max', (0.5, 0.7)),
    ('place_sigma', (0.22, 0.28)),
    ('angle_sigma_deg', (5.5, 7.0)),
    ('release_gap_cm', (2.2, 3.0)),
    ('plank_speed', (45.0, 55.0)),
    ('plank_friction', (0.55, 0.65)),
    ('p_sweep_anyway', (0.14, 0.2)),
    ('box_factor', ((1.6, 1.8), (3.4, 3.8))),
    ('sweep_factor', ((1.8, 2.0), (2.9, 3.2))),
    ('plank_depth', ((0.3, 0.38), (0.96, 0.99))),
    ('gain', ((0.65, 0.72), (1.28, 1.35))),
    ('gradient', (0.22, 0.3)),
    ('noise_sigma', (4.5, 6.0)),
    ('blur_sigma', (1.0, 1.3)),
    ('colour_cast', (1.12, 1.0, 0.88)),
    ('induct_px_per_m', 320.0),
    ('tray_rgb', (50, 80, 170)),
    ('induct_noise', (3.5, 5.0)),
), kind_weights=(0.10, 0.10, 0.10, 0.20, 0.20, 0.30))

#: Settings where the unseen family's range lies strictly outside the training family's.
UNSEEN_DISJOINT = ('size_scale', 'density_scale', 'friction_shift', 'elasticity',
                   'soft_stiffness', 'compliant_p', 'wall_spring', 'bin_color', 'place_sigma',
                   'angle_sigma_deg', 'release_gap_cm', 'plank_speed', 'plank_friction',
                   'p_sweep_anyway', 'gradient', 'noise_sigma', 'blur_sigma', 'induct_noise',
                   'induct_px_per_m')

FAMILIES = {'base': WorldFamily('base'), 'randomized': RANDOMIZED, 'unseen': UNSEEN}

#: Seed stream of the per-bin cell draw (independent of the bin's own stream).
CELL_STREAM = 0xCE11


def family(name: str, families: Mapping[str, WorldFamily] = FAMILIES) -> WorldFamily:
    """The family called ``name`` (of an engine's ``families``; default pymunk's)."""
    try:
        return families[name]
    except KeyError:
        raise ConfigError(f'world family: expected one of {sorted(families)}, got '
                          f'{name!r}') from None


def draw_cell(name: str, seed: int, bin_index: int,
              families: Mapping[str, WorldFamily] = FAMILIES) -> Any:
    """The cell of bin ``bin_index`` of ``seed`` in family ``name`` (its base for 'base')."""
    fam = family(name, families)
    if name == 'base':
        return fam.draw(np.random.default_rng(0))  # fixed: draws nothing
    return fam.draw(np.random.default_rng(np.random.SeedSequence(
        [int(seed), int(bin_index), CELL_STREAM])))


def check_families(families: Mapping[str, WorldFamily]) -> None:
    """Every range of every family names a real setting of its base cell."""
    for fam in families.values():
        names = {f.name for f in fields(fam.base)}
        for name, _ in fam.ranges:
            assert name in names, f'{fam.name}: {name}'


check_families(FAMILIES)
