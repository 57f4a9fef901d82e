# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Bags -> sample cache: streaming, one bag per worker task, reuse when inputs are unchanged."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
import json
import multiprocessing as mp
import os
from pathlib import Path
import queue
import time

import cv2
import numpy as np
from tqdm import tqdm

from forest_model.bag import bag_info, iter_events
from forest_model.errors import ForestError, InvalidInputError
from forest_model.parallel import OrderedPool
from forest_model.stage1.build import Stage1Config, build_sample
from forest_model.stage1.cache import (
    CACHE_VERSION,
    INDEX_NAME,
    LINKS_NAME,
    chain_links,
    write_shard,
)
from forest_model.stage1.filtering import Rejection, RejectionCounter

__all__ = ['BuildSummary', 'build_dataset', 'fingerprint']


@dataclass(frozen=True)
class BuildSummary:
    """What build_dataset did."""

    out: str
    events: int
    kept: int
    rejected: dict[str, int]
    reused: bool
    seconds: float
    skipped: int = 0   # undecodable or invalid bag messages left out (forest_model.bag.Skipped)


def fingerprint(paths: Sequence[str | os.PathLike]) -> list[dict]:
    """(path, size, mtime_ns) of every input file; a bag directory counts all its files."""
    out = []
    for p in paths:
        path = Path(p).resolve()
        if not path.exists():
            raise InvalidInputError(f'bags: {p} does not exist')
        files = sorted(f for f in path.rglob('*') if f.is_file()) if path.is_dir() else [path]
        for f in files:
            st = f.stat()
            out.append({'path': str(f), 'size': st.st_size, 'mtime_ns': st.st_mtime_ns})
    return out


_progress: mp.Queue | None = None


def _init_worker(progress) -> None:
    global _progress
    _progress = progress
    cv2.setNumThreads(1)  # one process per core: no nested thread pools


def _process_bag(task: tuple[int, str, str, dict, int]) -> dict:
    """Worker: stream one bag, write its shards, return the per-event metadata."""
    task_id, bag, out, config_dict, shard_size = task
    config = Stage1Config.from_dict(config_dict)
    shards: list[dict] = []
    events: list[tuple[str, str, int, bool]] = []
    rejections: list[tuple[str, str, str]] = []
    buffer = []

    def flush() -> None:
        name = f'shard-{task_id:05d}-{len(shards):04d}.npz'
        write_shard(Path(out) / name, buffer)
        shards.append({'file': name, 'count': len(buffer),
                       'modes': [s.mode for s in buffer]})
        buffer.clear()

    pending = 0
    skipped: list = []
    for event in iter_events(bag, skipped=skipped):
        try:
            result = build_sample(event, config)
        except (ForestError, ValueError) as exc:   # an event stage 1 cannot even read
            skipped.append(f'event {event.stow_id!r} at stamp {event.stamp_ns}: {exc}')
            continue
        kept = not isinstance(result, Rejection)
        counterfactual = event.branch is not None and not event.branch.executed
        events.append((event.stow_id, event.bin_id, int(event.stamp_ns), kept, counterfactual))
        if kept:
            buffer.append(result)
            if len(buffer) >= shard_size:
                flush()
        else:
            rejections.append((event.stow_id, result.reason.value, result.detail))
        pending += 1
        if _progress is not None and pending >= 8:
            _progress.put(pending)
            pending = 0
    if buffer:
        flush()
    if _progress is not None and pending:
        _progress.put(pending)
    return {'task': task_id, 'bag': bag, 'shards': shards, 'events': events,
            'rejections': rejections, 'skipped': [str(s) for s in skipped]}


def _expected_events(bags: Sequence[str]) -> int | None:
    try:
        return sum(bag_info(b).events for b in bags)
    except Exception:  # noqa: BLE001 - the progress total is only a hint
        return None


def _reusable(out: Path, manifest: dict) -> bool:
    index = out / INDEX_NAME
    if not index.is_file():
        return False
    try:
        old = json.loads(index.read_text())
    except ValueError:
        return False
    manifest = json.loads(json.dumps(manifest))  # tuples -> lists, as stored
    same = all(old.get(k) == manifest[k] for k in ('version', 'config', 'inputs'))
    return same and all((out / s['file']).is_file() for s in old.get('shards', []))


def _clear(out: Path) -> None:
    for f in [out / INDEX_NAME, out / LINKS_NAME, *out.glob('shard-*.npz')]:
        f.unlink(missing_ok=True)


def build_dataset(bags: Sequence[str | os.PathLike], out: str | os.PathLike,
                  config: Stage1Config | None = None, *, workers: int = 1,
                  shard_size: int = 256, force: bool = False,
                  progress: bool = True) -> BuildSummary:
    """Run stage 1 over bags into a sharded cache at ``out``; reuse it when inputs match."""
    t0 = time.perf_counter()
    config = config if config is not None else Stage1Config()
    bags = [str(Path(b).resolve()) for b in bags]
    if not bags:
        raise InvalidInputError('bags: at least one bag is required')
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    manifest = {'version': CACHE_VERSION, 'config': config.to_dict(),
                'inputs': fingerprint(bags)}
    if not force and _reusable(out, manifest):
        old = json.loads((out / INDEX_NAME).read_text())
        return BuildSummary(str(out), old['counts']['events'], old['counts']['kept'],
                            old['rejected'], True, time.perf_counter() - t0,
                            len(old.get('skipped', [])))
    _clear(out)
    tasks = [(k, b, str(out), config.to_dict(), int(shard_size)) for k, b in enumerate(bags)]
    workers = max(1, min(int(workers), len(tasks)))
    bar = tqdm(total=_expected_events(bags), unit='ev', desc='build-dataset',
               disable=not progress)
    results: list[dict] = []
    if workers == 1:
        threads = cv2.getNumThreads()
        _init_worker(None)
        try:
            for task in tasks:
                results.append(_process_bag(task))
                bar.update(len(results[-1]['events']))
        finally:
            cv2.setNumThreads(threads)
    else:
        progress_q = mp.get_context('spawn').Queue()
        with OrderedPool(workers, initializer=_init_worker, initargs=(progress_q,)) as pool:
            pending = pool.submit(_process_bag, tasks)
            while not all(f.done() for f in pending) or not progress_q.empty():
                try:
                    bar.update(progress_q.get(timeout=0.2))
                except queue.Empty:
                    pass
            results = [f.result() for f in pending]
    bar.close()
    results.sort(key=lambda r: r['task'])
    shards = [s for r in results for s in r['shards']]
    events = [e for r in results for e in r['events']]
    counter = RejectionCounter()
    rejections = [rej for r in results for rej in r['rejections']]
    for _, reason, _ in rejections:
        counter[reason] += 1
    links = chain_links(events)
    kept_ids = [e[0] for r in results for e in r['events'] if e[3]]
    np.savez(out / LINKS_NAME, stow_id=np.array(kept_ids, dtype=str),
             chain_prev=np.array([links[s][0] for s in kept_ids], dtype=str),
             chain_step=np.array([links[s][1] for s in kept_ids], dtype=np.int64))
    manifest.update({
        'counts': {'events': len(events), 'kept': len(kept_ids),
                   'rejected': len(rejections)},
        'rejected': counter.summary(),
        'shards': shards,
        'rejections': [list(r) for r in rejections],
        'skipped': [f'{r["bag"]}: {s}' for r in results for s in r['skipped']],
    })
    tmp = out / (INDEX_NAME + '.tmp')
    tmp.write_text(json.dumps(manifest, indent=1))
    os.replace(tmp, out / INDEX_NAME)
    return BuildSummary(str(out), len(events), len(kept_ids), counter.summary(), False,
                        time.perf_counter() - t0, len(manifest['skipped']))
