# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""The simulator's physics engines by name, and the world families of each.

``pymunk``: the frontal-plane 2D bin (``sim/pymunk/``, families ``base``, ``randomized``,
``unseen``). ``bullet``: the 3D stow cell seen through perspective cameras
(``sim/bullet/``, families ``base``, ``randomized``, ``unseen``); pybullet is loaded only
when a bullet world is built.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
import contextlib
import os
import sys

from forest_model.errors import ConfigError
from forest_model.sim.bullet.cell import FAMILIES as BULLET_FAMILIES
from forest_model.sim.family import FAMILIES as PYMUNK_FAMILIES
from forest_model.sim.family import WorldFamily
from forest_model.sim.protocol import Engine
from forest_model.sim.pymunk.engine import ENGINE as PYMUNK

__all__ = ['ENGINE_FAMILIES', 'engine', 'families_of']

#: engine name -> its world families (no physics engine imported).
ENGINE_FAMILIES: dict[str, Mapping[str, WorldFamily]] = {
    'pymunk': PYMUNK_FAMILIES, 'bullet': BULLET_FAMILIES}


def families_of(name: str) -> Mapping[str, WorldFamily]:
    """The world families of engine ``name``."""
    try:
        return ENGINE_FAMILIES[name]
    except KeyError:
        raise ConfigError(f'engine: expected one of {sorted(ENGINE_FAMILIES)}, got '
                          f'{name!r}') from None


@contextlib.contextmanager
def _stdout_to_stderr() -> Iterator[None]:
    """pybullet prints its build time on stdout when imported; keep stdout for results."""
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        os.dup2(2, 1)
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)


def engine(name: str) -> Engine:
    """The engine called ``name``."""
    families_of(name)
    if name == 'pymunk':
        return PYMUNK
    with _stdout_to_stderr():
        from forest_model.sim.bullet.engine import ENGINE  # optional: pybullet, bullet only
    return ENGINE
