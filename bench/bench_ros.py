# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""PredictStow round-trip latency over DDS (K candidates x samples at a number of steps) and a
soak with RSS.

foresight_node runs in its own process (loopback DDS, random domain); this process is the
planner. Latency: median and p95 of --calls round trips per setting, measured side by side in
one run. Soak: stows published onto the /stow topics at --soak-rate per second for
--soak-minutes (predict + self-score each), the node's RSS sampled every 10 s.

Backlog (--backlog N): N stows are published onto the topics at once (the node predicts them at
its topic settings, steps and samples as for the soak), then --calls PredictStow calls of the
planner's default size (K = positions + sweeps candidates, its samples and steps) are timed
while that backlog is being worked off; prints their median, the node's backlog seen in
/diagnostics, and the machine's load (os.getloadavg).

Usage: python bench/bench_ros.py [--calls 20] [--settings K:SAMPLES:STEPS ...]
                                 [--soak-minutes 10] [--soak-rate 2]
       python bench/bench_ros.py --backlog 100 [--calls 10]
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
import re
import sys
import tempfile
import time

from diagnostic_msgs.msg import DiagnosticArray
from forest_interfaces.msg import ForesightScore, StowContext
from forest_interfaces.srv import PredictStow
import numpy as np
import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Image
from std_msgs.msg import Header
from torch.profiler import ProfilerActivity, profile

from forest_model.bag import iter_events
from forest_model.checkpoints import default_dlo_path, default_world_model_path
from forest_model.launch import NodeProcess, local_ros_env
from forest_model.online.engine import ForesightEngine, StowQuery
from forest_model.world.precision import PRECISIONS
from forest_ros import convert, service_call
from forest_ros.params import PARAMETERS

REPO = Path(__file__).resolve().parents[1]


def rss_mb(pid: int) -> float:
    for line in Path(f'/proc/{pid}/status').read_text().splitlines():
        if line.startswith('VmRSS:'):
            return int(line.split()[1]) / 1024.0
    return float('nan')


def _setting(text: str) -> tuple[int, int, int]:
    try:
        k, n, steps = (int(v) for v in text.split(':'))
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected K:SAMPLES:STEPS, got {text!r}') from None
    if min(k, n, steps) < 1:
        raise argparse.ArgumentTypeError(f'K, SAMPLES and STEPS must be >= 1, got {text!r}')
    return k, n, steps


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--checkpoint', default=str(default_world_model_path()))
    p.add_argument('--bag', default=str(REPO / 'bags' / 'sample_test'))
    p.add_argument('--calls', type=int, default=20, help='round trips per setting')
    p.add_argument('--soak-minutes', type=float, default=0.0, help='0 = no soak')
    p.add_argument('--soak-rate', type=float, default=2.0, help='stows per second')
    p.add_argument('--torch-threads', type=int, default=0,
                   help="the node's torch_threads parameter (0 = auto, the default)")
    p.add_argument('--settings', nargs='+', type=_setting, metavar='K:SAMPLES:STEPS',
                   default=[(1, 1, 50), (8, 1, 50), (1, 1, 10), (8, 1, 10), (1, 8, 10),
                            (1, 16, 10), (8, 4, 10)],
                   help='candidates:samples:steps of each latency row (default 1:1:50 8:1:50 '
                        '1:1:10 8:1:10 1:8:10 1:16:10 8:4:10)')
    p.add_argument('--soak-steps', type=int, default=10,
                   help='steps of the soak (and backlog) topic predictions')
    p.add_argument('--precision', nargs='+', default=['auto'],
                   choices=PRECISIONS, help='one node per precision, called in turn '
                   '(default auto; e.g. --precision fp32 auto for the fp32 path beside)')
    p.add_argument('--breakdown', action='store_true',
                   help='also time the stages of each K = 1 and K = 8 setting in process')
    p.add_argument('--backlog', type=int, default=0, metavar='N',
                   help='time planner-size calls behind N queued topic stows (0 = latency table '
                        'and soak instead)')
    args = p.parse_args(argv)

    env = local_ros_env(log_dir=tempfile.mkdtemp(prefix='forest-bench-ros-'))
    os.environ.update({k: env[k] for k in ('ROS_AUTOMATIC_DISCOVERY_RANGE', 'ROS_DOMAIN_ID',
                                           'ROS_LOG_DIR', 'FASTRTPS_DEFAULT_PROFILES_FILE')
                       if k in env})


    events = [e for _, e in zip(range(40), iter_events(args.bag))]
    nodes = {}
    for prec in args.precision:         # one node per precision, called in turn
        log = Path(env['ROS_LOG_DIR']) / f'foresight_node_{prec}.log'
        nodes[prec] = NodeProcess('foresight_node', {
            'model_path': args.checkpoint, 'steps': args.soak_steps, 'max_pending': 64,
            'max_backlog': max(64, args.backlog), 'status_period_s': 0.5,
            'torch_threads': args.torch_threads, 'precision': prec,
            'service_name': f'forest/predict_stow_{prec}'}, env=env, log_path=log)
    node = nodes[args.precision[0]]
    rclpy.init()
    client_node = rclpy.create_node('bench_ros_client')
    try:
        for one in nodes.values():
            if not one.wait_for_log('ready', timeout=180):
                print(one.output(), file=sys.stderr)
                return 1
        clients = {prec: client_node.create_client(PredictStow, f'forest/predict_stow_{prec}')
                   for prec in nodes}
        for c in clients.values():
            assert c.wait_for_service(timeout_sec=60)
        used = {prec: _precision_of(one.output()) for prec, one in nodes.items()}

        def request(event, k, samples, steps):
            return convert.predict_request(event, [event.intent] * k, steps=steps,
                                           samples=samples, seed=0)

        def call(req, prec=args.precision[0]):
            t0 = time.perf_counter()
            future = clients[prec].call_async(req)
            rclpy.spin_until_future_complete(client_node, future, timeout_sec=120)
            resp = future.result()
            assert resp is not None and resp.success, resp and resp.message
            return (time.perf_counter() - t0) * 1e3, resp.latency_ms

        # Warm-up, resent if its answer is lost: a server that has not yet matched the
        # client's response reader drops the answer (forest_ros.service_call).
        executor = rclpy.get_global_executor()
        executor.add_node(client_node)
        for prec in nodes:
            warm = service_call.call(executor, clients[prec], request(events[0], 1, 1, 10))
            assert warm is not None and warm.success, warm and warm.message
        executor.remove_node(client_node)
        if args.backlog:
            return _backlog_bench(args, client_node, node, events, request, call)
        rows = {(prec, *s): [] for s in args.settings for prec in nodes}
        for i in range(args.calls):       # interleaved: settings share the machine's noise
            for prec, k, n, steps in rows:
                rows[(prec, k, n, steps)].append(
                    call(request(events[i % len(events)], k, n, steps), prec))
        h, w = events[0].pre_rgb.shape[:2]
        print(f'PredictStow over DDS, {args.calls} calls per setting, image {w}x{h}, '
              f'checkpoint {Path(args.checkpoint).name}, torch_threads {args.torch_threads}, '
              f'{os.cpu_count()} CPUs')
        print('| precision | K | samples | steps | round trip median (ms) | p95 (ms) | '
              'in-node median (ms) |')
        print('|---|---|---|---|---|---|---|')
        for (prec, k, n, steps), values in rows.items():
            rt = np.array([v[0] for v in values])
            inside = np.array([v[1] for v in values])
            print(f'| {used[prec]} ({prec}) | {k} | {n} | {steps} | {np.median(rt):.0f} | '
                  f'{np.percentile(rt, 95):.0f} | {np.median(inside):.0f} |')
        if args.breakdown:
            _breakdown(args, events, rows)

        if args.soak_minutes > 0:
            qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
            pubs = {t: client_node.create_publisher(c, t, qos) for t, c in (
                ('stow/context', StowContext), ('stow/pre/image', Image),
                ('stow/pre/masks', Image), ('stow/induct/image', Image),
                ('stow/post/image', Image), ('stow/post/masks', Image))}
            scores = []
            client_node.create_subscription(ForesightScore, 'forest/score', scores.append, qos)
            time.sleep(2.0)
            start, sent, samples = time.monotonic(), 0, [(0.0, rss_mb(node.proc.pid))]
            end = start + args.soak_minutes * 60
            next_rss = start + 10
            while time.monotonic() < end:
                e = events[sent % len(events)]
                header = convert.ns_to_stamp(time.time_ns())
                hdr = Header(stamp=header, frame_id='bin_camera')
                ctx = StowContext(header=hdr, stow_id=f'soak-{sent}', bin_id=e.bin_id,
                                  intent=convert.intent_to_msg(e.intent),
                                  item=convert.props_to_msg(e.props),
                                  bin_width_m=e.bin_width_m, bin_height_m=e.bin_height_m)
                pubs['stow/context'].publish(ctx)
                pubs['stow/pre/image'].publish(convert.array_to_image(e.pre_rgb, 'rgb8', hdr))
                pubs['stow/pre/masks'].publish(convert.array_to_image(e.pre_labels, 'mono16',
                                                                      hdr))
                pubs['stow/induct/image'].publish(convert.array_to_image(e.induct_rgb, 'rgb8',
                                                                         hdr))
                pubs['stow/post/image'].publish(convert.array_to_image(e.post_rgb, 'rgb8', hdr))
                pubs['stow/post/masks'].publish(convert.array_to_image(e.post_labels, 'mono16',
                                                                       hdr))
                sent += 1
                due = start + sent / args.soak_rate
                while time.monotonic() < due:
                    rclpy.spin_once(client_node, timeout_sec=max(0.0, due - time.monotonic()))
                if time.monotonic() >= next_rss:
                    samples.append((time.monotonic() - start, rss_mb(node.proc.pid)))
                    next_rss += 10
            deadline = time.monotonic() + 30
            while len(scores) < sent and time.monotonic() < deadline:
                rclpy.spin_once(client_node, timeout_sec=0.2)
            rss = np.array([s[1] for s in samples])
            first_minute = rss[[i for i, s in enumerate(samples) if s[0] <= 60]].max()
            print(f'\nsoak: {sent} stows in {args.soak_minutes:g} min at {args.soak_rate:g}/s, '
                  f'{len(scores)} scored, node RSS {rss[0]:.0f} MB at start, '
                  f'{first_minute:.0f} MB max in minute 1, {rss[-1]:.0f} MB at the end, '
                  f'max {rss.max():.0f} MB; growth after minute 1: '
                  f'{rss[-1] - first_minute:+.1f} MB')
            trend = ', '.join(f'{t / 60:.0f} min {r:.0f} MB' for t, r in samples
                              if abs(t / 60 - round(t / 60)) < 0.09 and round(t / 60) in
                              (0, 1, 2, 3, 5, 7, 10))
            print(f'node RSS over time: {trend}')
            print('node alive after soak:', node.running())
    finally:
        client_node.destroy_node()
        rclpy.try_shutdown()
        for one in nodes.values():
            one.stop()
    return 0


def _precision_of(log: str) -> str:
    """The precision a node reported at start-up ('loaded ... , bf16 (auto: ...)')."""
    found = re.search(r'loaded .* on \S+, (bf16|fp32) \(', log)
    return found.group(1) if found else '?'


#: the stages ForesightEngine.predict marks (torch.profiler.record_function), in order.
STAGES = (('forest.prepare', 'stage-1 inputs (pre masks, induct item)'),
          ('forest.encode', 'VAE encode + placement U-Net'),
          ('forest.sample', 'DiT sampling'),
          ('forest.decode', 'VAE decode (+ priors)'),
          ('forest.select', 'keep-in-place, labels, medoid'),
          ('forest.dlo', 'DLO (geometric + learned)'),
          ('forest.to_image', 'masks back to image size'))


def _breakdown(args, events, rows) -> None:
    """Per-stage medians of each K = 1 and K = 8 setting in this process (the nodes idle),
    beside the same setting's DDS round trip: the rest is messages, conversion and DDS."""
    print('\nin-process breakdown (ForesightEngine.predict, torch profiler on; median ms per '
          'call over the same events):')
    header = ' | '.join(f'{label}' for _, label in STAGES)
    print(f'| precision | K x samples x steps | {header} | in-process total | DDS round trip |')
    print('|' + '---|' * (len(STAGES) + 4))
    for prec in args.precision:
        engine = ForesightEngine.load(args.checkpoint,
                                      dlo_path=str(default_dlo_path()), precision=prec,
                                      threads=args.torch_threads)
        for k, n, steps in args.settings:
            if k not in (1, 8):
                continue
            per_call = {name: [] for name, _ in STAGES}
            totals = []
            for i in range(min(args.calls, 10)):
                e = events[i % len(events)]
                query = StowQuery('bench', e.pre_rgb, e.pre_labels, e.induct_rgb, e.props,
                                  e.bin_width_m, e.bin_height_m)
                with profile(activities=[ProfilerActivity.CPU]) as prof:
                    t0 = time.perf_counter()
                    engine.predict(query, [e.intent] * k, steps=steps, samples=n, seed=0)
                    totals.append((time.perf_counter() - t0) * 1e3)
                times = {a.key: a.cpu_time_total / 1e3 for a in prof.key_averages()
                         if a.key.startswith('forest.')}
                for name in per_call:
                    per_call[name].append(times.get(name, 0.0))
            rt = np.median([v[0] for v in rows[(prec, k, n, steps)]])
            cells = ' | '.join(f'{np.median(v):.1f}' for v in per_call.values())
            print(f'| {engine.model.precision.name} ({prec}) | {k} x {n} x {steps} | {cells} | '
                  f'{np.median(totals):.0f} | {rt:.0f} |')


def _backlog_bench(args, client_node, node, events, request, call) -> int:
    """Planner-size PredictStow calls while the topics carry args.backlog stows."""


    planner = PARAMETERS['planner']
    k = planner['positions'].default + planner['sweeps'].default
    samples, steps = planner['samples'].default, planner['steps'].default
    qos = QoSProfile(depth=max(100, args.backlog), reliability=ReliabilityPolicy.RELIABLE)
    pubs = {t: client_node.create_publisher(c, t, qos) for t, c in (
        ('stow/context', StowContext), ('stow/pre/image', Image), ('stow/pre/masks', Image),
        ('stow/induct/image', Image))}
    backlog = []

    def status(array):
        for st in array.status:
            for kv in st.values:
                if kv.key == 'backlog':
                    backlog.append(int(kv.value))
    client_node.create_subscription(DiagnosticArray, '/diagnostics', status, 10)
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and not all(p.get_subscription_count()
                                                  for p in pubs.values()):
        rclpy.spin_once(client_node, timeout_sec=0.1)
    base = time.time_ns()
    for i in range(args.backlog):
        e = events[i % len(events)]
        hdr = Header(stamp=convert.ns_to_stamp(base + i), frame_id='bin_camera')
        pubs['stow/context'].publish(StowContext(
            header=hdr, stow_id=f'backlog-{i}', bin_id=e.bin_id,
            intent=convert.intent_to_msg(e.intent), item=convert.props_to_msg(e.props),
            bin_width_m=e.bin_width_m, bin_height_m=e.bin_height_m))
        pubs['stow/pre/image'].publish(convert.array_to_image(e.pre_rgb, 'rgb8', hdr))
        pubs['stow/pre/masks'].publish(convert.array_to_image(e.pre_labels, 'mono16', hdr))
        pubs['stow/induct/image'].publish(convert.array_to_image(e.induct_rgb, 'rgb8', hdr))
    deadline = time.monotonic() + 30   # wait until the node reports the queue
    while time.monotonic() < deadline and not (backlog and backlog[-1] >= args.backlog // 2):
        rclpy.spin_once(client_node, timeout_sec=0.1)
    seen_before = backlog[-1] if backlog else -1
    times = [call(request(events[i % len(events)], k, samples, steps))[0]
             for i in range(args.calls)]
    rclpy.spin_once(client_node, timeout_sec=0.6)
    print(f'PredictStow K={k} samples={samples} steps={steps} (the planner default) behind a '
          f'topic backlog of {args.backlog} stows (topic predictions at steps '
          f'{args.soak_steps}, samples 16): median {np.median(times):.0f} ms, max '
          f'{np.max(times):.0f} ms over {args.calls} calls; node backlog {seen_before} before '
          f'the calls, {backlog[-1] if backlog else -1} after; load average (1, 5, 15 min) '
          f'{", ".join(f"{v:.2f}" for v in os.getloadavg())} on {os.cpu_count()} CPUs')
    return 0


if __name__ == '__main__':
    sys.exit(main())
