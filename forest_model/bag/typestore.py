# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""A rosbags typestore with ROS 2 Jazzy types plus the forest_interfaces messages."""

from __future__ import annotations

from functools import lru_cache
import os
from pathlib import Path
import sys

from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from forest_model.errors import BagFormatError

__all__ = ['find_msg_dir', 'forest_typestore']

_PACKAGE = 'forest_interfaces'


def _candidates() -> list[Path]:
    out: list[Path] = []
    env = os.environ.get('FOREST_INTERFACES_MSG_DIR')
    if env:
        out.append(Path(env))
    out.append(Path(__file__).resolve().parents[2] / _PACKAGE / 'msg')
    prefixes = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    prefixes.append(sys.prefix)
    out.extend(Path(p) / 'share' / _PACKAGE / 'msg' for p in prefixes)
    return out


def find_msg_dir() -> Path:
    """Return the first directory holding forest_interfaces/msg/*.msg.

    Order: $FOREST_INTERFACES_MSG_DIR, the repository checkout, then
    <prefix>/share/forest_interfaces/msg for each AMENT_PREFIX_PATH entry and sys.prefix.
    """
    tried = _candidates()
    for path in tried:
        if path.is_dir() and any(path.glob('*.msg')):
            return path
    raise BagFormatError(
        'forest_interfaces msg definitions not found; tried '
        + ', '.join(str(p) for p in tried) + ' (set FOREST_INTERFACES_MSG_DIR)')


@lru_cache(maxsize=1)
def forest_typestore() -> Typestore:
    """Return the (cached) Jazzy typestore with forest_interfaces/msg/* registered."""
    store = get_typestore(Stores.ROS2_JAZZY)
    types: dict = {}
    for path in sorted(find_msg_dir().glob('*.msg')):
        name = f'{_PACKAGE}/msg/{path.stem}'
        types.update(get_types_from_msg(path.read_text(encoding='utf-8'), name))
    store.register(types)
    return store
