# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Training recipes as data: round trips, overrides, and the shipped checkpoints' recipes."""

import argparse
from dataclasses import MISSING, fields, is_dataclass, replace

import pytest
import torch

from forest_model.checkpoints import CHECKPOINT_DIR, default_world_model_path
from forest_model.errors import ConfigError
from forest_model.train import cli as train_cli
from forest_model.train.recipes import (
    ABLATION_RECIPES,
    ABLATIONS,
    RECIPES,
    RETIRED_FIELDS,
    InitFrom,
    Recipe,
    recipe,
)
from forest_model.train.stages import load_placement, placement_project
from forest_model.world.model import WorldModel
from forest_model.world.placement import PlacementConfig, PlacementNet
from forest_model.world.sampling import RETIRED_FIELDS as RETIRED_SAMPLING
from forest_model.world.sampling import SamplingConfig

#: fields that hold a value, not a switch: a seed is a seed at 0 too; init is filled in by
#: `forest train --init` at run time, never by a recipe.
NOT_SWITCHES = {'seed', 'init'}


@pytest.mark.parametrize('name', sorted(RECIPES))
def test_recipe_round_trips_through_plain_builtins(name):
    rec = recipe(name)
    assert Recipe.from_dict(rec.to_dict()) == rec
    assert rec.world.batch_size % rec.processes == 0


def test_shipped_checkpoints_carry_their_recipes():
    """forest pipeline makes what is shipped: the pymunk model is the recipe cpu, the default
    model the recipe both-worlds fine-tuned from it (its init names that file and step) with
    the same model config and sampling config."""
    pymunk = CHECKPOINT_DIR / 'forest_cpu_j.pt'
    raw = torch.load(pymunk, weights_only=True)
    assert Recipe.from_dict(raw['recipe']) == recipe('cpu')
    model = WorldModel.load(pymunk)
    assert model.config == recipe('cpu').model and model.sampling == recipe('cpu').sampling
    default = default_world_model_path()
    got = Recipe.from_dict(torch.load(default, weights_only=True)['recipe'])
    assert replace(got, init=None) == recipe('both-worlds')
    assert (got.init.path, got.init.step) == (pymunk.name, 8000)
    assert got.init.sha256 == InitFrom.of_file(pymunk, 8000).sha256
    assert WorldModel.load(default).sampling == recipe('both-worlds').sampling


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
    with pytest.raises(ConfigError, match='--direct-strength: must be in'):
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


def _switches(obj, prefix=''):
    """(path, default, value) of every field of a recipe part whose default switches it off
    (False, 0, 0.0, None, empty), nested parts included."""
    for f in fields(obj):
        value = getattr(obj, f.name)
        if is_dataclass(value):
            yield from _switches(value, f'{prefix}{f.name}.')
            continue
        default = f.default if f.default is not MISSING else (
            f.default_factory() if f.default_factory is not MISSING else value)
        if f.name not in NOT_SWITCHES and not default:
            yield f'{prefix}{f.name}', default


def test_every_switch_is_turned_on_by_some_recipe():
    """Lean by rule: a setting that is off by default and that no recipe turns on is a knob
    nobody uses; it goes (with its record in docs/experiments/2026-12-18-retired-knobs.md)."""
    unused = []
    for path, default in _switches(recipe('cpu')):
        values = []
        for rec in RECIPES.values():
            value = rec
            for part in path.split('.'):
                value = getattr(value, part)
            values.append(value)
            if path.startswith('data.'):    # the further worlds' data recipes count too
                values += [getattr(d, path[len('data.'):]) for d in rec.more_data]
        if all(v == default for v in values):
            unused.append(f'{path} (default {default!r})')
    assert not unused, 'settings no recipe turns on: ' + ', '.join(unused)


def test_recipes_and_sampling_with_retired_fields_load_at_their_one_value():
    """A checkpoint written before a knob was retired carries it at the value that means what
    the code does now: it loads; any other value is refused, naming the field."""
    cpu = recipe('cpu').to_dict()
    old = {**cpu, 'world': {**cpu['world'], **RETIRED_FIELDS['world']}}
    assert Recipe.from_dict(old) == recipe('cpu')
    with pytest.raises(ConfigError, match='world.cond_dropout is retired'):
        Recipe.from_dict({**cpu, 'world': {**cpu['world'], 'cond_dropout': 0.1}})
    # a data field, in data and in every further world's entry
    two = recipe('two-world').to_dict()
    old = {**two, 'data': {**two['data'], 'repeat': 1},
           'more_data': [{**d, 'repeat': 1} for d in two['more_data']]}
    assert Recipe.from_dict(old) == recipe('two-world')
    with pytest.raises(ConfigError, match='data.repeat is retired'):
        Recipe.from_dict({**two, 'more_data': [{**d, 'repeat': 3} for d in two['more_data']]})
    sampling = recipe('cpu').sampling
    assert SamplingConfig.from_dict({**sampling.to_dict(), **RETIRED_SAMPLING}) == sampling
    with pytest.raises(ConfigError, match='sampler is retired'):
        SamplingConfig.from_dict({**sampling.to_dict(), 'sampler': 'ddpm'})


@pytest.mark.parametrize('name', sorted(ABLATIONS))
def test_an_ablation_recipe_is_cpu_ablation_with_its_switches(name):
    """The paper tables' variants are recipes: each is what `--recipe cpu-ablation` with the
    variant's flags made (the flags tools/paper_variants.sh passed before they were data)."""
    flags = {'J': [], 'DI': ['--variant', 'DI'], 'SI': ['--variant', 'SI'],
             'J-noRGB': ['--no-rgb'], 'J-noProp': ['--no-props'],
             'J-noRGB-noProp': ['--no-rgb', '--no-props'],
             'paper-arch': ['--no-slot-prior', '--no-residual-prior', '--no-intent-map',
                            '--prediction', 'epsilon']}[name]
    parser = argparse.ArgumentParser()
    train_cli.add_arguments(parser)
    base = ['--stage', 'world', '--cache', 'c', '--out', 'o']
    by_flags = train_cli.resolve_recipe(parser.parse_args(base + ['--recipe', 'cpu-ablation',
                                                                  *flags]))
    own = train_cli.resolve_recipe(parser.parse_args(base + ['--recipe',
                                                             ABLATION_RECIPES[name]]))
    assert own.with_(name='cpu-ablation') == by_flags


def test_the_adapt_recipe_learns_from_the_item_the_node_serves():
    assert recipe('adapt').item == 'induct' and recipe('cpu').item == 'post'
    assert recipe('adapt').world.keep_best and not recipe('cpu').world.keep_best
    with pytest.raises(ConfigError, match="item must be 'post' or 'induct'"):
        recipe('cpu').with_(item='front')


def test_a_fine_tuned_placement_prior_is_read_as_its_start_unless_the_recipe_says():
    """PlacementRecipe.project None (the adapt recipe's): a fine-tune keeps its start's
    reading (the default model's prior is unprojected), from scratch the network's default;
    both-worlds says False outright."""
    unprojected = PlacementNet(PlacementConfig(project=False))
    projected = PlacementNet(PlacementConfig(project=True))
    assert placement_project(recipe('adapt'), unprojected) is False
    assert placement_project(recipe('adapt'), projected) is True
    assert placement_project(recipe('adapt'), None) is PlacementConfig().project
    assert placement_project(recipe('both-worlds'), projected) is False
    start = load_placement(default_world_model_path(), flag='--init')
    assert placement_project(recipe('adapt'), start) is False
