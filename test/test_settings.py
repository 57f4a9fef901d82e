# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""One declaration per knob: every option of forest train / eval / plan-eval and every node
parameter sets a declared dataclass field (or is an input, an output or a machine choice,
listed below), every declared setting is exposed by a front end, and the generated texts,
ranges and config file agree with the declarations."""

from __future__ import annotations

import argparse
from dataclasses import fields
from functools import partial
from pathlib import Path

import pytest

from forest_model.commands import build_parser
from forest_model.errors import ConfigError
from forest_model.evaluation.closed_loop import ClosedLoopConfig
from forest_model.online.fallback import FallbackRule
from forest_model.online.policy import RequestLimits
from forest_model.planning import Objective, PlannerConfig
from forest_model.settings import CHECKPOINT, add_arguments, override, settings_of, values_from
from forest_model.stage1.build import Stage1Config
from forest_model.train.recipes import Recipe, VAERecipe, WorldRecipe
from forest_model.train.stages import MODEL_SETTINGS
from forest_model.world.config import WorldConfig
from forest_model.world.sampling import SamplingConfig
from forest_ros import write_config
from forest_ros.params import (
    PARAMETERS,
    ForesightNodeSettings,
    PlannerNodeSettings,
    ReplaySettings,
    SharedNodeSettings,
    validate_parameter,
)

REPO = Path(__file__).resolve().parents[1]

#: the classes whose declared settings some front end must expose.
DECLARED = (SamplingConfig, Objective, PlannerConfig, FallbackRule, RequestLimits,
            ForesightNodeSettings, PlannerNodeSettings, ReplaySettings, SharedNodeSettings,
            WorldConfig, WorldRecipe, Recipe)
#: Stage1Config declares the induct camera only.
PARTLY_DECLARED = {Stage1Config: ('induct_px_per_m', 'induct_threshold')}

#: options that are no setting: what a command reads and writes, what it runs on, how much of
#: the input it takes and what it prints.
RUN_INPUTS = {
    'train': {'--stage', '--recipe', '--cache', '--out', '--vae', '--placement', '--init',
              '--max-stows', '--resume', '--export', '--device', '--threads', '--no-progress'},
    'eval': {'--bags', '--out', '--checkpoint', '--cache', '--protocol', '--unseen-bags',
             '--threads', '--device', '--max-events', '--dlo', '--no-dlo', '--no-multistow',
             '--qualitative', '--json', '--value-head', '--save-ranking'},
    'plan-eval': {'--out', '--policies', '--checkpoint', '--dlo', '--workers', '--threads',
                  '--no-progress', '--pod', '--value-head', '--save-ranking'},
    'demo': {'--bag', '--checkpoint', '--out', '--node-param', '--no-planner', '--domain-id',
             '--timeout'},
}
#: options written by hand that set a dataclass field: (class, field) each; the test checks
#: that the field exists. The recipe's per-stage overrides (--iters, --batch-size, --lr) set
#: the field of the stage being trained.
FIELD_OPTIONS = {
    'train': {'--iters': (VAERecipe, 'iters'), '--batch-size': (VAERecipe, 'batch_size'),
              '--lr': (VAERecipe, 'lr')},
    'eval': {'--unseen-induct-px-per-m': (Stage1Config, 'induct_px_per_m')},
    'plan-eval': {'--seed': (ClosedLoopConfig, 'seed'), '--bins': (ClosedLoopConfig, 'bins'),
                  '--first-bin': (ClosedLoopConfig, 'first_bin'),
                  '--budget': (ClosedLoopConfig, 'budget'),
                  '--fill-max': (ClosedLoopConfig, 'fill_max'),
                  '--world': (ClosedLoopConfig, 'family'),
                  '--oracle-seeds': (ClosedLoopConfig, 'oracle_seeds'),
                  '--height': (ClosedLoopConfig, 'height_px')},
    'demo': {'--events': (ReplaySettings, 'max_events'), '--rate': (ReplaySettings, 'rate')},
}
#: at most this many options of `forest train` written by hand set a recipe or model field
#: (the per-stage --iters, --batch-size, --lr); every other one is generated.
MOST_HAND_WRITTEN_TRAIN = 5


def _options(command: str) -> list[argparse.Action]:
    parser = build_parser([command])
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return [a for a in sub.choices[command]._actions
            if a.option_strings and a.option_strings[0] not in ('-h', '--help')]


@pytest.mark.parametrize('command', sorted(RUN_INPUTS))
def test_every_option_sets_a_declared_field(command):
    wrong = []
    for action in _options(command):
        flag = action.option_strings[0]
        if hasattr(action, 'setting'):
            cls, name = action.setting
            assert name in settings_of(cls), (flag, cls, name)
        elif flag in FIELD_OPTIONS[command]:
            cls, name = FIELD_OPTIONS[command][flag]
            assert name in {f.name for f in fields(cls)}, (flag, cls, name)
        elif flag not in RUN_INPUTS[command]:
            wrong.append(flag)
    assert not wrong, (f'forest {command}: options with no field (declare the setting, or '
                       f'list an input in test_settings.RUN_INPUTS): {wrong}')


def test_the_training_knobs_are_declared_once():
    """forest train's options that set a model or recipe field are generated from its
    declaration, but for a few per-stage ones; every model setting a front end changes is
    declared, with its flag."""
    assert len(FIELD_OPTIONS['train']) <= MOST_HAND_WRITTEN_TRAIN
    generated = {a.setting for a in _options('train') if hasattr(a, 'setting')}
    assert {(WorldConfig, n) for n in MODEL_SETTINGS} <= generated
    assert {(Recipe, 'seed'), (WorldRecipe, 'eval_every'), (WorldRecipe, 'holdout')} <= generated
    by_flag = {a.option_strings[0]: a for a in _options('train')}
    assert by_flag['--no-rgb'].setting == (WorldConfig, 'use_rgb')
    assert by_flag['--learned-prior'].setting == by_flag['--no-learned-prior'].setting


def test_a_switch_sets_its_setting_both_ways():
    parser = argparse.ArgumentParser()
    add_arguments(parser, WorldConfig, ('use_rgb', 'learned_prior'), from_checkpoint=True,
                  switches={'use_rgb': (None, '--no-rgb'),
                            'learned_prior': ('--learned-prior', '--no-learned-prior')})
    values = partial(values_from, cls=WorldConfig, names=('use_rgb', 'learned_prior'))
    assert values(parser.parse_args([])) == {'use_rgb': None, 'learned_prior': None}
    assert values(parser.parse_args(['--no-rgb', '--learned-prior'])) == {
        'use_rgb': False, 'learned_prior': True}
    assert values(parser.parse_args(['--no-learned-prior']))['learned_prior'] is False
    with pytest.raises(SystemExit):                    # one or the other
        parser.parse_args(['--learned-prior', '--no-learned-prior'])
    with pytest.raises(ConfigError, match='on/off'):
        add_arguments(argparse.ArgumentParser(), WorldConfig, ('depth',),
                      switches={'depth': ('--deep', None)})


def test_every_node_parameter_is_generated_from_a_declaration():
    for table, specs in PARAMETERS.items():
        for name, spec in specs.items():
            assert spec.field is not None, (table, name)
            cls, field_name = spec.field
            assert field_name in settings_of(cls), (table, name)


def test_every_declared_setting_has_a_front_end():
    exposed = {spec.field for specs in PARAMETERS.values() for spec in specs.values()}
    exposed |= {a.setting for c in RUN_INPUTS for a in _options(c) if hasattr(a, 'setting')}
    declared = {(cls, n) for cls in DECLARED for n in settings_of(cls)}
    declared |= {(cls, n) for cls, names in PARTLY_DECLARED.items() for n in names}
    missing = sorted(f'{cls.__name__}.{n}' for cls, n in declared - exposed)
    assert not missing, f'settings no option or node parameter exposes: {missing}'


def test_the_node_and_the_dataclass_refuse_the_same_values():
    """The range is written once: a parameter generated from a setting refuses exactly what
    the dataclass refuses (and a setting left to the checkpoint takes its marker)."""
    for table, specs in PARAMETERS.items():
        for name, spec in specs.items():
            cls, field_name = spec.field
            s = settings_of(cls)[field_name]
            if isinstance(spec.default, bool) or isinstance(spec.default, str):
                continue
            step = 1 if isinstance(spec.default, int) else 1e-3
            kind = type(spec.default)
            for bound in (v for v in (s.low, s.high) if v is not None):
                for value in (bound - step, bound, bound + step):
                    value = kind(value)
                    ros_ok = validate_parameter(table, name, value) is None
                    assert ros_ok == s.accepts(value), (table, name, value)
            if s.from_checkpoint:
                assert validate_parameter(table, name, spec.default) is None
                assert 'checkpoint' in spec.description


def test_override_has_one_marker_for_the_checkpoints_value():
    base = SamplingConfig(steps=10, samples=16, direct_strength=0.4, prior_decode=True)
    assert override(base, {'direct_strength': CHECKPOINT, 'steps': 3}) == base.with_(steps=3)
    with pytest.raises(ConfigError, match='unknown settings'):
        override(base, {'guidance': 2.0})
    parser = argparse.ArgumentParser()
    add_arguments(parser, SamplingConfig, from_checkpoint=True)
    args = parser.parse_args(['--prior-decode', 'off', '--snap-iou', '0.5'])
    got = override(base, values_from(args, SamplingConfig))
    assert got == base.with_(prior_decode=False, snap_iou=0.5)
    with pytest.raises(ConfigError, match='--snap-iou: must be in'):
        values_from(parser.parse_args(['--snap-iou', '2']), SamplingConfig)


def test_the_config_file_is_current():
    path = REPO / 'config' / 'forest_ros.yaml'
    assert path.read_text() == write_config.render(), (
        f'{path.relative_to(REPO)} is stale: run python -m forest_ros.write_config')
