# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Each default is written once: the module that owns it holds the number, and the modules
that use it import it (read from the source: code, docstrings, help texts and comments)."""

from __future__ import annotations

from pathlib import Path
import re

import pytest

from forest_model.sim.bullet.cell import INDUCT_PX_PER_M as BULLET_INDUCT_PX_PER_M
from forest_model.sim.family import BASE, UNSEEN
from forest_model.stage1.build import Stage1Config, induct_px_per_m
from forest_model.stage1.canonical import INDUCT_PX_PER_M
from forest_model.train.recipes import recipe

REPO = Path(__file__).resolve().parents[1]

#: (what, the number, the module that writes it, the modules that must import it instead).
DEFAULTS = (
    ("stage 1's induct camera scale, at which the pymunk base world renders (px/m)", 400,
     'forest_model/stage1/canonical.py',
     ('forest_model/sim/family.py', 'forest_model/sim/pymunk/render.py',
      'forest_model/stage1/build.py', 'forest_model/stage1/cli.py',
      'forest_model/online/engine.py', 'forest_model/train/recipes.py',
      'forest_model/train/pipeline.py', 'forest_model/demo.py')),
    ("the bullet cell's induct camera scale (px/m)", 300, 'forest_model/sim/bullet/cell.py',
     ('forest_model/sim/bullet/render.py', 'forest_model/train/recipes.py',
      'forest_model/train/pipeline.py', 'forest_model/demo.py')),
    ("the unseen world family's induct camera scale (px/m)", 320, 'forest_model/sim/family.py',
     ('forest_model/stage1/canonical.py', 'forest_model/stage1/build.py',
      'forest_model/train/recipes.py', 'forest_model/demo.py')),
)


def _written(number: int, path: str) -> list[int]:
    """The lines of path that write number (as 400, 400.0 or 400.; not 1400 or 4.00)."""
    pattern = re.compile(rf'(?<![\w.]){number}(?:\.0*)?(?![\w.])')
    return [i for i, line in enumerate((REPO / path).read_text().splitlines(), 1)
            if pattern.search(line)]


@pytest.mark.parametrize('what, number, owner, users', DEFAULTS, ids=lambda x: str(x)[:40])
def test_a_default_is_written_once(what, number, owner, users):
    assert len(_written(number, owner)) == 1, (f'{owner} should write {what} ({number}) once, '
                                               f'lines {_written(number, owner)}')
    again = {path: lines for path in users if (lines := _written(number, path))}
    assert not again, f'{what} ({number}) written again (import it from {owner}): {again}'


def test_the_users_hold_the_owners_value():
    assert BASE.induct_px_per_m == INDUCT_PX_PER_M == induct_px_per_m(Stage1Config())
    assert INDUCT_PX_PER_M == 400.0 and BULLET_INDUCT_PX_PER_M == 300.0
    assert UNSEEN.induct_px_per_m == 320.0
    bullet = [d for d in recipe('two-world').more_data if d.engine == 'bullet']
    assert bullet and all(d.induct_px_per_m == BULLET_INDUCT_PX_PER_M for d in bullet)
