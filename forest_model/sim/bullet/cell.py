# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""The bullet stow cell's settings and its world families (no physics engine imported).

A :class:`BulletCell` is one concrete cell: items and their materials, the bin (width,
height, depth, the retaining band), the robot's release and plank, the planner's
conventions (the same fields as the pymunk cell's, read by ``sim.planner``), the bin camera
and the induct camera. Families (``sim.family.WorldFamily`` with this base):

- ``base``: every value fixed at the defaults below;
- ``randomized``: the training family, ranges around every value of ``base``;
- ``unseen``: held out, outside ``randomized`` on the axes of :data:`UNSEEN_DISJOINT`
  (tested), never used to choose anything.
"""

from __future__ import annotations

from dataclasses import dataclass

from forest_model.sim.family import WorldFamily, check_families

__all__ = ['BASE', 'BulletCell', 'FAMILIES', 'INDUCT_PX_PER_M', 'KINDS', 'MATERIALS',
           'RANDOMIZED', 'UNSEEN', 'UNSEEN_DISJOINT']

#: Item families: box, book (thin, tall: leans), cylinder (lying along the depth axis:
#: rolls), bottle (an upright cylinder: tips), flat, soft (a jointed chain that sags).
KINDS = ('box', 'book', 'cylinder', 'bottle', 'flat', 'soft')
_BASE_KIND_WEIGHTS = (0.26, 0.18, 0.12, 0.10, 0.12, 0.22)

#: Materials: name -> (friction, restitution). What an item is made of sets how it slides
#: and bounces and is what its texture shows (sim/bullet/appearance.py); soft items are
#: always 'fabric'.
MATERIALS = {'cardboard': (0.55, 0.05), 'glossy': (0.12, 0.25), 'rubber': (0.95, 0.02),
             'fabric': (0.75, 0.0)}
_BASE_MATERIAL_WEIGHTS = (0.5, 0.3, 0.2)  # cardboard, glossy, rubber (rigid items)

#: The induct camera's scale at the tray (pixels per meter), in every bullet family.
INDUCT_PX_PER_M = 300.0


@dataclass(frozen=True)
class BulletCell:
    """One concrete 3D stow cell. Defaults: the ``base`` family's values."""

    # Items: a factor on the catalogue's sizes, the kind and material mix, masses, stiffness.
    size_scale: float = 1.0
    kind_weights: tuple[float, ...] = _BASE_KIND_WEIGHTS
    material_weights: tuple[float, float, float] = _BASE_MATERIAL_WEIGHTS
    friction_scale: float = 1.0  # on every material's friction
    density_scale: float = 1.0
    soft_stiffness: float = 0.25  # soft items' hinge torque, N m per kg
    # Bin: opening width / height, depth (m), the retaining band across the open front.
    bin_width_m: tuple[float, float] = (0.30, 0.55)
    bin_height_m: tuple[float, float] = (0.24, 0.36)
    bin_depth_m: tuple[float, float] = (0.30, 0.38)
    band_height: float = 0.25  # band centre, fraction of the opening height above the floor
    band_force: float = 40.0  # N the band holds before it gives (compliance)
    bin_color: tuple[int, int] = (50, 120)  # fabric RGB range
    fill_max: float = 0.6  # pre-filled width fraction, up to
    # Robot: release error (of the free width), angle in the frontal plane and tilt towards
    # the camera (deg), depth error (m), release height (cm); the plank.
    place_sigma: float = 0.12
    angle_sigma_deg: float = 3.0
    tilt_sigma_deg: float = 3.0
    depth_sigma_m: float = 0.015
    release_gap_cm: float = 1.5
    plank_speed: float = 0.3  # m/s
    plank_friction: float = 0.3
    # Planner conventions (as the pymunk cell's; sim.planner).
    p_sweep_anyway: float = 0.05
    box_factor: tuple[float, float] = (1.3, 3.0)
    sweep_factor: tuple[float, float] = (1.5, 2.5)
    plank_depth: tuple[float, float] = (0.5, 0.9)
    # Bin camera: distance in front of the opening (m), height above the opening's centre
    # (fraction of its height), light (direction jitter, ambient), sensor gain and noise.
    camera_distance_m: float = 0.9
    camera_elevation: float = 0.15
    light_jitter: float = 0.3
    ambient: float = 0.55
    gain: tuple[float, float] = (0.9, 1.1)
    noise_sigma: float = 1.5
    # Induct camera: top-down onto a uniform tray.
    induct_px_per_m: float = INDUCT_PX_PER_M
    tray_rgb: tuple[int, int, int] = (40, 110, 150)
    induct_noise: float = 1.0
    # The induct station's optional parts: a side camera (the face the bin camera will see,
    # at the induct scale) and the catalogue's dimensions (relative error sigma of each
    # edge, twice that of the weight; the share of items without a record).
    side_camera: bool = True
    dims_noise: float = 0.05
    dims_missing: float = 0.2

    @property
    def kinds(self) -> dict[str, float]:
        """Item kind -> draw weight."""
        return dict(zip(KINDS, self.kind_weights))


BASE = BulletCell()

RANDOMIZED = WorldFamily('randomized', ranges=(
    ('size_scale', (0.85, 1.15)),
    ('friction_scale', (0.8, 1.2)),
    ('density_scale', (0.6, 1.5)),
    ('soft_stiffness', (0.12, 0.4)),
    ('bin_width_m', ((0.28, 0.32), (0.50, 0.58))),
    ('bin_height_m', ((0.23, 0.26), (0.33, 0.38))),
    ('bin_depth_m', ((0.28, 0.31), (0.36, 0.40))),
    ('band_height', (0.15, 0.35)),
    ('band_force', (20.0, 60.0)),
    ('bin_color', (40, 130)),
    ('fill_max', (0.45, 0.7)),
    ('place_sigma', (0.05, 0.2)),
    ('angle_sigma_deg', (1.0, 5.0)),
    ('tilt_sigma_deg', (1.0, 5.0)),
    ('depth_sigma_m', (0.005, 0.03)),
    ('release_gap_cm', (0.5, 3.0)),
    ('plank_speed', (0.2, 0.4)),
    ('plank_friction', (0.15, 0.5)),
    ('p_sweep_anyway', (0.02, 0.12)),
    ('box_factor', ((1.1, 1.5), (2.2, 3.2))),
    ('sweep_factor', ((1.3, 1.7), (2.2, 2.8))),
    ('plank_depth', ((0.4, 0.6), (0.8, 0.95))),
    ('camera_distance_m', (0.8, 1.1)),
    ('camera_elevation', (0.05, 0.3)),
    ('light_jitter', (0.1, 0.5)),
    ('ambient', (0.45, 0.65)),
    ('gain', ((0.8, 0.95), (1.05, 1.2))),
    ('noise_sigma', (0.5, 3.0)),
    ('induct_noise', (0.5, 2.5)),
), kind_concentration=12.0, kind_weights=_BASE_KIND_WEIGHTS, tray_jitter=12, base=BASE)

UNSEEN = WorldFamily('unseen', ranges=(
    ('size_scale', (1.18, 1.28)),
    ('material_weights', (0.3, 0.45, 0.25)),
    ('friction_scale', (0.6, 0.72)),
    ('density_scale', (1.6, 2.0)),
    ('soft_stiffness', (0.05, 0.09)),
    ('bin_width_m', ((0.32, 0.36), (0.58, 0.62))),
    ('bin_height_m', ((0.26, 0.29), (0.38, 0.40))),
    ('bin_depth_m', ((0.34, 0.36), (0.40, 0.42))),
    ('band_height', (0.38, 0.45)),
    ('band_force', (70.0, 90.0)),
    ('bin_color', (140, 190)),
    ('fill_max', (0.5, 0.65)),
    ('place_sigma', (0.22, 0.28)),
    ('angle_sigma_deg', (5.5, 7.0)),
    ('tilt_sigma_deg', (5.5, 7.0)),
    ('depth_sigma_m', (0.035, 0.045)),
    ('release_gap_cm', (3.5, 4.5)),
    ('plank_speed', (0.45, 0.55)),
    ('plank_friction', (0.55, 0.65)),
    ('p_sweep_anyway', (0.14, 0.2)),
    ('box_factor', ((1.6, 1.8), (3.4, 3.8))),
    ('sweep_factor', ((1.8, 2.0), (2.9, 3.2))),
    ('plank_depth', ((0.3, 0.38), (0.96, 0.99))),
    ('camera_distance_m', (0.6, 0.7)),
    ('camera_elevation', (0.35, 0.45)),
    ('light_jitter', (0.6, 0.8)),
    ('ambient', (0.3, 0.4)),
    ('gain', ((0.7, 0.75), (1.25, 1.3))),
    ('noise_sigma', (3.5, 5.0)),
    ('tray_rgb', (150, 60, 60)),
    ('induct_noise', (3.0, 4.0)),
), kind_weights=(0.18, 0.14, 0.18, 0.16, 0.10, 0.24), base=BASE)

#: Settings where the unseen family's range lies strictly outside the training family's.
UNSEEN_DISJOINT = ('size_scale', 'friction_scale', 'density_scale', 'soft_stiffness',
                   'band_height', 'band_force', 'bin_color', 'place_sigma', 'angle_sigma_deg',
                   'tilt_sigma_deg', 'depth_sigma_m', 'release_gap_cm', 'plank_speed',
                   'plank_friction', 'p_sweep_anyway', 'camera_distance_m', 'camera_elevation',
                   'light_jitter', 'ambient', 'noise_sigma', 'induct_noise')

#: The training family's cells without the induct station's side camera: the top view (and
#: the catalogue) only, so that the fallback is exercised; the same bins as ``randomized``.
TOP_ONLY = WorldFamily('top-only', ranges=RANDOMIZED.ranges + (('side_camera', False),),
                       kind_concentration=RANDOMIZED.kind_concentration,
                       kind_weights=RANDOMIZED.kind_weights, tray_jitter=RANDOMIZED.tray_jitter,
                       base=BASE)

FAMILIES = {'base': WorldFamily('base', kind_weights=_BASE_KIND_WEIGHTS, base=BASE),
            'randomized': RANDOMIZED, 'unseen': UNSEEN, 'top-only': TOP_ONLY}

check_families(FAMILIES)
