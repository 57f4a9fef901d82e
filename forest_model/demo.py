# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""`forest demo`: the main job on the bundled defaults.

Starts foresight_node (shipped checkpoint), planner_node and bag_replay (the sample test bag)
as three processes on loopback DDS, waits until every replayed stow has been predicted,
scored and answered by the planner, stops the nodes cleanly and prints what was measured
online: FOREST versus copy-paste + gravity N-IoU, O-IoU, DLO error, latency percentiles and
the planner's choices. The foresight node's recording, the overlays and a summary land in
the output folder.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
import shutil
import subprocess
import time

import cv2
import numpy as np
from tqdm import tqdm

from forest_model.bag import bag_info, forest_typestore, iter_raw
from forest_model.checkpoints import default_world_model_path
from forest_model.errors import ForestError
from forest_model.evaluation.metrics import paired_bootstrap
from forest_model.launch import NodeProcess, local_ros_env
from forest_model.online.fallback import FALLBACK_MODEL
from forest_model.planning import PlannerConfig
from forest_model.settings import add_arguments as add_arguments_of
from forest_model.settings import values_from
from forest_model.sim.bullet.cell import INDUCT_PX_PER_M as BULLET_INDUCT_PX_PER_M
from forest_model.stage1.build import Stage1Config
from forest_model.world.sampling import SamplingConfig

__all__ = ['add_arguments', 'run', 'summarize']

_REPO = Path(__file__).resolve().parents[1]
DEFAULT_BAG = _REPO / 'bags' / 'sample_test'
#: the nodes' settings demo sets: class -> (settings, option names other than --name).
NODE_SETTINGS = {SamplingConfig: (('steps', 'samples'), {}),
                 PlannerConfig: (('steps',), {'steps': '--planner-steps'}),
                 Stage1Config: (('induct_px_per_m',), {})}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('--bag', default=str(DEFAULT_BAG),
                        help='ARMBench-as-bag to replay (default: %(default)s)')
    parser.add_argument('--checkpoint', default='',
                        help='world-model checkpoint (default: the shipped cpu FOREST-J)')
    parser.add_argument('--out', default='runs/demo',
                        help='output folder: recording, overlays, logs, summary '
                             '(default: %(default)s)')
    parser.add_argument('--events', type=int, default=40,
                        help='replay at most this many stows (0 = all; default: %(default)s)')
    parser.add_argument('--rate', type=float, default=1.0,
                        help='stows per second replayed (default: %(default)s)')
    notes = {SamplingConfig: "foresight_node's predictions:",
             PlannerConfig: "planner_node's PredictStow calls:",
             Stage1Config: f"the bag's (bags/sample_bullet*: {BULLET_INDUCT_PX_PER_M:g}):"}
    for cls, (names, flags) in NODE_SETTINGS.items():
        add_arguments_of(parser, cls, names, from_checkpoint=True, flags=flags,
                         note=notes[cls], left_to="the node's")
    parser.add_argument('--node-param', action='append', default=[], metavar='NAME:=VALUE',
                        help='one more foresight_node parameter, as `ros2 run ... -p` takes '
                             'it (repeatable; e.g. fallback:=auto; config/forest_ros.yaml '
                             'lists them)')
    parser.add_argument('--no-planner', action='store_true', help='do not start planner_node')
    parser.add_argument('--domain-id', type=int, default=None,
                        help='ROS_DOMAIN_ID (default: random)')
    parser.add_argument('--timeout', type=float, default=600.0,
                        help='give up after this many seconds (default: %(default)s)')


def _decode(path: Path, topic_types: dict[str, str]) -> dict[str, list]:
    store = forest_typestore()
    out: dict[str, list] = {t: [] for t in topic_types}
    for topic, msgtype, data, _ in iter_raw(path):
        if topic in out:
            out[topic].append(store.deserialize_cdr(data, msgtype))
    return out


def _pct(values, q) -> float:
    return float(np.percentile(values, q)) if len(values) else math.nan


def _mean(values) -> float:
    values = [v for v in values if np.isfinite(v)]
    return float(np.mean(values)) if values else math.nan


def summarize(recording: str | Path, choices_path: str | Path | None = None) -> dict:
    """Figures of one run from the foresight node's recording (and the planner's choices)."""
    msgs = _decode(Path(recording), {'/stow/context': '', '/forest/foresight': '',
                                     '/forest/score': ''})
    contexts, results, scores = (msgs['/stow/context'], msgs['/forest/foresight'],
                                 msgs['/forest/score'])
    scored = [s for s in scores if s.success]
    modes = {c.stow_id: int(c.intent.mode) for c in contexts}
    bins = {c.stow_id: c.bin_id for c in contexts}
    # what the node published for each stow: FOREST's masks, or copy-paste + gravity on the
    # node's item where `fallback: auto` had switched the stow's mode (scored as baseline)
    fell_back = {r.stow_id for r in results if r.model.startswith(FALLBACK_MODEL)}
    summary: dict = {
        'events': len({c.stow_id for c in contexts}),
        'predictions': len(results),
        'scored': len(scored),
        'not_scored': len(scores) - len(scored),
        'latency_ms': {'p50': _pct([r.latency_ms for r in results], 50),
                       'p95': _pct([r.latency_ms for r in results], 95)},
    }
    for name, mode in (('all', None), ('direct', 0), ('sweep', 1)):
        part = [s for s in scored if mode is None or modes.get(s.stow_id) == mode]
        published = [s.baseline_n_iou if s.stow_id in fell_back else s.n_iou for s in part]
        summary[name] = {'n': len(part),
                         'forest_n_iou': _mean([s.n_iou for s in part]),
                         'cpg_n_iou': _mean([s.baseline_n_iou for s in part]),
                         'published_n_iou': _mean(published),
                         # paired over the run's bins (stows of a bin are not independent)
                         'published_minus_cpg': paired_bootstrap(
                             published, [s.baseline_n_iou for s in part],
                             [bins.get(s.stow_id, s.stow_id) for s in part]) if part else None,
                         'fallback_stows': sum(s.stow_id in fell_back for s in part),
                         'forest_o_iou': _mean([s.o_iou for s in part]),
                         'dlo_mae_m': _mean([abs(s.dlo_error_m) for s in part])}
    if choices_path is not None and Path(choices_path).is_file():
        lines = [json.loads(x) for x in Path(choices_path).read_text().splitlines() if x]
        ok = [c for c in lines if c.get('success')]
        summary['planner'] = {
            'choices': len(ok), 'failures': len(lines) - len(ok),
            'sweeps_chosen': sum(c['modes'][c['chosen_index']] == 1 for c in ok),
            'candidates_mean': _mean([c['candidates'] for c in ok]),
            'round_trip_ms': {'p50': _pct([c['round_trip_ms'] for c in ok], 50),
                              'p95': _pct([c['round_trip_ms'] for c in ok], 95)}}
    return summary


def format_summary(s: dict) -> str:
    lines = [f"events {s['events']}, predictions {s['predictions']}, scored online "
             f"{s['scored']} (not scorable: {s['not_scored']})",
             '', '| mode | n | FOREST N-IoU | CP+G N-IoU | published N-IoU (fallback stows) '
             '| published - CP+G [95 %, over bins] | FOREST O-IoU | DLO MAE (m) |',
             '|---|---|---|---|---|---|---|---|']
    for name in ('direct', 'sweep', 'all'):
        m = s[name]
        d = m['published_minus_cpg']
        diff = '-' if d is None else f"{d['mean']:+.3f} [{d['lo']:+.3f}, {d['hi']:+.3f}]"
        lines.append(f"| {name} | {m['n']} | {m['forest_n_iou']:.3f} | {m['cpg_n_iou']:.3f} | "
                     f"{m['published_n_iou']:.3f} ({m['fallback_stows']}) | {diff} | "
                     f"{m['forest_o_iou']:.3f} | {m['dlo_mae_m']:.4f} |")
    lat = s['latency_ms']
    lines += ['', f"foresight latency (topic path): p50 {lat['p50']:.0f} ms, "
              f"p95 {lat['p95']:.0f} ms"]
    if 'planner' in s:
        p = s['planner']
        rt = p['round_trip_ms']
        lines.append(f"planner: {p['choices']} choices ({p['sweeps_chosen']} sweeps), "
                     f"{p['candidates_mean']:.1f} candidates per PredictStow call, round trip "
                     f"p50 {rt['p50']:.0f} ms, p95 {rt['p95']:.0f} ms; failures {p['failures']}")
    return '\n'.join(lines)


def run(args: argparse.Namespace) -> int:
    bag = Path(args.bag)
    if not bag.exists():
        raise ForestError(f'--bag: no bag at {bag}')
    checkpoint = args.checkpoint or str(default_world_model_path())
    if not Path(checkpoint).is_file():
        raise ForestError(f'--checkpoint: no file at {checkpoint}')
    out = Path(args.out)
    recording = out / 'recording'
    if recording.exists():
        shutil.rmtree(recording)
    out.mkdir(parents=True, exist_ok=True)
    choices = out / 'planner_choices.jsonl'
    choices.unlink(missing_ok=True)
    given = {cls: values_from(args, cls, names, flags=flags)
             for cls, (names, flags) in NODE_SETTINGS.items()}
    env = local_ros_env(domain_id=args.domain_id, log_dir=out / 'ros_log')
    total = bag_info(bag).events
    events = min(total, args.events) if args.events else total
    print(f'forest demo: {events} stows from {bag} -> foresight_node ({Path(checkpoint).name})'
          f'{"" if args.no_planner else " + planner_node"}; ROS_DOMAIN_ID={env["ROS_DOMAIN_ID"]}'
          ', loopback DDS')
    nodes: list[NodeProcess] = []
    try:
        foresight = NodeProcess('foresight_node', _given(
            model_path=checkpoint, record_path=str(recording),
            overlay_dir=str(out / 'overlays'), **given[SamplingConfig],
            **given[Stage1Config]) | _node_params(args.node_param),
            env=env, log_path=out / 'foresight_node.log')
        nodes.append(foresight)
        if not args.no_planner:
            nodes.append(NodeProcess('planner_node', _given(
                choices_path=str(choices), **given[PlannerConfig],
                **given[Stage1Config]), env=env,
                log_path=out / 'planner_node.log'))
        if not foresight.wait_for_log('ready', timeout=120):
            raise ForestError(f'foresight_node did not start; see {foresight.log_path}:\n'
                              + foresight.output()[-2000:])
        replay = NodeProcess('bag_replay', {
            'bag': str(bag), 'rate': args.rate, 'max_events': events,
            'wait_for_subscribers': 2 if not args.no_planner else 1}, env=env,
            log_path=out / 'bag_replay.log')
        nodes.append(replay)
        deadline = time.monotonic() + args.timeout
        _wait_done(replay, foresight, recording, events, deadline,
                   None if args.no_planner else choices)
    finally:
        for node in reversed(nodes):
            node.stop()
    summary = summarize(recording, choices if not args.no_planner else None)
    (out / 'summary.json').write_text(json.dumps(summary, indent=2))
    text = format_summary(summary)
    (out / 'summary.md').write_text(text + '\n')
    montage = write_montage(out / 'overlays', out / 'overlays.png')
    print(text)
    print(f'\nrecording: {recording}\noverlays: {out / "overlays"}'
          + (f' (first ones side by side: {montage})' if montage else '')
          + f'\nlogs: {out}/*.log')
    return 0 if summary['predictions'] > 0 else 1


def write_montage(folder: Path, path: Path, *, count: int = 12, cols: int = 4,
                  height: int = 256) -> Path | None:
    """The first overlays of a run side by side, scaled to a viewable height (PNG)."""
    files = sorted(folder.glob('*.png'))[:count]
    if not files:
        return None
    tiles = []
    for f in files:
        img = cv2.imread(str(f))
        scale = height / img.shape[0]
        img = cv2.resize(img, (max(1, round(img.shape[1] * scale)), height),
                         interpolation=cv2.INTER_NEAREST)
        cv2.putText(img, f.stem, (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 255), 1)
        tiles.append(img)
    width = max(t.shape[1] for t in tiles)
    tiles = [cv2.copyMakeBorder(t, 2, 2, 2, 2 + width - t.shape[1], cv2.BORDER_CONSTANT)
             for t in tiles]
    tiles += [np.zeros_like(tiles[0])] * (-len(tiles) % cols)
    rows = [np.hstack(tiles[i:i + cols]) for i in range(0, len(tiles), cols)]
    cv2.imwrite(str(path), np.vstack(rows))
    return path


def _wait_done(replay: NodeProcess, foresight: NodeProcess, recording: Path, events: int,
               deadline: float, choices: Path | None = None) -> None:
    """Wait for the replay to finish, every event to be scored and, with the planner
    (choices: its JSON-lines file), every event to have a planner answer (or the deadline;
    30 s without progress once the replay is over)."""
    idle_since, planned = None, 0
    with tqdm(total=events, desc='scored', unit='stow') as bar:
        while time.monotonic() < deadline:
            if not foresight.running():
                raise ForestError('foresight_node exited early; see '
                                  f'{foresight.log_path}:\n{foresight.output()[-2000:]}')
            done = _count(recording, '/forest/score')
            answered = _lines(choices) if choices is not None else events
            if done > bar.n:
                bar.update(done - bar.n)
                idle_since = None
            if answered > planned:
                planned, idle_since = answered, None
            if (done >= events and answered >= events) or (
                    not replay.running() and replay.proc.returncode != 0):
                break
            if not replay.running():   # replay over: allow 30 s without progress, then stop
                idle_since = idle_since or time.monotonic()
                if time.monotonic() - idle_since > 30.0:
                    break
            time.sleep(1.0)
    try:
        replay.wait(timeout=30)       # it ends by itself once the bag is replayed
    except subprocess.TimeoutExpired:
        replay.stop()
    if replay.proc.returncode not in (0, None):
        raise ForestError(f'bag_replay failed; see {replay.log_path}:\n{replay.output()[-2000:]}')


def _node_params(given: list[str]) -> dict[str, str]:
    """--node-param NAME:=VALUE options as {name: value text}; ForestError on a malformed one
    (the node itself checks names, types and ranges)."""
    out = {}
    for text in given:
        name, sep, value = text.partition(':=')
        if not sep or not name.strip() or not name.replace('_', '').isalnum():
            raise ForestError(f'--node-param: expected NAME:=VALUE, got {text!r}')
        out[name.strip()] = value
    return out


def _given(**params) -> dict:
    """Node parameters without the ones left at None (the node's defaults apply)."""
    return {k: v for k, v in params.items() if v is not None}


def _lines(path: Path) -> int:
    """Complete lines written so far (0 while the file does not exist)."""
    try:
        return path.read_bytes().count(b'\n')
    except FileNotFoundError:
        return 0


def _count(recording: Path, topic: str) -> int:
    if not recording.exists():
        return 0
    try:
        return sum(1 for t, *_ in iter_raw(recording) if t == topic)
    except ForestError:
        return 0
