# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""`forest train --init`: the world model and the DLO predictor fine-tuned from trained
checkpoints (the shipped ones) on a tiny simulated cache; flags that disagree with them."""

import argparse
import contextlib
import io
import json
import re

import pytest
import torch
from torch.testing import assert_close

from forest_model.checkpoints import default_dlo_path, default_world_model_path
from forest_model.cli import main
from forest_model.dlo import DloPredictor
from forest_model.errors import ConfigError
from forest_model.online.engine import ForesightEngine
from forest_model.train import cli as train_cli
from forest_model.train.recipes import Recipe
from forest_model.world.checkpoint import (
    FORMAT_VAE,
    FORMAT_WORLD,
    VERSION,
    float_state,
    load_checkpoint,
    save_checkpoint,
)
from forest_model.world.config import WorldConfig
from forest_model.world.dit import ForestDiT
from forest_model.world.model import WorldModel
from forest_model.world.sampling import SamplingConfig
from forest_model.world.vae import MaskVAE

#: A learning rate at which one AdamW step moves a weight by at most about itself (Adam's
#: first update is lr * g / |g|; no weight decay in the world recipes, 0.05 * lr in the DLO's).
TINY_LR = '1e-9'
#: "Starts from the init's weights" after one such step: 1000 times the step, and far below
#: how much the trained weights differ from a fresh initialisation (> 0.1, asserted below).
ATOL = 1e-6


@pytest.fixture(scope='module')
def cache(tmp_path_factory):
    """A stage-1 cache of 30 simulated stows at the shipped model's resolution (64)."""
    root = tmp_path_factory.mktemp('init')
    bag, out = root / 'bag', root / 'cache'
    assert main(['sim', '--events', '30', '--seed', '5', '--height', '64', '--out', str(bag),
                 '--no-progress']) == 0
    assert main(['build-dataset', str(bag), '--out', str(out)]) == 0
    return out


def _common(cache):
    return ['--cache', str(cache), '--no-progress', '--threads', '1']


@pytest.fixture(scope='module')
def adapted(cache, world_checkpoint, tmp_path_factory):
    """One step of the recipe adapt from the shipped (exported) world checkpoint, exported
    again; its paths and what it printed."""
    root = tmp_path_factory.mktemp('adapted')
    out, ship = root / 'world.pt', root / 'ship.pt'
    text = io.StringIO()
    with contextlib.redirect_stdout(text):
        assert main(['train', '--stage', 'world', '--recipe', 'adapt', '--init',
                     str(world_checkpoint), '--out', str(out), '--export', str(ship),
                     '--iters', '1', '--lr', TINY_LR, '--batch-size', '4',
                     *_common(cache)]) == 0
    return {'out': out, 'ship': ship, 'stdout': text.getvalue()}


def test_world_init_from_the_shipped_file_starts_from_its_weights(adapted, world_checkpoint):
    init = load_checkpoint(world_checkpoint, FORMAT_WORLD)
    full = load_checkpoint(adapted['out'], FORMAT_WORLD, required=('model', 'ema', 'optimizer'))
    assert full['step'] == 1
    assert full['config'] == init['config']
    # as configs: fields added since the shipped file was written take their defaults
    assert SamplingConfig.from_dict(full['sampling']) == SamplingConfig.from_dict(init['sampling'])
    rec = Recipe.from_dict(full['recipe'])
    assert rec.name == 'adapt' and rec.model == WorldConfig.from_dict(init['config'])
    assert (rec.init.path, rec.init.step, len(rec.init.sha256)) == (
        world_checkpoint.name, init['step'], 16)
    # the exported file holds EMA weights only: the model and its EMA both start from them
    start = float_state(init['ema'])
    assert_close(full['model'], start, atol=ATOL, rtol=0)
    assert_close(full['ema'], start, atol=ATOL, rtol=0)
    assert_close(full['vae'], init['vae'], atol=0, rtol=0)            # the init's own VAE
    torch.manual_seed(0)
    fresh = ForestDiT(rec.model).state_dict()
    assert max(float((full['model'][k] - fresh[k]).abs().max()) for k in fresh) > 0.1
    # what the node loads: the export, with the init's architecture and sampling config
    model = WorldModel.load(adapted['ship'])
    assert model.config == rec.model
    assert model.sampling == SamplingConfig.from_dict(init['sampling'])
    engine = ForesightEngine.load(adapted['ship'], dlo_path=default_dlo_path())
    assert engine.model.config == rec.model
    assert WorldModel.load(adapted['out']).config == rec.model      # the full file loads too
    # 30 stows: the recipe's 48 held-out stows are clamped to 10 %, and the run says so
    assert re.search(r'--holdout: [12] held-out stows, not 48', adapted['stdout']), \
        adapted['stdout']
    assert f'from {world_checkpoint.name} (step {init["step"]})' in adapted['stdout']


def test_adapt_says_how_it_compares_with_its_start_and_keeps_the_start_it_cannot_beat(
        cache, world_checkpoint, tmp_path):
    """The adapt recipe evaluates its start on the held-out stows at the served sampling
    and keeps the best EMA weights: steps at a learning rate that wrecks the weights (50: 2 at
    the second warm-up step) do not
    beat the start, so the run returns the start's weights exactly and says so."""
    out = tmp_path / 'wrecked.pt'
    text = io.StringIO()
    with contextlib.redirect_stdout(text):
        assert main(['train', '--stage', 'world', '--recipe', 'adapt', '--init',
                     str(world_checkpoint), '--out', str(out), '--iters', '4',
                     '--eval-every', '2', '--lr', '50', '--batch-size', '4',
                     *_common(cache)]) == 0
    printed = text.getvalue()
    report = [json.loads(line) for line in printed.splitlines() if line.startswith('{')][-1]
    assert report['kept_step'] == 0 and report['start_n_iou'] == report['held_out_n_iou']
    assert 'the start kept (no step beat it)' in printed, printed
    init = load_checkpoint(world_checkpoint, FORMAT_WORLD)
    kept = torch.load(out, weights_only=True)
    assert kept['history']['kept_step'] == 0
    for k, v in float_state(init['ema']).items():
        assert torch.equal(kept['ema'][k], v), k       # exact: a copy of the start's weights
    assert [e[0] for e in kept['history']['eval']] == [0, 2, 4]


def test_world_init_from_a_full_checkpoint_takes_its_training_weights(adapted, cache,
                                                                     world_checkpoint,
                                                                     tmp_path):
    """A full --out checkpoint: its model weights (not its EMA), any recipe, --vae may name a
    world checkpoint of the same VAE config."""
    full = torch.load(adapted['out'], weights_only=True)
    full['ema'] = {k: v + 1.0 for k, v in full['ema'].items()}      # tell the two apart
    save_checkpoint(full, tmp_path / 'full.pt')
    out = tmp_path / 'again.pt'
    assert main(['train', '--stage', 'world', '--init', str(tmp_path / 'full.pt'),
                 '--vae', str(world_checkpoint), '--out', str(out), '--iters', '1',
                 '--lr', TINY_LR, '--batch-size', '4', '--holdout', '0', '--snap-iou', '0.5',
                 *_common(cache)]) == 0
    again = torch.load(out, weights_only=True)
    assert_close(again['model'], full['model'], atol=ATOL, rtol=0)
    assert_close(again['ema'], full['model'], atol=ATOL, rtol=0)
    rec = Recipe.from_dict(again['recipe'])
    assert rec.name == 'cpu' and (rec.init.path, rec.init.step) == ('full.pt', 1)
    # the sampling config is the init's, with the flag's override
    assert again['sampling'] == SamplingConfig.from_dict(full['sampling']).with_(
        snap_iou=0.5).to_dict()


def _args(argv):
    parser = argparse.ArgumentParser()
    train_cli.add_arguments(parser)
    return parser.parse_args(argv)


@pytest.mark.parametrize('flag', [('--depth', '2'), ('--no-rgb',), ('--variant', 'DI'),
                                  ('--prediction', 'epsilon')], ids=lambda f: f[0])
def test_an_architecture_flag_that_disagrees_with_init_is_an_error(flag, cache, tmp_path,
                                                                   world_checkpoint):
    args = _args(['--stage', 'world', '--init', str(world_checkpoint), '--out',
                  str(tmp_path / 'w.pt'), *flag, *_common(cache)])
    with pytest.raises(ConfigError, match=f'^{flag[0]}: .*{default_world_model_path().name}'):
        train_cli.run(args)
    assert not (tmp_path / 'w.pt').exists()
    # a flag that agrees with the checkpoint is no conflict
    same = _args(['--stage', 'world', '--init', str(world_checkpoint), '--out', 'o',
                  '--depth', '4', '--variant', 'J', *_common(cache)])
    init = load_checkpoint(world_checkpoint, FORMAT_WORLD)
    assert train_cli.resolve_recipe(same, init).model == WorldConfig.from_dict(init['config'])


def test_a_vae_of_another_config_than_init_is_an_error(cache, tmp_path, world_checkpoint,
                                                       tiny_config, capsys):
    vae = tmp_path / 'vae16.pt'
    save_checkpoint({'format': FORMAT_VAE, 'version': VERSION, 'config': tiny_config.to_dict(),
                     'vae': MaskVAE(tiny_config.vae).state_dict()}, vae)
    argv = ['train', '--stage', 'world', '--init', str(world_checkpoint), '--vae', str(vae),
            '--out', str(tmp_path / 'w.pt'), *_common(cache)]
    assert main(argv) == 1
    assert '--vae' in capsys.readouterr().err
    with pytest.raises(ConfigError, match='^--vae: .*vae16.pt'):
        train_cli.run(_args(argv[1:]))


@pytest.mark.parametrize('vae', [False, True], ids=['own-encoder', 'vae-from-world-file'])
def test_dlo_init_starts_from_the_shipped_predictor(vae, cache, tmp_path, world_checkpoint):
    out = tmp_path / 'dlo.pt'
    extra = ['--vae', str(world_checkpoint)] if vae else []
    assert main(['train', '--stage', 'dlo', '--recipe', 'adapt', '--init',
                 str(default_dlo_path()), '--out', str(out), '--iters', '1', '--lr', TINY_LR,
                 *extra, *_common(cache)]) == 0
    got, init = DloPredictor.load(out), DloPredictor.load(default_dlo_path())
    assert got.cfg == init.cfg and got.encoder.kind == 'vae'
    assert_close(got.net.state_dict(), init.net.state_dict(), atol=ATOL, rtol=0)
    assert (got.meta['init']['path'], got.meta['init']['step']) == (
        default_dlo_path().name, init.meta['iters'])
    assert got.meta['iters'] == 1
    # the mask encoder is the VAE shipped in the world checkpoint either way
    world_vae = torch.load(world_checkpoint, weights_only=True)['vae']
    assert_close(torch.load(out, weights_only=True)['encoder']['state'], world_vae, atol=0,
                 rtol=0)


def test_dlo_init_with_a_vae_for_a_pooling_predictor_is_an_error(cache, tmp_path,
                                                                 world_checkpoint):
    pool = tmp_path / 'pool.pt'
    assert main(['train', '--stage', 'dlo', '--out', str(pool), '--iters', '1',
                 *_common(cache)]) == 0
    assert DloPredictor.load(pool).cfg.encoder == 'pool'
    args = _args(['--stage', 'dlo', '--init', str(pool), '--vae', str(world_checkpoint),
                  '--out', str(tmp_path / 'd.pt'), *_common(cache)])
    with pytest.raises(ConfigError, match="^--vae: .*'pool'"):
        train_cli.run(args)
