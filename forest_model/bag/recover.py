# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Rewrite a crash-truncated bag as a complete one (summary and metadata.yaml)."""

from __future__ import annotations

import os
from pathlib import Path

from forest_model.bag.reader import iter_raw
from forest_model.bag.writer import BagWriter

__all__ = ['recover']


def recover(path: str | os.PathLike, out: str | os.PathLike) -> int:
    """Copy every readable message of bag ``path`` into a new bag ``out``; return the count."""
    count = 0
    with BagWriter(Path(out)) as writer:
        for topic, msgtype, data, log_time in iter_raw(path):
            writer.write_raw(topic, msgtype, data, log_time)
            count += 1
    return count
