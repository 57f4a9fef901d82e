# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Streaming bag readers: raw messages, stow events, a summary; crash-truncated bags too.

A message that does not decode, or an image whose sizes do not fit its data, is skipped and
reported (a :class:`Skipped` record, a logged warning) instead of ending the read: one bad
message never costs the rest of a bag.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
import logging
import os
from pathlib import Path
from typing import Any

from mcap.exceptions import McapError
from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader
from rosbags.rosbag2 import Reader
from rosbags.rosbag2.errors import ReaderError

from forest_model.bag.schema import (
    EVENT_TOPICS,
    OPTIONAL_TOPICS,
    TOPICS,
    PodStowRecord,
    event_from_messages,
    image_from_msg,
    pod_stow_from_message,
    stamp_of,
)
from forest_model.bag.typestore import forest_typestore
from forest_model.errors import BagFormatError
from forest_model.types import StowEvent

__all__ = ['BagInfo', 'RawMessage', 'SkipReport', 'Skipped', 'bag_info', 'check_message',
           'iter_events', 'iter_pod_stows', 'iter_raw', 'mcap_file']

RawMessage = tuple[str, str, bytes, int]  # topic, msgtype, cdr bytes, log time ns
_SCHEMA_TOPICS = frozenset(EVENT_TOPICS)
_REQUIRED_TOPICS = _SCHEMA_TOPICS - frozenset(OPTIONAL_TOPICS)
#: How long (log time) an event complete but for its optional parts waits for them.
OPTIONAL_WAIT_NS = 2_000_000_000
_POD = TOPICS['pod_stow']
_IMAGE = 'sensor_msgs/msg/Image'
#: Skipped messages logged one by one per read; beyond, only the total at the end.
LOGGED_SKIPS = 20
_log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Skipped:
    """A message (or event) a reader left out, and why."""

    topic: str
    stamp_ns: int | None   # None when the message did not decode
    log_time_ns: int
    reason: str

    def __str__(self) -> str:
        stamp = 'stamp unreadable' if self.stamp_ns is None else f'stamp {self.stamp_ns}'
        return f'{self.topic} ({stamp}, log time {self.log_time_ns}): {self.reason}'


def check_message(store: Any, topic: str, msgtype: str, data: bytes
                  ) -> tuple[Any, str | None, int | None]:
    """Decode one CDR message and check that an image's data fits its sizes.

    :returns: (message, None, stamp), or (None, reason, stamp or None) when it is unusable.
    """
    try:
        msg = store.deserialize_cdr(data, msgtype)
    except Exception as exc:  # noqa: BLE001 - rosbags raises several types
        return None, f'cannot decode {len(data)} bytes as {msgtype}: {exc}', None
    stamp = stamp_of(msg) if hasattr(msg, 'header') else None
    if msgtype == _IMAGE:
        try:
            image_from_msg(msg, topic)
        except BagFormatError as exc:
            return None, str(exc), stamp
    return msg, None, stamp


class SkipReport:
    """Collects skips of one read: into the caller's list, a warning for the first few."""

    def __init__(self, path: str | os.PathLike, into: list | None):
        self.path, self.into, self.count = path, into, 0

    def add(self, skip: Skipped) -> None:
        self.count += 1
        if self.into is not None:
            self.into.append(skip)
        if self.count <= LOGGED_SKIPS:
            _log.warning('%s: skipped %s', self.path, skip)

    def close(self) -> None:
        if self.count > LOGGED_SKIPS:
            _log.warning('%s: skipped %d messages in all (the first %d named above)', self.path,
                         self.count, LOGGED_SKIPS)


def mcap_file(path: str | os.PathLike) -> Path:
    """Return the .mcap file of a bag directory (or the path itself when it is a file)."""
    path = Path(path)
    if path.is_file():
        return path
    if not path.is_dir():
        raise BagFormatError(f'bag {path}: no such file or directory')
    files = sorted(path.glob('*.mcap'))
    if len(files) != 1:
        raise BagFormatError(f'bag {path}: expected one .mcap file, found {len(files)}')
    return files[0]


def _rosbags_reader(path: Path) -> Reader | None:
    """Open with rosbags, or return None when it cannot (no metadata.yaml, no footer)."""
    target = path if (path.is_dir() and (path / 'metadata.yaml').exists()) else mcap_file(path)
    try:
        reader = Reader(target)
        reader.open()
    except ReaderError:
        return None
    return reader


def _stream_raw(path: Path, topics: set[str]) -> Iterator[RawMessage]:
    """Read complete records in file order with the mcap library; stop at a truncated tail."""
    channels: dict[int, tuple[str, str]] = {}
    schemas: dict[int, str] = {}
    with mcap_file(path).open('rb') as fh:
        records = StreamReader(fh, skip_magic=False).records
        while True:
            try:
                rec = next(records)
            except StopIteration:
                return
            except (McapError, EOFError, ValueError, OSError):
                return  # truncated by a crash: everything before is intact
            if isinstance(rec, Schema):
                schemas[rec.id] = rec.name
            elif isinstance(rec, Channel):
                topics.add(rec.topic)
                channels[rec.id] = (rec.topic, schemas.get(rec.schema_id, ''))
            elif isinstance(rec, Message) and rec.channel_id in channels:
                topic, msgtype = channels[rec.channel_id]
                yield topic, msgtype, bytes(rec.data), int(rec.log_time)


def _raw(path: Path, topics: set[str]) -> tuple[Iterator[RawMessage], bool]:
    """Return (messages, topics_final); topics is filled with the bag's topics."""
    reader = _rosbags_reader(path)
    if reader is None:
        return _stream_raw(path, topics), False
    topics.update(c.topic for c in reader.connections)

    def gen() -> Iterator[RawMessage]:
        try:
            for conn, log_time, data in reader.messages():
                yield conn.topic, conn.msgtype, bytes(data), int(log_time)
        finally:
            reader.close()
    return gen(), True


def iter_raw(path: str | os.PathLike) -> Iterator[RawMessage]:
    """Yield (topic, msgtype, cdr_bytes, log_time_ns) of every message in log-time order.

    A bag whose writer was killed (no metadata.yaml, no MCAP summary) is read with the mcap
    streaming reader up to its last complete chunk, in file (= write) order.
    """
    messages, _ = _raw(Path(path), set())
    yield from messages


def iter_events(path: str | os.PathLike, *, skipped: list[Skipped] | None = None
                ) -> Iterator[StowEvent]:
    """Stream the stow events of a bag, buffering by header.stamp.

    An event is yielded as soon as it has a message on every schema topic present in the bag,
    or on all but the optional ones (a cell publishes them with the pre phase, for some stows
    only) OPTIONAL_WAIT_NS of log time after the rest (a recording logs parts as they arrive);
    events still incomplete at the end (e.g. no post phase) are yielded last, in stamp
    order, with their missing fields None. Undecodable or invalid messages, and events that
    cannot be built from what is left (no pre-stow image, ...), are skipped: appended to
    ``skipped`` when given, and logged (the first LOGGED_SKIPS of them).
    """
    store = forest_typestore()
    topics: set[str] = set()
    messages, final = _raw(Path(path), topics)
    pending: dict[int, dict] = {}
    report = SkipReport(path, skipped)

    required_since: dict[int, int] = {}   # stamp -> log time its required parts were in

    def complete(stamp: int, msgs: dict, now: int) -> bool:
        # every topic of the bag; or every one but the optional parts, which come with the
        # pre phase or never: waited for OPTIONAL_WAIT_NS of log time after the rest
        present = _SCHEMA_TOPICS & topics
        if present <= msgs.keys():
            return True
        if not (present & _REQUIRED_TOPICS) <= msgs.keys():
            return False
        since = required_since.setdefault(stamp, now)
        return now - since >= OPTIONAL_WAIT_NS

    def event(stamp: int, msgs: dict):
        try:
            return event_from_messages(msgs)
        except (BagFormatError, ValueError) as exc:   # InvalidInputError is a ValueError
            report.add(Skipped(TOPICS['context'].name, stamp, -1, f'event not usable: {exc}'))
            return None

    for topic, msgtype, data, log_time in messages:
        if topic not in _SCHEMA_TOPICS:
            continue
        msg, reason, stamp = check_message(store, topic, msgtype, data)
        if msg is None:
            report.add(Skipped(topic, stamp, log_time, reason))
            continue
        pending.setdefault(stamp, {})[topic] = msg
        # With the topic set still growing (recovered bag), wait for a newer stamp first.
        ready = [s for s, m in pending.items()
                 if (final or s != stamp) and complete(s, m, log_time)]
        for s in sorted(ready):
            required_since.pop(s, None)
            built = event(s, pending.pop(s))
            if built is not None:
                yield built
    for s in sorted(pending):
        if TOPICS['context'].name in pending[s]:
            built = event(s, pending[s])
            if built is not None:
                yield built
    report.close()


def iter_pod_stows(path: str | os.PathLike, *, skipped: list[Skipped] | None = None
                   ) -> Iterator[PodStowRecord]:
    """Stream the pod stows (/pod/stow) of a bag in log-time order (none when it has none).
    A message that does not decode, or whose images do not, is skipped as iter_events skips
    (appended to ``skipped``, logged)."""
    store = forest_typestore()
    report = SkipReport(path, skipped)
    for topic, msgtype, data, log_time in iter_raw(path):
        if topic != _POD.name:
            continue
        msg, reason, stamp = check_message(store, topic, msgtype, data)
        if msg is not None:
            try:
                yield pod_stow_from_message(msg)
                continue
            except (BagFormatError, ValueError) as exc:
                reason = str(exc)
        report.add(Skipped(topic, stamp, log_time, reason))
    report.close()


@dataclass(frozen=True)
class BagInfo:
    """Summary of a bag."""

    path: str
    message_count: int
    events: int
    topics: dict[str, tuple[str, int]]  # topic -> (msgtype, count)
    start_ns: int
    end_ns: int
    recovered: bool  # read without metadata.yaml / MCAP summary
    pod_stows: int = 0   # messages on /pod/stow


def bag_info(path: str | os.PathLike) -> BagInfo:
    """Count messages per topic, events (messages on /stow/context) and pod stows of a bag."""
    path = Path(path)
    reader = _rosbags_reader(path)
    counts: dict[str, list] = {}
    if reader is not None:
        try:
            for c in reader.connections:
                entry = counts.setdefault(c.topic, [c.msgtype, 0])
                entry[1] += c.msgcount
            start, end = (reader.start_time, reader.end_time) if reader.message_count else (0, 0)
        finally:
            reader.close()
    else:
        start, end = 2**63 - 1, 0
        for topic, msgtype, _, log_time in _stream_raw(path, set()):
            counts.setdefault(topic, [msgtype, 0])[1] += 1
            start, end = min(start, log_time), max(end, log_time + 1)
        start = 0 if end == 0 else start
    topics = {k: (v[0], int(v[1])) for k, v in sorted(counts.items())}
    return BagInfo(str(path), sum(v[1] for v in topics.values()),
                   topics.get(TOPICS['context'].name, ('', 0))[1], topics, int(start), int(end),
                   reader is None, topics.get(_POD.name, ('', 0))[1])
