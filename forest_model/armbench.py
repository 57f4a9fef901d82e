# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""ARMBench-style stow directory <-> StowEvent, and the `forest armbench2bag` converter.

The layout is OUR ASSUMPTION (Amazon has not published the stow subset's file layout; see
bags/README.md):

    ARMBENCH_DIR/Stows/<stow-id>/PreStowRGB.jpg     pre-stow frontal RGB of the bin
                                 PostStowRGB.jpg    post-stow frontal RGB
                                 InductRGB.jpg      the item at the induct station
                                 annotation.json    see ANNOTATION_KEYS
                                 PreStowMasks.png   optional 16-bit label image (0 = none)
                                 PostStowMasks.png  optional 16-bit label image
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
import json
import math
from pathlib import Path

import cv2
import numpy as np
from tqdm import tqdm

from forest_model.bag import BagWriter
from forest_model.errors import InvalidInputError
from forest_model.types import PROPERTY_NAMES, ItemProps, StowEvent, StowIntent, StowMode

__all__ = ['ANNOTATION_KEYS', 'ConvertReport', 'LAYOUT', 'add_arguments', 'convert',
           'read_stow_dir', 'run', 'write_stow_dir']

ANNOTATION_KEYS = {
    'stow_id': 'string, equal to the folder name',
    'bin_id': 'string',
    'timestamp_ns': 'integer, nanoseconds since the Unix epoch',
    'intent': "{'mode': 'direct_insert' | 'sweep_insert', 'placement_box': [x1, y1, x2, y2], "
              "'sweep_box': [x1, y1, x2, y2] or null}, normalized bin coordinates",
    'item_attributes': '{' + ', '.join(f"'{n}': bool" for n in PROPERTY_NAMES) + '}',
    'bin_size_m': "{'width': float, 'height': float}",
    'success': 'bool',
    'lo_before_m': 'float (optional)',
    'lo_after_m': 'float (optional)',
}
LAYOUT = '\n'.join((__doc__ or '').split('\n')[5:12]).rstrip()
_MODES = {'direct_insert': StowMode.DIRECT_INSERT, 'sweep_insert': StowMode.SWEEP_INSERT}
_IMAGES = {'pre_rgb': 'PreStowRGB.jpg', 'post_rgb': 'PostStowRGB.jpg',
           'induct_rgb': 'InductRGB.jpg'}
_MASKS = {'pre_labels': 'PreStowMasks.png', 'post_labels': 'PostStowMasks.png'}


def write_stow_dir(event: StowEvent, root: str | Path, *, jpeg_quality: int = 95) -> Path:
    """Write one event in the assumed layout under root/Stows/<stow-id>/; return the folder."""
    folder = Path(root) / 'Stows' / event.stow_id
    folder.mkdir(parents=True, exist_ok=True)
    for key, name in _IMAGES.items():
        img = getattr(event, key)
        if img is not None:
            cv2.imwrite(str(folder / name), img[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY,
                                                             jpeg_quality])
    for key, name in _MASKS.items():
        lab = getattr(event, key)
        if lab is not None:
            cv2.imwrite(str(folder / name), lab.astype(np.uint16))
    mode = {v: k for k, v in _MODES.items()}[event.intent.mode]
    ann = {'stow_id': event.stow_id, 'bin_id': event.bin_id, 'timestamp_ns': int(event.stamp_ns),
           'intent': {'mode': mode, 'placement_box': list(event.intent.placement_box),
                      'sweep_box': (list(event.intent.sweep_box)
                                    if event.intent.sweep_box is not None else None)},
           'item_attributes': {n: bool(getattr(event.props, n)) for n in PROPERTY_NAMES},
           'bin_size_m': {'width': event.bin_width_m, 'height': event.bin_height_m},
           'success': bool(event.success), 'lo_before_m': event.lo_before_m,
           'lo_after_m': event.lo_after_m}
    (folder / 'annotation.json').write_text(json.dumps(ann, indent=1), encoding='utf-8')
    return folder


def _field(ann: dict, key: str, path: Path):
    if key not in ann:
        raise InvalidInputError(f'{path}: missing field {key!r}')
    return ann[key]


def read_stow_dir(folder: str | Path) -> StowEvent:
    """Read one Stows/<stow-id>/ folder; InvalidInputError names the file and field."""
    folder = Path(folder)
    ann_path = folder / 'annotation.json'
    if not ann_path.is_file():
        raise InvalidInputError(f'{ann_path}: missing file')
    try:
        ann = json.loads(ann_path.read_text(encoding='utf-8'))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise InvalidInputError(f'{ann_path}: corrupt JSON ({exc})') from exc
    if not isinstance(ann, dict):
        raise InvalidInputError(f'{ann_path}: expected a JSON object')
    images = {}
    for key, name in {**_IMAGES, **_MASKS}.items():
        p = folder / name
        if not p.is_file():
            if key in _MASKS:
                images[key] = None
                continue
            raise InvalidInputError(f'{p}: missing image')
        flags = cv2.IMREAD_UNCHANGED if key in _MASKS else cv2.IMREAD_COLOR
        img = cv2.imread(str(p), flags)
        if img is None:
            raise InvalidInputError(f'{p}: unreadable image')
        images[key] = img.astype(np.uint16) if key in _MASKS else img[..., ::-1].copy()
    try:
        intent_d = _field(ann, 'intent', ann_path)
        mode_s = _field(intent_d, 'mode', ann_path)
        if mode_s not in _MODES:
            raise InvalidInputError(f'{ann_path}: intent.mode {mode_s!r} not in {list(_MODES)}')
        intent = StowIntent(_MODES[mode_s], _field(intent_d, 'placement_box', ann_path),
                            intent_d.get('sweep_box'))
    except InvalidInputError as exc:
        raise InvalidInputError(f'{ann_path}: intent: {exc}') from exc
    attrs = _field(ann, 'item_attributes', ann_path)
    missing = [n for n in PROPERTY_NAMES if n not in attrs]
    if missing:
        raise InvalidInputError(f'{ann_path}: item_attributes: missing {missing}')
    size = _field(ann, 'bin_size_m', ann_path)
    width, height = float(_field(size, 'width', ann_path)), float(_field(size, 'height',
                                                                          ann_path))
    if not (0 < width < 5 and 0 < height < 5):
        raise InvalidInputError(f'{ann_path}: bin_size_m out of range: {width} x {height}')
    stow_id = str(_field(ann, 'stow_id', ann_path))
    return StowEvent(
        stow_id=stow_id, bin_id=str(_field(ann, 'bin_id', ann_path)),
        stamp_ns=int(_field(ann, 'timestamp_ns', ann_path)), intent=intent,
        props=ItemProps(**{n: bool(attrs[n]) for n in PROPERTY_NAMES}),
        bin_width_m=width, bin_height_m=height, success=bool(_field(ann, 'success', ann_path)),
        lo_before_m=float(ann.get('lo_before_m', math.nan)),
        lo_after_m=float(ann.get('lo_after_m', math.nan)), **images)


@dataclass
class ConvertReport:
    """Outcome of a conversion."""

    converted: int
    failed: list[tuple[str, str]]  # (folder, reason)


def convert(armbench_dir: str | Path, out: str | Path, *, progress: bool = True
            ) -> ConvertReport:
    """Convert every Stows/<stow-id>/ folder into one bag; broken folders are reported."""
    stows = Path(armbench_dir) / 'Stows'
    if not stows.is_dir():
        raise InvalidInputError(f'{stows}: missing folder (expected ARMBENCH_DIR/Stows/)')
    folders = sorted(p for p in stows.iterdir() if p.is_dir())
    good, failed, seen = [], [], {}
    for folder in tqdm(folders, desc='read', unit='event', disable=not progress):
        try:
            ev = read_stow_dir(folder)
            if ev.stow_id in seen:
                raise InvalidInputError(f'{folder / "annotation.json"}: stow_id '
                                        f'{ev.stow_id!r} duplicates {seen[ev.stow_id]}')
            seen[ev.stow_id] = folder.name
            good.append((ev.stamp_ns, folder))
        except InvalidInputError as exc:
            failed.append((folder.name, str(exc)))
    if good:
        with BagWriter(out) as writer:
            for _, folder in sorted(good):  # log time order; events read again (streaming)
                writer.write_event(read_stow_dir(folder))
    return ConvertReport(len(good), failed)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of `forest armbench2bag`."""
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.description = (
        'Convert an ARMBench-style stow directory into an ARMBench-as-bag (rosbag2 MCAP).\n\n'
        'ASSUMED layout (not published by Amazon; ours, see bags/README.md):\n'
        + LAYOUT + '\n\n'
        'annotation.json fields:\n'
        + '\n'.join(f'  {k}: {v}' for k, v in ANNOTATION_KEYS.items())
        + '\n\nBroken events are reported with the file and field and skipped; exit code 0\n'
        'when at least one event converted.')
    parser.add_argument('armbench_dir', type=Path, help='folder that holds Stows/')
    parser.add_argument('out', type=Path, help='bag directory to create (must not exist)')


def run(args: argparse.Namespace) -> int:
    """Entry point of `forest armbench2bag`."""
    report = convert(args.armbench_dir, args.out)
    for folder, reason in report.failed:
        print(f'skipped {folder}: {reason}')
    print(f'converted {report.converted} events, skipped {len(report.failed)} -> {args.out}')
    return 0 if report.converted else 1
