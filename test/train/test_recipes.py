# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Training recipes as data: round trips, overrides, and the shipped checkpoint's recipe."""

import argparse

import pytest
import torch

from forest_model.errors import ConfigError
from forest_model.train import cli as train_cli
from forest_model.train.recipes import RECIPES, Recipe, recipe
from forest_model.world.model import WorldModel


@pytest.mark.parametrize('name', sorted(RECIPES))
def test_recipe_round_trips_through_plain_builtins(name):
    rec = recipe(name)
    assert Recipe.from_dict(rec.to_dict()) == rec
    assert rec.world.batch_size % rec.processes == 0


def test_shipped_checkpoint_carries_the_cpu_recipe(world_checkpoint):
    """forest train --recipe cpu (make_checkpoint.sh) makes what is shipped: the same model
    config, optimisation settings and sampling config."""
    raw = torch.load(world_checkpoint, weights_only=True)
    assert Recipe.from_dict(raw['recipe']) == recipe('cpu')
    model = WorldModel.load(world_checkpoint)
    assert model.config == recipe('cpu').model and model.sampling == recipe('cpu').sampling


def _args(**kw):
    parser = argparse.ArgumentParser()
    train_cli.add_arguments(parser)
    base = ['--stage', kw.pop('stage', 'world'), '--cache', 'c', '--out', 'o']
    return parser.parse_args(base + [x for k, v in kw.items()
                                     for x in (f'--{k.replace("_", "-")}', str(v))])


def test_command_line_overrides_single_values_of_the_recipe():
    cpu = recipe('cpu')
    assert train_cli.resolve_recipe(_args()) == cpu
    rec = train_cli.resolve_recipe(_args(iters=10, lr=1e-3, depth=2, snap_iou=0.5))
    assert (rec.world.iters, rec.world.lr, rec.model.depth) == (10, 1e-3, 2)
    assert rec.sampling == cpu.sampling.with_(snap_iou=0.5)
    assert rec.vae == cpu.vae and rec.world.batch_size == cpu.world.batch_size
    vae = train_cli.resolve_recipe(_args(stage='vae', iters=5))
    assert vae.vae.iters == 5 and vae.world == cpu.world
    with pytest.raises(ConfigError, match='direct_strength'):
        train_cli.resolve_recipe(_args(direct_strength=1.5))
    with pytest.raises(ConfigError, match='recipe'):
        recipe('gpu')


def test_a_model_without_priors_is_given_sampling_from_pure_noise():
    parser = argparse.ArgumentParser()
    train_cli.add_arguments(parser)
    base = ['--stage', 'world', '--cache', 'c', '--out', 'o', '--recipe', 'cpu-ablation',
            '--no-slot-prior', '--no-residual-prior']
    rec = train_cli.resolve_recipe(parser.parse_args(base))
    assert rec.sampling.strengths == (1.0, 1.0) and not rec.sampling.prior_decode
    assert rec.sampling.samples == recipe('cpu').sampling.samples   # the rest is the recipe's
    with pytest.raises(ConfigError, match='--direct-strength: a model without slot prior'):
        train_cli.resolve_recipe(parser.parse_args(base + ['--direct-strength', '0.8']))
    # with either prior the recipe's SDEdit sampling stays
    one = train_cli.resolve_recipe(parser.parse_args(base[:-1]))
    assert one.sampling == recipe('cpu').sampling
