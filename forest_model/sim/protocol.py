# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""What every physics engine of the simulator provides to the shared generation loop.

An engine is a folder of ``forest_model.sim`` (``pymunk/``, ``bullet/``) whose ``engine.py``
defines one :class:`Engine`. The shared code (generation loop, families, planner, bag
writer) speaks to a world only through :class:`World`: its bin in meters, its free gaps in
centimetres along the opening, and ``execute`` / ``snapshot`` / ``restore``. Neither engine
imports the other.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from forest_model.types import StowIntent

__all__ = ['CM', 'Engine', 'StowOutcome', 'World']

CM = 100.0  # centimetres per meter: the unit of World.W, World.H and World.free_gaps


@dataclass
class StowOutcome:
    """What happened in one executed stow."""

    success: bool
    reason: str
    item_uid: int
    lo_before_m: float
    lo_after_m: float
    phenomena: dict[str, bool] = field(default_factory=dict)
    moved: int = 0  # pre-existing items displaced by more than 2 cm


class World(Protocol):
    """A bin and its items, as the planner and the generation loop see it."""

    W: float  # opening width, cm (x from the left wall)
    H: float  # opening height, cm (y up from the floor)
    bin: Any  # the engine's bin spec, with width_m and height_m

    def free_gaps(self) -> list[tuple[float, float]]: ...

    def occupied_intervals(self) -> list[tuple[float, float]]: ...

    def execute(self, intent: StowIntent, spec: Any, rng: np.random.Generator
                ) -> tuple[Any, Any]: ...

    def snapshot(self) -> Any: ...

    def restore(self, snap: Any) -> None: ...


@dataclass(frozen=True)
class Engine:
    """One physics engine: its world families and the five steps of a bin's chain.

    :param new_world: (rng, cell, physics) -> World: draws the bin and builds its world.
    :param fill_bin: (world, rng, cell): the pre-existing items.
    :param sample_item: (rng, cell) -> item spec (``width_m``, ``height_m``, ``props``,
        ``kind`` as the planner and the bag need).
    :param render_bin: (world, height_px, rng, textures, cell) -> (rgb (H, W, 3) uint8,
        labels (H, W) uint16, item uid -> label of the visible items).
    :param render_induct: (world, spec, rng, cell) -> induct rgb (h, w, 3) uint8.
    :param close: (world): releases what the world holds (a physics client).
    :param render_station: (world, spec, induct_rgb, rng, cell) -> (side rgb (h, w, 3) uint8
        or None, ItemDimensions or None): the induct station's optional parts, drawn from
        ``rng`` alone (sim.station.station_rng).
    """

    name: str
    families: Mapping[str, Any]
    new_world: Callable[..., World]
    fill_bin: Callable[..., None]
    sample_item: Callable[..., Any]
    render_bin: Callable[..., tuple[np.ndarray, np.ndarray, dict[int, int]]]
    render_induct: Callable[..., np.ndarray]
    close: Callable[[World], None] = lambda world: None
    render_station: Callable[..., tuple[Any, Any]] = lambda world, spec, induct, rng, cell: (
        None, None)
