# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""The foresight node's recording survives SIGTERM (closed cleanly) and SIGKILL (flushed)."""

import signal

import pytest

from forest_model.bag import iter_raw

from .collector import record_scored_stows

EVENTS = 3


@pytest.mark.parametrize('sig', [signal.SIGTERM, signal.SIGKILL], ids=['sigterm', 'sigkill'])
def test_recording_readable_after_signal(sig, ros_context, world_checkpoint, sample_test_bag,
                                         tmp_path):
    rc, output = record_scored_stows(ros_context, world_checkpoint, sample_test_bag, tmp_path,
                                     EVENTS, sig)
    assert rc == (-signal.SIGKILL if sig == signal.SIGKILL else 0), output[-2000:]
    recording = tmp_path / 'recording'
    counts = {}
    for topic, *_ in iter_raw(recording):
        counts[topic] = counts.get(topic, 0) + 1
    # Every stow scored before the signal was flushed with its prediction and score.
    assert counts.get('/forest/foresight') == EVENTS, counts
    assert counts.get('/forest/score') == EVENTS, counts
    assert counts.get('/stow/context') == EVENTS, counts
    assert (recording / 'metadata.yaml').exists() == (sig != signal.SIGKILL)
