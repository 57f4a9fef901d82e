# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Rewrite a crash-truncated bag as a complete one (summary and metadata.yaml)."""

from __future__ import annotations

import os
from pathlib import Path

from forest_model.bag.reader import Skipped, SkipReport, check_message, iter_raw
from forest_model.bag.typestore import forest_typestore
from forest_model.bag.writer import BagWriter

__all__ = ['recover']


def recover(path: str | os.PathLike, out: str | os.PathLike, *,
            skipped: list[Skipped] | None = None) -> int:
    """Copy every readable message of bag ``path`` into a new bag ``out``; return the count.

    Messages that do not decode (or images whose sizes do not fit their data) are left out,
    appended to ``skipped`` when given and logged, so that ``out`` always reads back.
    """
    count = 0
    store = forest_typestore()
    report = SkipReport(path, skipped)
    with BagWriter(Path(out)) as writer:
        for topic, msgtype, data, log_time in iter_raw(path):
            if msgtype in store.types:
                msg, reason, stamp = check_message(store, topic, msgtype, data)
                if msg is None:
                    report.add(Skipped(topic, stamp, log_time, reason))
                    continue
            writer.write_raw(topic, msgtype, data, log_time)
            count += 1
    report.close()
    return count
