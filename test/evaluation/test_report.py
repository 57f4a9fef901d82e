# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Report and plots from in-code samples, and `forest eval` on the sample test bag."""

import json
from pathlib import Path

import cv2
import numpy as np
import torch

from forest_model.cli import main
from forest_model.dlo import PoolMaskEncoder
from forest_model.evaluation.multistow import build_chains, run_multistow
from forest_model.evaluation.predictors import baseline_predictors
from forest_model.evaluation.report import write_plots, write_report
from forest_model.evaluation.runner import dlo_table, per_event_records, score_events
from forest_model.train.dlo_train import train_dlo

from .scenes import make_chain

REPO = Path(__file__).resolve().parents[2]
SAMPLE_TEST = REPO / 'bags' / 'sample_test'


def _png_ok(path) -> bool:
    img = cv2.imread(str(path))
    return img is not None and img.shape[0] > 100 and img.std() > 1


def test_report_and_plots_from_samples(tmp_path):
    rng = np.random.default_rng(7)
    samples = []
    for b in range(10):
        samples += make_chain(rng, r=32, length=3, n0=1, bin_id=f'b{b}', mode=b % 2)
    preds = baseline_predictors()
    scored = score_events(samples, preds, progress=False)
    dlo = train_dlo(samples, PoolMaskEncoder(32, grid=8), {'grid': 8}, iters=20,
                    batch_size=16, progress=False).predictor
    metrics = {
        'inputs': {'bags': ['in-code'], 'events': len(samples), 'direct_insert': 15,
                   'sweep_insert': 15, 'checkpoint': None, 'dlo': 'tiny', 'seconds': 1.0},
        'methods': list(preds),
        'post_iou': scored.table(),
        'dlo': dlo_table(dlo, scored, ['cp_gravity'], progress=False),
        'multistow': run_multistow(build_chains(samples, 2), {'cp_gravity': preds['cp_gravity']},
                                   modes=('teacher', 'rollout'), progress=False),
        'per_event': per_event_records(scored),
    }
    plots = write_plots(tmp_path, metrics, scored.samples, scored.preds, qualitative_rows=3)
    names = sorted(Path(p).name for p in plots)
    assert names == ['dlo_regression.png', 'multistow.png', 'niou_by_bucket.png',
                     'qualitative_direct_insert.png', 'qualitative_sweep_insert.png']
    assert all(_png_ok(p) for p in plots)
    report = write_report(tmp_path, metrics, plots).read_text()
    di = metrics['post_iou']['direct_insert']['methods']['cp_gravity']['n_iou']
    assert f'{di:.4f} / 0.3632' in report  # ours next to the paper's CP+G direct insert
    assert '| DLO MAE |' in report and '| 3 | 10 (189) |' in report
    fit = metrics['dlo']['direct_insert']['fit']['cp_gravity']
    assert set(fit) == {'slope', 'intercept', 'r2', 'n'} and fit['n'] == 15


def test_forest_eval_on_the_sample_test_bag(tmp_path, capsys):
    assert SAMPLE_TEST.is_dir(), f'{SAMPLE_TEST} missing: the sample bags are part of the repo'
    out = tmp_path / 'eval'
    rc = main(['eval', '--bags', str(SAMPLE_TEST), '--out', str(out), '--max-events', '40',
               '--no-dlo', '--json'])
    assert rc == 0
    printed = json.loads(capsys.readouterr().out)
    on_disk = json.loads((out / 'metrics.json').read_text())
    assert printed == on_disk
    assert on_disk['methods'] == ['copy_paste', 'cp_gravity', 'cp_gravity_node']
    assert on_disk['dlo'] is None and on_disk['headline'] == {}
    assert on_disk['inputs']['events'] == 40 == len(on_disk['per_event'])
    for mode, entry in on_disk['post_iou'].items():
        assert 0 <= entry['methods']['cp_gravity']['n_iou'] <= 1, mode
        assert sum(entry['bucket_counts']['size'].values()) == entry['count']
    report = (out / 'report.md').read_text()
    assert 'Post-stow IoU (paper Table 1)' in report and 'rows omitted' in report
    assert all(_png_ok(p) for p in on_disk['plots']) and len(on_disk['plots']) >= 3


def test_forest_eval_reports_a_bad_bag(tmp_path, capsys):
    rc = main(['eval', '--bags', str(tmp_path / 'nope'), '--out', str(tmp_path / 'o')])
    assert rc == 1
    assert 'forest eval: error' in capsys.readouterr().err


def test_forest_eval_device_cuda_needs_a_cuda_device(tmp_path, capsys, monkeypatch):
    # the guard is checked on every machine, a CUDA one included, as on one without CUDA
    monkeypatch.setattr(torch.cuda, 'is_available', lambda: False)
    rc = main(['eval', '--bags', str(SAMPLE_TEST), '--out', str(tmp_path / 'o'),
               '--device', 'cuda'])
    assert rc == 1 and '--device: cuda requested' in capsys.readouterr().err


def test_forest_eval_scores_both_protocols_side_by_side(tmp_path, capsys, world_checkpoint):
    """With a checkpoint: FOREST at the product's protocol (the checkpoint's sampling config,
    here with 2 samples to stay quick) and at the paper's (1 x 50 from pure noise, plain
    decoding), each naming its settings in metrics.json and report.md."""
    out = tmp_path / 'eval'
    rc = main(['eval', '--bags', str(SAMPLE_TEST), '--out', str(out), '--max-events', '6',
               '--no-dlo', '--qualitative', '0', '--checkpoint', str(world_checkpoint),
               '--samples', '2'])
    assert rc == 0
    metrics = json.loads((out / 'metrics.json').read_text())
    # the shipped model's learned placement prior is scored on its own too
    assert metrics['methods'] == ['copy_paste', 'cp_gravity', 'cp_gravity_node', 'placement',
                                  'forest_paper', 'forest']
    protocols = metrics['inputs']['protocols']
    # each protocol names its item and is paired with CP+G on that same item
    assert (protocols['forest']['item'], protocols['forest']['baseline']) == (
        'induct', 'cp_gravity_node')
    assert (protocols['forest_paper']['item'], protocols['forest_paper']['baseline']) == (
        'post', 'cp_gravity')
    head = metrics['headline']
    assert set(head) == {'product', 'paper'}
    for entry in head.values():
        for mode in ('direct_insert', 'sweep_insert'):
            if mode in entry:
                e = entry[mode]
                got = metrics['post_iou'][mode]['methods']
                assert abs(e['n_iou'] - got[entry['method']]['n_iou']) < 1e-9
                assert abs(e['baseline_n_iou'] - got[entry['baseline']]['n_iou']) < 1e-9
                d = e['difference']
                assert d['lo'] <= d['mean'] + 1e-9 and d['mean'] <= d['hi'] + 1e-9
    # confidence reliability per mode, and each event's confidence
    assert set(metrics['reliability']) == {'forest', 'forest_paper'}
    for per_mode in metrics['reliability'].values():
        for entry in per_mode.values():
            assert sum(g['count'] for g in entry['groups']) == entry['count']
    assert all(0.0 <= r['confidence']['forest'] <= 1.0 for r in metrics['per_event'])
    paper, product = protocols['forest_paper']['sampling'], protocols['forest']['sampling']
    assert (paper['steps'], paper['samples'], paper['direct_strength'], paper['prior_decode'],
            paper['snap_iou']) == (50, 1, 1.0, False, 0.0)
    assert (product['steps'], product['samples'], product['direct_strength'],
            product['sweep_strength'], product['prior_decode'], product['snap_iou'],
            product['new_snap_iou']) == (10, 2, 0.4, 0.8, True, 0.6, 0.3)
    report = (out / 'report.md').read_text()
    assert '## Headline: FOREST against copy-paste + gravity' in report
    assert '## Confidence reliability' in report
    assert protocols['forest']['describe'] in report
    assert protocols['forest_paper']['describe'] in report
    for entry in metrics['post_iou'].values():
        assert 0 <= entry['methods']['forest_paper']['n_iou'] <= 1
    capsys.readouterr()
    only = tmp_path / 'paper'
    assert main(['eval', '--bags', str(SAMPLE_TEST), '--out', str(only), '--max-events', '3',
                 '--no-dlo', '--qualitative', '0', '--checkpoint', str(world_checkpoint),
                 '--protocol', 'paper']) == 0
    assert json.loads((only / 'metrics.json').read_text())['methods'][-1] == 'forest_paper'


def test_forest_eval_reports_an_unseen_world_beside_the_test_set(tmp_path, capsys):
    """--unseen-bags: a bag of the held-out world family (its induct camera at 320 px/m,
    described on the command line) is scored into DIR/unseen and tabled beside --bags."""
    unseen = tmp_path / 'unseen_bag'
    assert main(['sim', '--events', '16', '--seed', '9100', '--height', '64', '--world',
                 'unseen', '--out', str(unseen), '--no-progress']) == 0
    out = tmp_path / 'eval'
    rc = main(['eval', '--bags', str(SAMPLE_TEST), '--out', str(out), '--max-events', '12',
               '--no-dlo', '--no-multistow', '--qualitative', '0', '--unseen-bags',
               str(unseen), '--unseen-induct-px-per-m', '320'])
    assert rc == 0
    printed = capsys.readouterr().out
    assert 'unseen world: direct_insert' in printed or 'unseen world: sweep_insert' in printed
    metrics = json.loads((out / 'metrics.json').read_text())
    got = metrics['unseen']
    assert got['induct_px_per_m'] == 320.0 and got['report'] == 'unseen/report.md'
    assert 0 < got['events'] <= 16 and (out / 'unseen' / 'report.md').is_file()
    assert metrics['multistow'] is None
    inner = json.loads((out / 'unseen' / 'metrics.json').read_text())
    assert inner['post_iou'] == got['post_iou']
    report = (out / 'report.md').read_text()
    assert '## In-distribution and unseen world' in report and '| unseen world |' in report
    # The same bag read at the simulator's induct scale gives other item sizes: the scale
    # is a property of the cell, not of the model.
    wrong = tmp_path / 'wrong'
    assert main(['eval', '--bags', str(unseen), '--out', str(wrong), '--no-dlo',
                 '--no-multistow', '--qualitative', '0']) == 0
    assert json.loads((wrong / 'metrics.json').read_text())['post_iou'] != got['post_iou']


def test_per_event_confidence_is_the_single_stow_predictions(tmp_path, world_checkpoint):
    """The multi-stow rollouts predict the chains' stows again from predicted pre states;
    each per-event row keeps the confidence of its own single-stow prediction, the one its
    N-IoU scores: the same as a run without the rollouts."""
    chains = REPO / 'bags' / 'sample_chains'
    common = ['--bags', str(chains), '--max-events', '8', '--no-dlo', '--qualitative', '0',
              '--checkpoint', str(world_checkpoint), '--protocol', 'product',
              '--samples', '1', '--steps', '2', '--cache', str(tmp_path / 'cache')]
    assert main(['eval', *common, '--out', str(tmp_path / 'with')]) == 0
    assert main(['eval', *common, '--out', str(tmp_path / 'without'), '--no-multistow']) == 0
    with_rollouts = json.loads((tmp_path / 'with' / 'metrics.json').read_text())
    alone = json.loads((tmp_path / 'without' / 'metrics.json').read_text())
    steps = with_rollouts['multistow']['steps']
    assert len(steps) >= 2 and steps[1]['count'] >= 1, 'the bag slice holds no chain to roll out'
    got = {r['stow_id']: r['confidence']['forest'] for r in with_rollouts['per_event']}
    want = {r['stow_id']: r['confidence']['forest'] for r in alone['per_event']}
    assert got.keys() == want.keys()
    # the same single-stow computation in both runs; a tolerance only for float printing
    wrong = {k: (got[k], want[k]) for k in want if abs(got[k] - want[k]) > 1e-9}
    assert not wrong, f'per-event confidences overwritten by the rollouts: {wrong}'
