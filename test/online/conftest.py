# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Stows of the sample bag for the engine and policy tests: one per mode, as StowQuery."""

import pytest

from forest_model.bag import iter_events
from forest_model.online.engine import StowQuery


def stow_query(event) -> StowQuery:
    """The query of a bag event, as foresight_node builds it from the topics."""
    return StowQuery(stow_id=event.stow_id, pre_rgb=event.pre_rgb, pre_labels=event.pre_labels,
                     induct_rgb=event.induct_rgb, props=event.props,
                     bin_width_m=event.bin_width_m, bin_height_m=event.bin_height_m)


@pytest.fixture(scope='session')
def events(sample_test_bag):
    """The first event of each stow mode in the sample bag: mode -> event."""
    out = {}
    for event in iter_events(sample_test_bag):
        out.setdefault(event.intent.mode, event)
        if len(out) == 2:
            return out
    raise AssertionError('sample bag lacks a mode')
