# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""ARMBench-as-bag IO: rosbags MCAP writer and streaming readers of stow events."""

from forest_model.bag.reader import (
    BagInfo,
    Skipped,
    bag_info,
    check_message,
    iter_events,
    iter_pod_stows,
    iter_raw,
    mcap_file,
)
from forest_model.bag.recover import recover
from forest_model.bag.schema import STOW_DURATION_NS, TOPICS
from forest_model.bag.typestore import find_msg_dir, forest_typestore
from forest_model.bag.writer import BagWriter

__all__ = [
    'BagInfo',
    'BagWriter',
    'STOW_DURATION_NS',
    'Skipped',
    'TOPICS',
    'bag_info',
    'check_message',
    'find_msg_dir',
    'forest_typestore',
    'iter_events',
    'iter_pod_stows',
    'iter_raw',
    'mcap_file',
    'recover',
]
