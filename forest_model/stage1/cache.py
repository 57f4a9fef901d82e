# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""The sharded sample cache: packed .npz shards, links.npz (chains) and an index.json manifest."""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
import json
import os
from pathlib import Path

import numpy as np

from forest_model.errors import BagFormatError, InvalidInputError
from forest_model.stage1.sample import Sample

__all__ = [
    'CACHE_VERSION',
    'INDEX_NAME',
    'LINKS_NAME',
    'SampleCache',
    'chain_links',
    'open_caches',
    'pack_samples',
    'unpack_sample',
    'write_shard',
    'write_subset',
]

#: 2: samples carry the induct-image item (Sample.induct_item).
CACHE_VERSION = 2
INDEX_NAME = 'index.json'
LINKS_NAME = 'links.npz'


def pack_samples(samples: list[Sample]) -> dict[str, np.ndarray]:
    """Pack samples of one resolution into flat arrays (slot masks bit-packed)."""
    r = samples[0].pre_rgb.shape[0]
    counts = np.array([s.n_slots for s in samples], dtype=np.int64)

    def bits(arrays: list[np.ndarray]) -> np.ndarray:
        flat = np.concatenate([a.reshape(a.shape[0], r * r) for a in arrays])  # (sum S, R*R)
        return np.packbits(flat, axis=1)

    def col(name: str, dtype) -> np.ndarray:
        return np.array([getattr(s, name) for s in samples], dtype=dtype)

    return {
        'resolution': np.array(r), 'slot_counts': counts,
        'stow_id': col('stow_id', str), 'bin_id': col('bin_id', str),
        'stamp_ns': col('stamp_ns', np.int64), 'success': col('success', bool),
        'intent': np.stack([s.intent for s in samples]).astype(np.float32),
        'props': np.stack([s.props for s in samples]).astype(np.float32),
        'pre_slots': bits([s.pre_slots for s in samples]),
        'post_slots': bits([s.post_slots for s in samples]),
        'item': bits([s.item[None] for s in samples]),
        'induct_item': bits([s.induct_item[None] for s in samples]),
        'pre_rgb': np.stack([s.pre_rgb for s in samples]).astype(np.uint8),
        'induct_rgb': np.stack([s.induct_rgb for s in samples]).astype(np.uint8),
        'bin_size_m': np.array([[s.bin_width_m, s.bin_height_m] for s in samples], np.float64),
        'lo_m': np.array([[s.lo_before_m, s.lo_after_m] for s in samples], np.float64),
    }


def write_shard(path: str | os.PathLike, samples: list[Sample]) -> None:
    """Write samples as one compressed shard (atomic rename)."""
    path = Path(path)
    tmp = path.with_suffix('.tmp.npz')
    np.savez_compressed(tmp, **pack_samples(samples))
    os.replace(tmp, path)


def write_subset(source: SampleCache, out: str | os.PathLike, keep: Iterable[int], *,
                 shard_size: int = 256, note: str = '') -> SampleCache:
    """A cache at ``out`` holding the samples of ``source`` at the indexes ``keep`` (in that
    order), with their chain links and the source's stage-1 config (e.g. one split of a
    recording). Its manifest names the source and ``note``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    for f in [out / INDEX_NAME, out / LINKS_NAME, *out.glob('shard-*.npz')]:
        f.unlink(missing_ok=True)
    samples = [source[i] for i in keep]
    shards = []
    for k in range(0, len(samples), shard_size):
        part = samples[k:k + shard_size]
        name = f'shard-00000-{len(shards):04d}.npz'
        write_shard(out / name, part)
        shards.append({'file': name, 'count': len(part), 'modes': [s.mode for s in part]})
    np.savez(out / LINKS_NAME, stow_id=np.array([s.stow_id for s in samples], dtype=str),
             chain_prev=np.array([s.chain_prev for s in samples], dtype=str),
             chain_step=np.array([s.chain_step for s in samples], dtype=np.int64))
    manifest = {'version': CACHE_VERSION, 'config': source.config,
                'inputs': {'subset_of': str(source.path), 'note': note},
                'counts': {'events': len(samples), 'kept': len(samples), 'rejected': 0},
                'rejected': {}, 'shards': shards, 'rejections': [], 'skipped': []}
    tmp = out / (INDEX_NAME + '.tmp')
    tmp.write_text(json.dumps(manifest, indent=1))
    os.replace(tmp, out / INDEX_NAME)
    return SampleCache(out)


def unpack_sample(arrays: dict[str, np.ndarray], offsets: np.ndarray, i: int,
                  chain_prev: str = '', chain_step: int = 0) -> Sample:
    """Sample i of a loaded shard; offsets = cumulative slot counts with a leading 0."""
    r = int(arrays['resolution'])
    a, b = int(offsets[i]), int(offsets[i + 1])

    def unbits(key: str, lo: int, hi: int) -> np.ndarray:
        flat = np.unpackbits(arrays[key][lo:hi], axis=1, count=r * r)
        return flat.reshape(hi - lo, r, r).astype(bool)

    return Sample(
        stow_id=str(arrays['stow_id'][i]), bin_id=str(arrays['bin_id'][i]),
        stamp_ns=int(arrays['stamp_ns'][i]), chain_prev=chain_prev, chain_step=chain_step,
        intent=arrays['intent'][i].copy(), props=arrays['props'][i].copy(),
        pre_slots=unbits('pre_slots', a, b), post_slots=unbits('post_slots', a, b),
        pre_rgb=arrays['pre_rgb'][i].copy(), item=unbits('item', i, i + 1)[0],
        induct_rgb=arrays['induct_rgb'][i].copy(),
        induct_item=unbits('induct_item', i, i + 1)[0],
        bin_width_m=float(arrays['bin_size_m'][i, 0]),
        bin_height_m=float(arrays['bin_size_m'][i, 1]),
        lo_before_m=float(arrays['lo_m'][i, 0]), lo_after_m=float(arrays['lo_m'][i, 1]),
        success=bool(arrays['success'][i]))


def chain_links(events: list[tuple]) -> dict[str, tuple[str, int]]:
    """Chain links of kept events from (stow_id, bin_id, stamp_ns, kept[, counterfactual]) of
    every event.

    Events of one bin in stamp order form a chain; a chain restarts (chain_prev '', step 0)
    after a rejected event, so consecutive cache samples are always physically consecutive.
    A counterfactual branch (``forest sim --branches``: an alternative executed from the
    same pre-stow state, which the bin did not continue from) is no step of its bin's chain:
    it stands alone (chain_prev '', step 0) and neither links nor breaks the chain.
    """
    out: dict[str, tuple[str, int]] = {}
    prev: dict[str, tuple[str, int] | None] = {}
    for stow_id, bin_id, _, kept, *rest in sorted(events, key=lambda e: (e[1], e[2], e[0])):
        if rest and rest[0]:
            if kept:
                out[stow_id] = ('', 0)
            continue
        last = prev.get(bin_id)
        if not kept:
            prev[bin_id] = None
            continue
        link = (last[0], last[1] + 1) if last is not None else ('', 0)
        out[stow_id] = link
        prev[bin_id] = (stow_id, link[1])
    return out


@dataclass(frozen=True)
class _ShardRef:
    file: str
    count: int
    start: int

def open_caches(paths: str | os.PathLike | Iterable[str | os.PathLike], *,
                flag: str = '--cache') -> list[SampleCache]:
    """The caches at paths (one path or several, e.g. one per world or camera set-up);
    InvalidInputError naming a path that is no directory."""
    paths = [paths] if isinstance(paths, (str, os.PathLike)) else list(paths)
    if not paths:
        raise InvalidInputError(f'{flag}: no cache given')
    for path in paths:
        if not Path(path).is_dir():
            raise InvalidInputError(f'{flag}: no such directory {str(path)!r}')
    return [SampleCache(path) for path in paths]


class SampleCache:
    """Read a cache written by ``forest build-dataset``; shards are loaded lazily.

    :param mode: keep only samples of this mode (0 direct insert, 1 sweep insert).
    """

    def __init__(self, path: str | os.PathLike, *, mode: int | None = None,
                 max_loaded_shards: int = 2):
        self.path = Path(path)
        index_path = self.path / INDEX_NAME
        if not index_path.is_file():
            raise BagFormatError(f'{self.path}: not a sample cache (no {INDEX_NAME})')
        self.index = json.loads(index_path.read_text())
        if self.index.get('version') != CACHE_VERSION:
            raise BagFormatError(f'{index_path}: cache version {self.index.get("version")} '
                                 f'!= {CACHE_VERSION}; rebuild it')
        self._shards: list[_ShardRef] = []
        modes: list[int] = []
        start = 0
        for entry in self.index['shards']:
            self._shards.append(_ShardRef(entry['file'], int(entry['count']), start))
            modes.extend(int(m) for m in entry['modes'])
            start += int(entry['count'])
        links = np.load(self.path / LINKS_NAME)
        self._chain_prev = links['chain_prev']
        self._chain_step = links['chain_step']
        self.all_modes = np.asarray(modes, dtype=np.int64)
        self.mode = mode
        keep = np.arange(start) if mode is None else np.flatnonzero(self.all_modes == int(mode))
        self._rows = keep
        self._starts = np.array([s.start for s in self._shards], dtype=np.int64)
        self._loaded: OrderedDict[int, tuple[dict, np.ndarray]] = OrderedDict()
        self._max_loaded = max(1, int(max_loaded_shards))

    @property
    def config(self) -> dict:
        """The Stage1Config (as a dict) the cache was built with."""
        return self.index['config']

    @property
    def resolution(self) -> int:
        return int(self.index['config']['resolution'])

    def filter(self, mode: int) -> SampleCache:
        """The same cache restricted to one mode."""
        return SampleCache(self.path, mode=mode, max_loaded_shards=self._max_loaded)

    def __len__(self) -> int:
        return int(self._rows.shape[0])

    def _shard(self, k: int) -> tuple[dict, np.ndarray]:
        if k in self._loaded:
            self._loaded.move_to_end(k)
            return self._loaded[k]
        with np.load(self.path / self._shards[k].file) as data:
            arrays = {name: data[name] for name in data.files}
        offsets = np.concatenate([[0], np.cumsum(arrays['slot_counts'])])
        self._loaded[k] = (arrays, offsets)
        while len(self._loaded) > self._max_loaded:
            self._loaded.popitem(last=False)
        return arrays, offsets

    def __getitem__(self, i: int) -> Sample:
        n = len(self)
        if not -n <= i < n:
            raise IndexError(f'sample index {i} out of range for {n} samples')
        row = int(self._rows[i % n])
        k = int(np.searchsorted(self._starts, row, side='right') - 1)
        arrays, offsets = self._shard(k)
        return unpack_sample(arrays, offsets, row - self._shards[k].start,
                             str(self._chain_prev[row]), int(self._chain_step[row]))

    def __iter__(self) -> Iterator[Sample]:
        for i in range(len(self)):
            yield self[i]
