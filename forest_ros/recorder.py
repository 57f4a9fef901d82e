# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""A node's MCAP recording: raw and message writes from any thread, closed once."""

from __future__ import annotations

import threading
import time
from typing import Any

from rclpy.serialization import serialize_message

from forest_model.bag import BagWriter
from forest_model.bag.schema import TOPICS

__all__ = ['Recorder']


class Recorder:
    """Writes what a node observed and published into a bag directory; '' = records nothing."""

    def __init__(self, path: str):
        self._lock = threading.Lock()
        self.writer = BagWriter(path) if path else None

    def raw(self, topic: str, msgtype: str, data: bytes, time_ns: int) -> None:
        if self.writer is not None:
            with self._lock:
                if self.writer is not None:   # closed meanwhile by shutdown
                    self.writer.write_raw(topic, msgtype, data, time_ns)

    def msg(self, topic: str, msgtype: str, msg: Any) -> None:
        if self.writer is not None:
            self.raw(topic, msgtype, serialize_message(msg), time.time_ns())

    def parts(self, parts: dict) -> None:
        """The raw messages of a complete, validated set of stow parts (an optional part
        filed as absent has no bytes: it is left out)."""
        for part, (_, data, received) in parts.items():
            if data:
                self.raw(TOPICS[part].name, TOPICS[part].msgtype, data, received)

    def flush(self) -> None:
        with self._lock:
            if self.writer is not None:
                self.writer.flush()

    def close(self) -> None:
        with self._lock:
            if self.writer is not None:
                self.writer.close()
                self.writer = None
