# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Declared ROS parameters of the nodes: defaults, descriptions and validation in one table."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
import os
from typing import Any

from rcl_interfaces.msg import ParameterDescriptor

from forest_model.checkpoints import default_dlo_path, default_world_model_path
from forest_model.planning import DLO_SOURCES
from forest_model.stage1.canonical import INDUCT_PX_PER_M, INDUCT_THRESHOLD

__all__ = ['PARAMETERS', 'Spec', 'declare_parameters', 'model_paths', 'validate_parameter']


@dataclass(frozen=True)
class Spec:
    """One parameter: default, description, a check returning an error text or None."""

    default: Any
    description: str
    check: Callable[[Any], str | None] = lambda value: None
    read_only: bool = False


def _int_range(lo, hi):
    return lambda v: None if isinstance(v, int) and lo <= v <= hi else f'must be {lo}..{hi}'


def _positive(v):
    return None if isinstance(v, (int, float)) and v > 0 else 'must be > 0'


def _non_negative(v):
    return None if isinstance(v, (int, float)) and 0 <= v < 1e9 else 'must be >= 0'


def _finite_non_negative(v):
    return None if isinstance(v, float) and 0 <= v < float('inf') else 'must be >= 0'


def _lab_distance(v):
    return None if isinstance(v, float) and 0 < v < 200 else 'must be in (0, 200)'


def _open_unit_above_half(v):
    return None if isinstance(v, float) and 0.5 < v < 1.0 else 'must be in (0.5, 1)'


def _one_of(*choices):
    return lambda v: None if v in choices else f'must be one of {choices}'


def _snap(v):
    return None if isinstance(v, float) and (v == -1.0 or 0 <= v <= 1) else \
        'must be -1 or in [0, 1]'


def _strength(v):
    return None if isinstance(v, float) and 0.0 <= v <= 1.0 else 'must be in [0, 1] (0 = ' \
        "the checkpoint's)"


def _dlo_file(v):
    return None if v == 'off' else _optional_file(v)


def _optional_file(v):
    return None if not v or os.path.isfile(v) else f'no such file: {v!r}'


PARAMETERS: dict[str, dict[str, Spec]] = {
    'foresight': {
        'model_path': Spec('', "world-model checkpoint (.pt); '' = the shipped cpu FOREST-J",
                           _optional_file, read_only=True),
        'dlo_model_path': Spec('', "DLO predictor checkpoint; '' = the shipped one, 'off' = "
                               'geometric DLO only', _dlo_file, read_only=True),
        'device': Spec('cpu', "torch device: 'cpu' or 'cuda'", _one_of('cpu', 'cuda'),
                       read_only=True),
        'steps': Spec(10, 'diffusion sampling steps (DDIM) of topic-driven predictions and '
                      'of PredictStow requests that give 0', _int_range(1, 1000)),
        'samples': Spec(16, 'samples per prediction: the masks of the sample that agrees best '
                        'with the others are returned; occupancy probability and confidence '
                        'come from all (16 at 10 steps: about the latency of 1 at 50 steps)',
                        _int_range(1, 16)),
        'seed': Spec(0, 'sampling seed', _int_range(0, 2**31 - 1)),
        'direct_strength': Spec(0.0, "SDEdit strength of direct inserts in (0, 1] (1 = from "
                                "pure noise, the paper); 0 = the checkpoint's", _strength),
        'sweep_strength': Spec(0.0, "the same for sweep inserts; 0 = the checkpoint's",
                               _strength),
        'prior_decode': Spec('checkpoint', "prior-corrected decoding: 'on', 'off' or "
                             "'checkpoint' (the checkpoint's)",
                             _one_of('checkpoint', 'on', 'off')),
        'snap_iou': Spec(-1.0, 'keep-in-place threshold in [0, 1] (0 = off); -1 = the '
                         "checkpoint's", _snap),
        'new_snap_iou': Spec(-1.0, "the new item's keep-at-prior threshold in [0, 1] (0 = "
                             "off); -1 = the checkpoint's", _snap),
        'torch_threads': Spec(0, 'torch threads per prediction; 0 = auto (one thread for a '
                              'single candidate sample, where it is faster, else all)',
                              _int_range(0, 1024), read_only=True),
        'max_candidates': Spec(16, 'largest K accepted by PredictStow', _int_range(1, 64)),
        'sync_timeout_s': Spec(5.0, 'drop a stow whose parts are incomplete after this long',
                               _positive),
        'max_pending': Spec(32, 'most incomplete stows buffered at once', _int_range(1, 10000)),
        'max_backlog': Spec(64, 'most complete topic stows (predictions and scores) queued for '
                            'the inference worker; beyond it the oldest is dropped with a '
                            'warning. PredictStow calls go before this queue',
                            _int_range(1, 100000)),
        'max_work': Spec(3200, 'work budget of one prediction: K candidates x samples x steps '
                         '(the planner default 8 x 4 x 2 = 64, the topic default 1 x 16 x 10 = '
                         '160); larger requests are refused with success=false',
                         _int_range(1, 10**7)),
        'max_image_pixels': Spec(2048 * 2048, 'largest input image (width x height) accepted on '
                                 'any topic or request; also bounds the size of every output '
                                 'image', _int_range(1, 4096 * 4096)),
        'max_response_mb': Spec(256, 'largest PredictStow response (K x (slots + 6) bytes per '
                                'pixel) accepted, in MB', _int_range(1, 65536)),
        'queue_depth': Spec(100, 'subscription and publisher queue depth (a burst of this many '
                            'messages per topic is absorbed)', _int_range(1, 10000),
                            read_only=True),
        'image_qos': Spec('reliable', "QoS of image topics: 'reliable' or 'sensor_data'",
                          _one_of('reliable', 'sensor_data'), read_only=True),
        'service_name': Spec('forest/predict_stow', 'name of the PredictStow service',
                             read_only=True),
        'record_path': Spec('', "record every observed stow and prediction to this MCAP bag "
                            "directory ('' = off)", read_only=True),
        'overlay_dir': Spec('', "also write each overlay as PNG into this folder ('' = off)"),
        'status_period_s': Spec(2.0, 'period of the /diagnostics status', _positive,
                                read_only=True),
        'default_bin_width_m': Spec(0.45, 'bin width used when a request gives 0', _positive),
        'default_bin_height_m': Spec(0.32, 'bin height used when a request gives 0', _positive),
        'induct_px_per_m': Spec(0.0, 'induct camera scale in pixels per meter, with which '
                                "item sizes are read from induct images; 0 = the default "
                                f"cell's ({INDUCT_PX_PER_M:g}, the simulator's base world)",
                                _non_negative, read_only=True),
        'induct_threshold': Spec(INDUCT_THRESHOLD, 'item/tray colour distance (CIE Lab) above '
                                 'which an induct pixel is the item; the tray colour is '
                                 'measured on the image border', _lab_distance, read_only=True),
        'fallback': Spec('off', "'auto': a stow mode where FOREST's online self-score is "
                         'measured worse than copy-paste+gravity (CP+G) is answered from CP+G '
                         "(flagged in the result) until FOREST is no longer worse; 'off': "
                         'always FOREST. The comparison runs and is in /diagnostics either way',
                         _one_of('off', 'auto')),
        'fallback_window': Spec(50, 'the last this many scored stows of a mode are compared',
                                _int_range(2, 100000)),
        'fallback_min_count': Spec(20, 'no switch to CP+G on fewer scored stows of the mode '
                                   '(2..fallback_window)', _int_range(2, 100000)),
        'fallback_confidence': Spec(0.95, 'confidence of the one-sided upper bound (Student t) '
                                    'of the mean N-IoU difference FOREST - CP+G that must lie '
                                    'below fallback_margin to switch', _open_unit_above_half),
        'fallback_margin': Spec(0.0, 'N-IoU by which FOREST must beat CP+G; back to FOREST '
                                "when the window's mean difference reaches it",
                                lambda v: None if isinstance(v, float) and -1 <= v <= 1
                                else 'must be in [-1, 1]'),
    },
    'planner': {
        'service_name': Spec('forest/predict_stow', 'PredictStow service to call',
                             read_only=True),
        'positions': Spec(5, 'direct-insert candidate positions per stow', _int_range(1, 16)),
        'induct_px_per_m': Spec(0.0, 'induct camera scale in pixels per meter (as the '
                                "foresight node's); 0 = the default cell's "
                                f'({INDUCT_PX_PER_M:g})', _non_negative, read_only=True),
        'induct_threshold': Spec(INDUCT_THRESHOLD, 'item/tray colour distance (CIE Lab) of the '
                                 'induct segmentation', _lab_distance, read_only=True),
        'sweeps': Spec(3, 'sweep-insert candidates per stow', _int_range(0, 16)),
        'steps': Spec(2, 'diffusion steps per planning call. Each insert runs the last '
                      "strength x steps of them from its slot prior (the checkpoint's SDEdit "
                      'strengths): at 2 steps and strength 0.4 a direct insert starts at '
                      't = 0 and comes back as its slot prior, at 0.8 a sweep insert jumps '
                      'from pure noise', _int_range(1, 1000)),
        'samples': Spec(4, 'samples per candidate (K = 8 x 4 at 2 steps answers in about '
                        '0.3 s here)', _int_range(1, 16)),
        'objective': Spec('geometric', "the DLO the choice ranks by: 'geometric' (the LO "
                          "change of the predicted masks) or 'learned' (the DLO predictor's on "
                          'the predicted masks; it stows fewer items in the closed loop); '
                          'score = DLO + confidence_weight x confidence - sweep_cost_m for a '
                          'sweep (forest_model.planning.Objective)', _one_of(*DLO_SOURCES)),
        'confidence_weight': Spec(0.02, 'meters of DLO traded for a confidence of 1',
                                  _finite_non_negative),
        'sweep_cost_m': Spec(0.0, "meters subtracted from a sweep candidate's score",
                             _finite_non_negative),
        'deadline_s': Spec(5.0, 'deadline of every PredictStow call, from the stow being '
                           'complete; past it (or at once when the service is not available) '
                           'the stow gets a planner/choice with success=false and the reason',
                           _positive),
        'sync_timeout_s': Spec(5.0, 'drop a stow whose parts are incomplete after this long',
                               _positive),
        'choices_path': Spec('', "append every choice as one JSON line to this file ('' = off)",
                             read_only=True),
    },
    'replay': {
        'bag': Spec('', 'ARMBench-as-bag directory or .mcap file to replay', read_only=True),
        'rate': Spec(2.0, 'stow events per second', _positive),
        'wait_for_subscribers': Spec(1, 'wait until each pre-stow topic has this many '
                                     'subscribers (post-stow topics: one)',
                                     _int_range(0, 100), read_only=True),
        'wait_timeout_s': Spec(30.0, 'give up waiting for subscribers after this long',
                               _positive, read_only=True),
        'max_events': Spec(0, 'stop after this many events (0 = all)', _int_range(0, 10**9)),
        'include_post': Spec(True, 'also publish the post-stow topics'),
    },
}


def declare_parameters(node, table: str) -> None:
    """Declare every parameter of the table on node; raise ValueError on invalid values."""
    for name, spec in PARAMETERS[table].items():
        node.declare_parameter(name, spec.default, ParameterDescriptor(
            description=spec.description, read_only=spec.read_only))
        error = validate_parameter(table, name, node.get_parameter(name).value)
        if error:
            raise ValueError(f'parameter {name}: {error}')


def validate_parameter(table: str, name: str, value) -> str | None:
    """Return an error text naming the parameter, or None when value is acceptable."""
    spec = PARAMETERS[table].get(name)
    if spec is None:
        return None
    if type(value) is not type(spec.default) and not (
            isinstance(spec.default, float) and isinstance(value, int)):
        return f'{name}: expected {type(spec.default).__name__}, got {value!r}'
    error = spec.check(value)
    return f'{name}: {error}' if error else None


def model_paths(node) -> tuple[str, str | None]:
    """The world-model and DLO checkpoint paths of a foresight node ('' = shipped)."""
    model = node.get_parameter('model_path').value or str(default_world_model_path())
    dlo = node.get_parameter('dlo_model_path').value
    if dlo == 'off':
        return model, None
    if not dlo:
        dlo = str(default_dlo_path()) if default_dlo_path().is_file() else None
    return model, dlo
