# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""docs/design.md matches the code: its node-parameter and command-line tables are the
generated ones, and it names every topic, message, service and checkpoint format."""

from pathlib import Path

from forest_model.bag.schema import TOPICS
from forest_model.world.checkpoint import FORMAT_DLO, FORMAT_PLACEMENT, FORMAT_VAE, FORMAT_WORLD
from forest_ros import write_config

REPO = Path(__file__).resolve().parents[1]
DESIGN = REPO / 'docs' / 'design.md'


def test_generated_tables_are_current():
    text = DESIGN.read_text()
    assert text.count('<!-- generated: ') == len(write_config.NODES) + len(
        write_config.CLI_TABLES)
    assert write_config.render_design(text) == text, (
        'docs/design.md is stale: run python -m forest_ros.write_config')


def test_the_contracts_are_named():
    text = DESIGN.read_text()
    topics = [t.name for k, t in TOPICS.items() if k != 'ground_truth']   # bags/README.md's
    interfaces = [p.stem for p in (REPO / 'forest_interfaces').glob('*/*.*')
                  if p.suffix in ('.msg', '.srv') and p.stem not in (
                      'StowIntent', 'ItemProperties', 'StowGroundTruth')]   # parts of others
    formats = (FORMAT_VAE, FORMAT_PLACEMENT, FORMAT_WORLD, FORMAT_DLO)
    missing = [n for n in (*topics, *interfaces, *formats) if f'`{n}' not in text and
               f'{n}`' not in text and f' {n}' not in text]
    assert not missing, f'docs/design.md does not name {missing}'
