# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""`forest train` end to end on a real (tiny) sim -> stage-1 cache; argument errors."""

import re

import numpy as np
import torch

from forest_model.cli import main
from forest_model.stage1.cache import SampleCache
from forest_model.train.recipes import recipe
from forest_model.types import StowIntent
from forest_model.world.model import WorldModel


def test_forest_train_vae_world_export(tmp_path):
    bag, cache = tmp_path / 'bag', tmp_path / 'cache'
    assert main(['sim', '--events', '30', '--seed', '5', '--height', '64', '--out', str(bag),
                 '--no-progress']) == 0
    assert main(['build-dataset', str(bag), '--out', str(cache)]) == 0
    vae, world, ship = tmp_path / 'vae.pt', tmp_path / 'world.pt', tmp_path / 'ship.pt'
    common = ['--cache', str(cache), '--no-progress', '--threads', '1']
    assert main(['train', '--stage', 'vae', '--out', str(vae), '--iters', '2',
                 '--batch-size', '8', *common]) == 0
    # stored in the recipe, so resume needs them (the learned placement prior is
    # test_placement.py's)
    arch = ['--depth', '2', '--patch', '2', '--snap-iou', '0.5', '--no-learned-prior']
    assert main(['train', '--stage', 'world', '--vae', str(vae), '--out', str(world),
                 '--iters', '2', '--batch-size', '4', '--eval-every', '0', '--holdout', '2',
                 '--export', str(ship), *arch, *common]) == 0
    assert (tmp_path / 'vae.png').is_file() and (tmp_path / 'world.png').is_file()
    full = torch.load(world, weights_only=True)
    assert full['step'] == 2
    assert {'model', 'ema', 'optimizer', 'vae', 'config', 'recipe', 'sampling'} <= set(full)
    assert full['recipe']['name'] == 'cpu' and full['recipe']['world']['batch_size'] == 4
    assert full['recipe']['world']['lr'] == recipe('cpu').world.lr          # not overridden
    # another recipe than the checkpoint's cannot be resumed
    assert main(['train', '--stage', 'world', '--vae', str(vae), '--out', str(world),
                 '--iters', '3', '--batch-size', '4', '--eval-every', '0', '--holdout', '2',
                 '--resume', '--lr', '1e-3', *arch, *common]) == 1
    # resume continues to a larger --iters from the saved step
    assert main(['train', '--stage', 'world', '--vae', str(vae), '--out', str(world),
                 '--iters', '3', '--batch-size', '4', '--eval-every', '0', '--holdout', '2',
                 '--resume', *arch, *common]) == 0
    assert torch.load(world, weights_only=True)['step'] == 3
    slim = torch.load(ship, weights_only=True)
    assert slim['config']['depth'] == 2 and slim['config']['patch'] == 2
    assert slim['sampling'] == recipe('cpu').sampling.with_(snap_iou=0.5).to_dict()
    assert 'model' not in slim and next(iter(slim['ema'].values())).dtype == torch.float16
    model = WorldModel.load(ship)
    assert model.name == 'FOREST-J (cpu)' and model.resolution == 64
    assert model.sampling.snap_iou == 0.5 and model.sampling.strengths == (0.4, 0.8)
    pre = np.zeros((2, 64, 64), bool)
    pre[1, 30:, 5:20] = True
    item = np.zeros((64, 64), bool)
    item[20:40, 28:36] = True
    pred = model.predict(pre, np.zeros((64, 64, 3), np.uint8), item, np.zeros(6),
                         [StowIntent(0, (0.4, 0.3, 0.6, 1.0))], steps=2)[0]
    assert pred.slots.shape == (2, 64, 64)


def test_forest_train_learns_from_several_caches_at_once(tmp_path, capsys):
    """One cache per world, each with its own induct camera: a stage trains on them all."""
    caches = []
    for engine, seed, induct in (('pymunk', 5, []), ('bullet', 7601, ['--induct-px-per-m',
                                                                       '300'])):
        bag, cache = tmp_path / f'bag_{engine}', tmp_path / f'cache_{engine}'
        assert main(['sim', '--events', '8', '--seed', str(seed), '--height', '64',
                     '--engine', engine, '--world', 'randomized', '--out', str(bag),
                     '--no-progress']) == 0
        assert main(['build-dataset', str(bag), '--out', str(cache), *induct]) == 0
        caches.append(cache)
    capsys.readouterr()
    out = tmp_path / 'dlo.pt'
    assert main(['train', '--stage', 'dlo', '--cache', *map(str, caches), '--out', str(out),
                 '--iters', '2', '--no-progress']) == 0
    printed = capsys.readouterr().out
    n_train, n_val = (int(x) for x in re.search(r'(\d+) train / (\d+) held-out', printed)
                      .groups())
    # more stows than the first cache holds: the second's were learned from too
    assert len(SampleCache(caches[0])) < n_train + n_val <= sum(len(SampleCache(c))
                                                                for c in caches), printed
    assert main(['train', '--stage', 'dlo', '--cache', str(caches[0]),
                 str(tmp_path / 'none'), '--out', str(out)]) == 1
    assert 'none' in capsys.readouterr().err


def test_forest_train_errors(tmp_path, capsys):
    assert main(['train', '--stage', 'world', '--cache', str(tmp_path / 'none'),
                 '--out', str(tmp_path / 'w.pt'), '--vae', str(tmp_path / 'v.pt')]) == 1
    assert 'error' in capsys.readouterr().err
    assert main(['train', '--stage', 'vae', '--cache', str(tmp_path), '--out',
                 str(tmp_path / 'v.pt'), '--iters', '0']) == 1
