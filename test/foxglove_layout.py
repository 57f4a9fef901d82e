# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""What config/foxglove_layout.json shows: its panels, the topics they name (a user script's
output stands for the script's inputs) and its message paths, parsed as Foxglove reads them."""

from __future__ import annotations

from dataclasses import dataclass
import json
from pathlib import Path
import re

REPO = Path(__file__).resolve().parents[1]
LAYOUT = REPO / 'config' / 'foxglove_layout.json'


_SCRIPT_INPUTS = re.compile(r'^export const inputs = \[([^\]]*)\];$', re.M)
_SCRIPT_OUTPUT = re.compile(r'^export const output = "([^"]+)";$', re.M)
_STRING = re.compile(r'"([^"]*)"')
# A message path: /topic, then .field, [index] and {field==value} filters.
_PATH = re.compile(r'(/[\w/]+)((?:\.\w+|\[\d+\]|\{[^}]*\})*)')
_PART = re.compile(r'\.(\w+)|\[(\d+)\]|\{(\w+)==([^}]+)\}')


def load(path: Path = LAYOUT) -> dict:
    return json.loads(path.read_text(encoding='utf-8'))


def panel_ids(tree) -> list[str]:
    """The panel ids of a layout tree (a panel id, or a split of two trees), in order."""
    if isinstance(tree, str):
        return [tree]
    return panel_ids(tree['first']) + panel_ids(tree['second'])


@dataclass(frozen=True)
class Script:
    name: str
    inputs: tuple[str, ...]
    output: str
    source: str

    def message_fields(self) -> set[str]:
        """The fields of its input message the script reads (``event.message.<field>``)."""
        return set(re.findall(r'event\.message\.(\w+)', self.source))


def scripts(layout: dict) -> dict[str, Script]:
    """output topic -> user script."""
    out = {}
    for node in layout['userNodes'].values():
        source = node['sourceCode']
        inputs = _SCRIPT_INPUTS.search(source)
        output = _SCRIPT_OUTPUT.search(source)
        assert inputs and output, f'user script {node["name"]!r}: no inputs or output export'
        out[output.group(1)] = Script(node['name'], tuple(_STRING.findall(inputs.group(1))),
                                      output.group(1), source)
    return out


@dataclass(frozen=True)
class MessagePath:
    """A Foxglove message path: topic, {field==value} filters and the field chain plotted."""

    text: str
    topic: str
    filters: tuple[tuple[str, bool | float | str], ...]
    fields: tuple[str | int, ...]

    def values(self, msg) -> list:
        """The values this path takes in a decoded message: [] when a filter rejects it."""
        if any(getattr(msg, name) != value for name, value in self.filters):
            return []
        for field in self.fields:
            msg = msg[field] if isinstance(field, int) else getattr(msg, field)
        return [msg]


def _value(text: str) -> bool | float | str:
    if text in ('true', 'false'):
        return text == 'true'
    if text[:1] in '\'"':
        return text[1:-1]
    return float(text)


def parse_path(text: str) -> MessagePath:
    match = _PATH.fullmatch(text)
    assert match, f'not a message path this test reads: {text!r}'
    filters, fields = [], []
    for field, index, name, value in _PART.findall(match.group(2)):
        if name:
            filters.append((name, _value(value.strip())))
        else:
            fields.append(field or int(index))
    return MessagePath(text, match.group(1), tuple(filters), tuple(fields))


def image_topics(layout: dict) -> dict[str, str]:
    """Image panel id -> the topic it shows (``imageMode.imageTopic``, older ``cameraTopic``)."""
    out = {}
    for pid, config in layout['configById'].items():
        if pid.startswith('Image!'):
            out[pid] = config.get('imageMode', {}).get('imageTopic') or config['cameraTopic']
    return out


def message_paths(layout: dict) -> dict[str, list[MessagePath]]:
    """Plot / RawMessages panel id -> its message paths."""
    out = {}
    for pid, config in layout['configById'].items():
        if pid.startswith('Plot!'):
            out[pid] = [parse_path(p['value']) for p in config['paths'] if p['enabled']]
        elif pid.startswith('RawMessages!'):
            out[pid] = [parse_path(config['topicPath'])]
    return out


def source_topics(layout: dict) -> set[str]:
    """Every data-source topic the layout shows: image topics, a script's inputs in place of
    its output, and the topic of every plot and raw-message path."""
    by_output = scripts(layout)
    topics = set()
    for topic in image_topics(layout).values():
        topics.update(by_output[topic].inputs if topic in by_output else (topic,))
    for paths in message_paths(layout).values():
        topics.update(p.topic for p in paths)
    return topics
