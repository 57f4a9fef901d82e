# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""The nodes' ROS parameters, generated from the settings they set (forest_model.settings):
name, default, description and range come from each field's declaration, so that a
parameter, a command-line option and the config it sets are declared once.

A parameter left to the checkpoint (a sampling setting with ``from_checkpoint``) has the
checkpoint marker of its ROS type as default: -1.0 for a number, 'checkpoint' for an on/off
switch (a string parameter then: 'on', 'off' or 'checkpoint'); ``setting_values`` maps it to
``forest_model.settings.CHECKPOINT`` for ``override``.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
import dataclasses
from dataclasses import dataclass
import os
from typing import Any

from rcl_interfaces.msg import ParameterDescriptor

from forest_model.checkpoints import default_dlo_path, default_world_model_path
from forest_model.errors import ConfigError
from forest_model.online.fallback import FallbackRule
from forest_model.online.policy import RequestLimits
from forest_model.planning import PLAN_GRID, POD_OBJECTIVE, Objective, PlannerConfig
from forest_model.settings import (
    CHECKPOINT,
    default_of,
    kind_of,
    must_be,
    override,
    range_text,
    setting,
    settings_of,
)
from forest_model.stage1.build import Stage1Config
from forest_model.world.precision import PrecisionSettings
from forest_model.world.sampling import SamplingConfig

__all__ = ['MARKERS', 'PARAMETERS', 'SOURCES', 'ForesightNodeSettings', 'PlannerNodeSettings',
           'ReplaySettings', 'SharedNodeSettings', 'Spec', 'declare_parameters', 'model_paths',
           'node_sampling', 'policy_settings', 'setting_values', 'station_parts',
           'validate_parameter']

#: the checkpoint marker of each setting type.
MARKERS = {float: -1.0, bool: 'checkpoint'}


def _optional_file(v: str) -> str | None:
    return None if not v or os.path.isfile(v) else f'no such file: {v!r}'


def _dlo_file(v: str) -> str | None:
    return None if v == 'off' else _optional_file(v)


@dataclass(frozen=True)
class SharedNodeSettings:
    """What foresight_node and planner_node share: the services between them and how they
    join the parts of a stow on the /stow topics (each node's defaults: SOURCES)."""

    service_name: str = setting('forest/predict_stow', 'name of the PredictStow service '
                                '(foresight_node serves it, planner_node calls it)')
    pod_service_name: str = setting('forest/predict_pod', 'name of the PredictPod service '
                                    '(foresight_node serves it, planner_node calls it for pod '
                                    'stows)')
    sync_timeout_s: float = setting(5.0, 'drop a stow whose parts are incomplete after this '
                                    'long', low=0.0, low_open=True)
    max_pending: int = setting(32, 'most incomplete stows buffered at once', low=1,
                               high=10000)
    queue_depth: int = setting(100, 'subscription and publisher queue depth (a burst of this '
                               'many messages per topic is absorbed)', low=1, high=10000)
    induct_side_camera: bool = setting(False, "the cell's induct station has a side camera; "
                                       'each stow waits for its /stow/induct/side_image (off: '
                                       'messages on that topic are ignored, and counted)')
    item_dimensions: bool = setting(False, "the cell's catalogue publishes "
                                    '/stow/induct/dimensions; each stow waits for it (off: '
                                    'messages on that topic are ignored, and counted)')


@dataclass(frozen=True)
class ForesightNodeSettings:
    """foresight_node's own settings: its model files, threads, backlog, QoS and outputs."""

    model_path: str = setting('', "world-model checkpoint (.pt); '' = the shipped cpu "
                              'FOREST-J')
    dlo_model_path: str = setting('', "DLO predictor checkpoint; '' = the shipped one, 'off' "
                                  '= geometric DLO only')
    device: str = setting('cpu', 'torch device', choices=('cpu', 'cuda'))
    torch_threads: int = setting(0, 'torch threads per prediction; 0 = auto (one thread for a '
                                 'single candidate sample, where it is faster, else all)',
                                 low=0, high=1024)
    max_backlog: int = setting(64, 'most complete topic stows (predictions and scores) queued '
                               'for the inference worker; beyond it the oldest is dropped with '
                               'a warning. PredictStow calls go before this queue', low=1,
                               high=100000)
    image_qos: str = setting('reliable', 'QoS of image topics',
                             choices=('reliable', 'sensor_data'))
    record_path: str = setting('', 'record every observed stow and prediction to this MCAP '
                               "bag directory ('' = off)")
    overlay_dir: str = setting('', "also write each overlay as PNG into this folder ('' = "
                               'off)')
    status_period_s: float = setting(2.0, 'period of the /diagnostics status', low=0.0,
                                     low_open=True)
    default_bin_width_m: float = setting(0.45, 'bin width used when a request gives 0',
                                         low=0.0, low_open=True)
    default_bin_height_m: float = setting(0.32, 'bin height used when a request gives 0',
                                          low=0.0, low_open=True)
    fallback: str = setting('off', "'auto': a stow mode where FOREST's online self-score is "
                            'measured worse than copy-paste+gravity (CP+G) is answered from '
                            "CP+G (flagged in the result) until FOREST is no longer worse; "
                            "'off': always FOREST. The comparison runs and is in /diagnostics "
                            'either way', choices=('off', 'auto'))


@dataclass(frozen=True)
class PlannerNodeSettings:
    """planner_node's own settings."""

    deadline_s: float = setting(5.0, 'deadline of every PredictStow call, from the stow being '
                                'complete; past it (or at once when the service is not '
                                'available) the stow gets a planner/choice with success=false '
                                'and the reason', low=0.0, low_open=True)
    plan_grid_px: int = setting(PLAN_GRID, 'side (px) of the square grid the candidates are '
                                'laid out on: the pre-stow masks and the item seen by the '
                                'induct camera are resampled to it (the closed-loop '
                                'evaluation and the pod value head use 64)', low=16, high=256)
    choices_path: str = setting('', "append every choice as one JSON line to this file ('' = "
                                'off)')
    value_model_path: str = setting('', "pod value head the objective 'value' ranks pod "
                                    "candidates by ('' = the shipped one)")


@dataclass(frozen=True)
class ReplaySettings:
    """bag_replay's settings."""

    bag: str = setting('', 'ARMBench-as-bag directory or .mcap file to replay')
    rate: float = setting(2.0, 'stow events per second', low=0.0, low_open=True)
    wait_for_subscribers: int = setting(1, 'wait until each pre-stow topic has this many '
                                        'subscribers (post-stow topics: one)', low=0, high=100)
    wait_timeout_s: float = setting(30.0, 'give up waiting for subscribers after this long',
                                    low=0.0, low_open=True)
    max_events: int = setting(0, 'stop after this many events (0 = all)', low=0, high=10**9)
    include_post: bool = setting(True, 'also publish the post-stow topics')


@dataclass(frozen=True)
class Source:
    """Where some of a node's parameters come from: settings of cls, named as parameters
    prefix + name (or as rename says), with the node's own defaults where given."""

    cls: type
    names: tuple[str, ...] | None = None
    prefix: str = ''
    rename: Mapping[str, str] | None = None
    defaults: Mapping[str, Any] | None = None
    read_only: bool = False
    #: what the node does with a setting, added to its description.
    notes: Mapping[str, str] | None = None

    def parameters(self) -> dict[str, str]:
        """parameter name -> field name."""
        return {(self.rename or {}).get(n, self.prefix + n): n
                for n in settings_of(self.cls, self.names)}


_INDUCT = Source(Stage1Config, ('induct_px_per_m', 'induct_threshold', 'item_views'),
                 read_only=True)
#: which of the induct station's optional parts a stow waits for (the cell's equipment).
_STATION = Source(SharedNodeSettings, ('induct_side_camera', 'item_dimensions'), read_only=True)
#: table -> the settings its parameters set, in declaration order.
SOURCES: dict[str, tuple[Source, ...]] = {
    'foresight': (
        Source(ForesightNodeSettings, ('model_path', 'dlo_model_path', 'device'),
               read_only=True),
        Source(SamplingConfig, defaults={'steps': 10, 'samples': 16, 'seed': 0},
               notes={n: 'of topic-driven predictions and of PredictStow requests that '
                         'give 0' + (' (seed: < 0)' if n == 'seed' else '')
                      for n in ('steps', 'samples', 'seed')}),
        Source(ForesightNodeSettings, ('torch_threads',), read_only=True),
        Source(PrecisionSettings, read_only=True),
        Source(RequestLimits, ('max_candidates', 'max_pod_candidates')),
        Source(SharedNodeSettings, ('sync_timeout_s', 'max_pending')),
        Source(ForesightNodeSettings, ('max_backlog',)),
        Source(RequestLimits, ('max_work', 'max_image_pixels', 'max_response_mb')),
        Source(SharedNodeSettings, ('queue_depth',), read_only=True),
        Source(ForesightNodeSettings, ('image_qos',), read_only=True),
        Source(SharedNodeSettings, ('service_name', 'pod_service_name'), read_only=True),
        Source(ForesightNodeSettings, ('record_path',), read_only=True),
        Source(ForesightNodeSettings, ('overlay_dir',)),
        Source(ForesightNodeSettings, ('status_period_s',), read_only=True),
        Source(ForesightNodeSettings, ('default_bin_width_m', 'default_bin_height_m')),
        _INDUCT,
        _STATION,
        Source(ForesightNodeSettings, ('fallback',)),
        Source(FallbackRule, prefix='fallback_'),
    ),
    'planner': (
        Source(SharedNodeSettings, ('service_name', 'pod_service_name'), read_only=True),
        Source(PlannerConfig, ('positions',)),
        _INDUCT,
        _STATION,
        Source(PlannerConfig, ('sweeps', 'steps', 'samples')),
        Source(Objective, ('dlo', 'confidence_weight', 'sweep_cost_m'),
               rename={'dlo': 'objective'}),
        Source(Objective, prefix='pod_', rename={'dlo': 'pod_objective'},
               defaults=dataclasses.asdict(POD_OBJECTIVE),
               notes={'dlo': 'of pod stows (pod/stow)'}),
        Source(PlannerNodeSettings, ('deadline_s',)),
        Source(SharedNodeSettings, ('sync_timeout_s',)),
        Source(SharedNodeSettings, ('max_pending', 'queue_depth'), defaults={'queue_depth': 10},
               read_only=True),
        Source(PlannerNodeSettings, ('plan_grid_px',)),
        Source(PlannerNodeSettings, ('choices_path', 'value_model_path'), read_only=True),
    ),
    'replay': (
        Source(ReplaySettings, ('bag',), read_only=True),
        Source(ReplaySettings, ('rate',)),
        Source(ReplaySettings, ('wait_for_subscribers', 'wait_timeout_s'), read_only=True),
        Source(ReplaySettings, ('max_events', 'include_post')),
    ),
}
#: further checks of single parameters (files that must exist).
_CHECKS: dict[tuple[str, str], Callable[[Any], str | None]] = {
    ('foresight', 'model_path'): _optional_file,
    ('foresight', 'dlo_model_path'): _dlo_file,
}


@dataclass(frozen=True)
class Spec:
    """One parameter: default, description, a check returning an error text or None."""

    default: Any
    description: str
    check: Callable[[Any], str | None] = lambda value: None
    read_only: bool = False
    #: the setting it sets: (dataclass, field name).
    field: tuple[type, str] | None = None


def _spec(source: Source, name: str, extra: Callable[[Any], str | None] | None) -> Spec:
    s = settings_of(source.cls, [name])[name]
    kind = kind_of(source.cls, name)
    rng = range_text(s)
    if s.from_checkpoint:
        marker = MARKERS[kind]
        default = marker
        if kind is bool:
            text = f"{s.help}: 'on', 'off' or 'checkpoint' (the checkpoint's)"
        else:
            text = f"{s.help} ({rng}); {marker:g} = the checkpoint's"
    else:
        marker = object()
        default = (source.defaults or {}).get(name, default_of(source.cls, name))
        if default is None:
            default = s.none_means
        text = s.help + (f' ({rng})' if rng and s.choices is None else
                         f" ({' or '.join(repr(c) for c in s.choices)})" if s.choices else '')

    def check(value: Any) -> str | None:
        if value == marker:
            return None
        got = (value == 'on') if kind is bool and value in ('on', 'off') else value
        if kind is bool and s.from_checkpoint and value not in ('on', 'off'):
            return "must be one of ('checkpoint', 'on', 'off')"
        if not s.accepts(got):
            return must_be(s) + (f" (or {marker:g}, the checkpoint's)"
                                 if s.from_checkpoint else '')
        return extra(value) if extra else None

    note = (source.notes or {}).get(name)
    if note:
        text = f'{text}; {note}'
    return Spec(default, text, check, source.read_only, (source.cls, name))


def _table(table: str) -> dict[str, Spec]:
    out: dict[str, Spec] = {}
    for source in SOURCES[table]:
        for param, name in source.parameters().items():
            out[param] = _spec(source, name, _CHECKS.get((table, param)))
    return out


PARAMETERS: dict[str, dict[str, Spec]] = {table: _table(table) for table in SOURCES}


def setting_values(table: str, cls: type, get: Callable[[str], Any],
                   names: Iterable[str] | None = None, *, prefix: str | None = None
                   ) -> dict[str, Any]:
    """field -> value of the settings of cls that table's parameters set (get: parameter
    name -> value), CHECKPOINT for those at their checkpoint marker; for ``override``.

    :param prefix: only the parameters of cls's Source with this prefix (a table that sets
        cls twice: planner_node's single-bin objective, '', and its pod one, 'pod_');
        None: of every Source of cls."""
    wanted = None if names is None else set(names)
    mine = {param for src in SOURCES[table] if src.cls is cls
            and (prefix is None or src.prefix == prefix) for param in src.parameters()}
    out = {}
    for param, spec in PARAMETERS[table].items():
        if spec.field is None or spec.field[0] is not cls or param not in mine:
            continue
        name = spec.field[1]
        if wanted is not None and name not in wanted:
            continue
        value = get(param)
        s = settings_of(cls, [name])[name]
        kind = kind_of(cls, name)
        if s.from_checkpoint and value == MARKERS[kind]:
            value = CHECKPOINT
        elif kind is bool and isinstance(value, str):
            value = value == 'on'
        out[name] = value
    return out


def declare_parameters(node: Any, table: str) -> None:
    """Declare every parameter of the table on node; raise ValueError on invalid values."""
    for name, spec in PARAMETERS[table].items():
        node.declare_parameter(name, spec.default, ParameterDescriptor(
            description=spec.description, read_only=spec.read_only))
        error = validate_parameter(table, name, node.get_parameter(name).value)
        if error:
            raise ValueError(f'parameter {error}')


def validate_parameter(table: str, name: str, value: Any) -> str | None:
    """Return an error text naming the parameter, or None when value is acceptable."""
    spec = PARAMETERS[table].get(name)
    if spec is None:
        return None
    if type(value) is not type(spec.default) and not (
            isinstance(spec.default, float) and isinstance(value, int)
            and not isinstance(value, bool)):
        return f'{name}: expected {type(spec.default).__name__}, got {value!r}'
    error = spec.check(value)
    return f'{name}: {error}, got {value!r}' if error else None


def model_paths(node: Any) -> tuple[str, str | None]:
    """The world-model and DLO checkpoint paths of a foresight node ('' = shipped)."""
    model = node.get_parameter('model_path').value or str(default_world_model_path())
    dlo = node.get_parameter('dlo_model_path').value
    if dlo == 'off':
        return model, None
    if not dlo:
        dlo = str(default_dlo_path()) if default_dlo_path().is_file() else None
    return model, dlo


def policy_settings(get: Callable[[str], Any]) -> dict[str, Any]:
    """ServingPolicy.configure's settings from foresight_node's parameters (get: name ->
    value); ConfigError naming the parameter when they clash."""
    from_checkpoint = [n for n, s in settings_of(SamplingConfig).items() if s.from_checkpoint]
    try:
        rule = FallbackRule(**setting_values('foresight', FallbackRule, get))
    except ConfigError as exc:
        raise ConfigError(f'fallback_{exc}') from exc
    return {'limits': RequestLimits(**setting_values('foresight', RequestLimits, get)),
            'sampling_settings': setting_values('foresight', SamplingConfig, get,
                                                from_checkpoint),
            'fallback_mode': get('fallback'), 'rule': rule}


def node_sampling(get: Callable[[str], Any], base: SamplingConfig) -> SamplingConfig:
    """foresight_node's steps, samples and seed (its topic predictions, and requests that
    give 0) on base (the checkpoint's sampling config)."""
    return override(base, setting_values('foresight', SamplingConfig, get,
                                         ('steps', 'samples', 'seed')))


#: the parameter that says a cell has each of the induct station's optional parts
#: (online.tracker.OPTIONAL_PARTS).
_STATION_PARTS = {'induct_side_image': 'induct_side_camera', 'dimensions': 'item_dimensions'}


def station_parts(get: Callable[[str], Any]) -> tuple[str, ...]:
    """The induct station's optional parts each stow waits for, by the parameters
    induct_side_camera and item_dimensions (get: name -> value)."""
    return tuple(part for part, name in _STATION_PARTS.items() if get(name))
