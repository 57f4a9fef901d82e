# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""docs/results/README.md's confidence reliability table: each row is its committed
metrics.json's Spearman, and a row of the paper protocol (item from the post-stow mask)
says that its item is informed by the ground truth."""

import json
from pathlib import Path

from markdown_tables import table_rows

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / 'docs' / 'results'
#: the table's set column -> the committed metrics it is made of
SOURCES = {'test': RESULTS / 'shipped_test' / 'metrics.json',
           'unseen world': RESULTS / 'shipped_test' / 'unseen' / 'metrics.json'}
MODES = {'direct insert': 'direct_insert', 'sweep insert': 'sweep_insert'}


def reliability_rows() -> list[list[str]]:
    return table_rows((RESULTS / 'README.md').read_text(), '## Confidence reliability')


def test_paper_rows_say_their_item_is_ground_truth_informed():
    rows = reliability_rows()
    assert {r[1] for r in rows if r[1] == 'product'}, 'no product rows in the table'
    for row in rows:
        protocol = row[1]
        if protocol != 'product':
            assert protocol.startswith('paper') and 'ground-truth' in protocol, \
                f'docs/results/README.md: reliability row {row[:3]} does not say that the ' \
                f"paper protocol's item (the post-stow mask) is ground-truth-informed"


def test_reliability_rows_are_the_committed_results():
    for row in reliability_rows():
        metrics = json.loads(SOURCES[row[0]].read_text())
        name = 'product' if row[1] == 'product' else 'paper'
        method = next(m for m, p in metrics['inputs']['protocols'].items()
                      if p['protocol'] == name)
        want = metrics['reliability'][method][MODES[row[2]]]['spearman']
        assert row[3] == f'{want:.3f}', f'{row[:3]}: Spearman {row[3]}, metrics {want:.3f}'
