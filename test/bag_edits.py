# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Bags whose messages a test alters before they are written (hostile or foreign input)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from forest_model.bag import BagWriter
from forest_model.bag.schema import event_to_messages
from forest_model.bag.typestore import forest_typestore
from forest_model.types import StowEvent


def write_altered(bag: Path, events: Sequence[StowEvent],
                  alter: Callable[[int, str, Any], None]) -> Path:
    """Write every message of the events, after alter(event index, topic, message) may
    change the message in place."""
    store = forest_typestore()
    with BagWriter(bag) as w:
        for i, e in enumerate(events):
            for topic, msgtype, msg, log_time in event_to_messages(store, e):
                alter(i, topic, msg)
                w.write_raw(topic, msgtype, store.serialize_cdr(msg, msgtype), log_time)
    return bag
