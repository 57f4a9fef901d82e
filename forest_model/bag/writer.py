# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""BagWriter: stow events (or raw CDR from a recorder) into a rosbag2 MCAP bag."""

from __future__ import annotations

from functools import partial
import os
from pathlib import Path
from types import TracebackType

try:
    from compression import zstd  # Python >= 3.14
except ImportError:  # pragma: no cover - rosbags depends on the backport before 3.14
    from backports import zstd
from rosbags.interfaces import Connection
from rosbags.rosbag2 import Writer
from rosbags.rosbag2.enums import CompressionFormat, CompressionMode, StoragePlugin
from rosbags.rosbag2.errors import WriterError

from forest_model.bag.schema import (
    STOW_DURATION_NS,
    PodStowRecord,
    event_to_messages,
    pod_stow_to_message,
)
from forest_model.bag.typestore import forest_typestore
from forest_model.errors import BagFormatError
from forest_model.types import StowEvent

__all__ = ['BagWriter']


class BagWriter:
    """Write a rosbag2 directory (metadata.yaml + <name>.mcap) with zstd chunk compression.

    Everything written before the last :meth:`flush` survives a crash (SIGKILL) of the
    writing process; :func:`forest_model.bag.iter_raw` reads such a bag without its
    metadata.yaml and footer.
    """

    def __init__(self, path: str | os.PathLike, *, compression: bool = True,
                 duration_ns: int = STOW_DURATION_NS) -> None:
        self.path = Path(path)
        self.duration_ns = int(duration_ns)
        self._store = forest_typestore()
        self._writer = Writer(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
        if compression:
            self._writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        try:
            self._writer.open()
        except WriterError as exc:
            raise BagFormatError(f'bag {self.path}: {exc}') from exc
        storage = self._writer.storage
        if compression and getattr(storage, 'compression', '') == 'zstd':
            # rosbags compresses chunks at zstd's default level 3; level 1 is ~3x faster on
            # camera images for a few percent more bytes (bench/bench_bag.py).
            storage.compressor = partial(zstd.compress, level=1)
        self._connections: dict[str, Connection] = {}
        self._closed = False
        self.events_written = 0

    def _connection(self, topic: str, msgtype: str) -> Connection:
        conn = self._connections.get(topic)
        if conn is None:
            if msgtype not in self._store.types:
                raise BagFormatError(f'topic {topic}: unknown message type {msgtype!r}')
            conn = self._writer.add_connection(topic, msgtype, typestore=self._store)
            self._connections[topic] = conn
        elif conn.msgtype != msgtype:
            raise BagFormatError(f'topic {topic}: type {msgtype!r} differs from '
                                 f'{conn.msgtype!r} already in the bag')
        return conn

    def write_raw(self, topic: str, msgtype: str, cdr_bytes: bytes, log_time_ns: int) -> None:
        """Write one already CDR-serialized message (e.g. from rclpy.serialization)."""
        self._writer.write(self._connection(topic, msgtype), int(log_time_ns), cdr_bytes)

    def write_event(self, event: StowEvent) -> None:
        """Write every message of one stow event (pre phase at stamp, post at +duration)."""
        for topic, msgtype, msg, log_time in event_to_messages(
                self._store, event, duration_ns=self.duration_ns):
            self.write_raw(topic, msgtype, self._store.serialize_cdr(msg, msgtype), log_time)
        self.events_written += 1

    def write_pod_stow(self, pod: PodStowRecord) -> None:
        """Write one pod stow on /pod/stow, at its stamp."""
        topic, msgtype, msg, log_time = pod_stow_to_message(self._store, pod)
        self.write_raw(topic, msgtype, self._store.serialize_cdr(msg, msgtype), log_time)

    def flush(self) -> None:
        """End the current MCAP chunk and sync it to disk, so that it survives a crash."""
        storage = self._writer.storage
        if storage is None:
            return
        # rosbags has no public flush: close the pending chunk of its MCAP storage writer.
        if storage.chunk.bio.tell():
            storage.close_chunk()
        storage.bio.flush()
        os.fsync(storage.bio.fileno())

    def close(self) -> None:
        """Write the MCAP summary and metadata.yaml."""
        if not self._closed:
            self._closed = True
            self._writer.close()

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()
