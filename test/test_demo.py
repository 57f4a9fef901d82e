# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""`forest demo` (the README's main job) runs end to end and reports what it measured."""

import json
from pathlib import Path
import subprocess
import sys

from forest_model.cli import main


def test_forest_demo_runs_and_summarizes(world_checkpoint, sample_test_bag, tmp_path):
    out = tmp_path / 'demo'
    forest = Path(sys.executable).with_name('forest')
    result = subprocess.run(
        [str(forest), 'demo', '--checkpoint', str(world_checkpoint), '--bag',
         str(sample_test_bag), '--events', '4', '--steps', '5', '--planner-steps', '3',
         '--rate', '2', '--out', str(out), '--timeout', '300', '--node-param', 'fallback:=auto'],
        capture_output=True, text=True, timeout=400)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['events'] == 4 and summary['predictions'] == 4
    assert summary['scored'] + summary['not_scored'] == 4
    assert summary['planner']['choices'] == 4
    assert 0.0 <= summary['all']['forest_n_iou'] <= 1.0
    # fallback: auto never switches within 4 stows (min_count 20): all published from FOREST
    assert summary['all']['fallback_stows'] == 0
    published, own = summary['all']['published_n_iou'], summary['all']['forest_n_iou']
    assert published == own  # exact: the same scores averaged the same way
    assert 'FOREST N-IoU' in result.stdout and 'CP+G N-IoU' in result.stdout
    assert len(list((out / 'overlays').glob('*.png'))) == 4
    assert (out / 'overlays.png').is_file()
    assert (out / 'recording' / 'metadata.yaml').is_file()


def test_forest_demo_hands_node_parameters_to_the_node(world_checkpoint, sample_test_bag,
                                                       tmp_path, capsys):
    """--node-param reaches foresight_node, which checks it: a bad value stops the demo with
    the node's own error; a malformed option is refused before anything starts."""
    common = ['demo', '--checkpoint', str(world_checkpoint), '--bag', str(sample_test_bag),
              '--events', '1', '--no-planner', '--out', str(tmp_path / 'demo')]
    assert main([*common, '--node-param', 'fallback:=sometimes']) == 1
    err = capsys.readouterr().err
    assert 'fallback' in err and 'sometimes' in err, err[-2000:]
    assert main([*common, '--node-param', 'fallback=auto']) == 1
    assert 'NAME:=VALUE' in capsys.readouterr().err
