# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Checkpoint files: plain dicts of tensors and builtins, loadable with weights_only=True."""

from __future__ import annotations

import os
from pathlib import Path
import pickle
from typing import Any
import zipfile

import torch

from forest_model.errors import CheckpointError

__all__ = ['FORMAT_DLO', 'FORMAT_PLACEMENT', 'FORMAT_VAE', 'FORMAT_WORLD', 'VERSION',
           'float_state', 'half_state', 'load_checkpoint', 'save_checkpoint']

FORMAT_VAE = 'forest-vae'
FORMAT_WORLD = 'forest-world'
FORMAT_DLO = 'forest-dlo'
#: the learned placement prior alone (`forest train --stage placement`); world checkpoints
#: with WorldConfig.learned_prior carry the same entry under 'placement'.
FORMAT_PLACEMENT = 'forest-placement'
#: how DLO checkpoints were marked before they shared this module ({'kind': ...}).
_LEGACY_DLO_KIND = 'forest_dlo'
#: 2: the model config holds architecture only; world checkpoints carry 'sampling' (and
#: 'recipe', the training recipe) beside it. Version 1 still loads (_from_v1).
VERSION = 2


def save_checkpoint(data: dict[str, Any], path: str | os.PathLike) -> None:
    """Write atomically (temporary file, then rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + '.tmp')
    torch.save(data, tmp)
    os.replace(tmp, path)


def load_checkpoint(path: str | os.PathLike, fmt: str | tuple[str, ...],
                    required: tuple[str, ...] = (),
                    map_location: str | torch.device = 'cpu') -> dict[str, Any]:
    """Load and validate a checkpoint of format fmt (world, VAE or DLO); CheckpointError on
    any defect, naming the file and what is wrong.

    :param fmt: the format expected, or a tuple of those accepted (e.g. a mask VAE is read
        from a VAE checkpoint or from a world checkpoint, which carries its VAE).
    """
    formats = (fmt,) if isinstance(fmt, str) else tuple(fmt)
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f'checkpoint: no such file {str(path)!r}')
    try:
        data = torch.load(path, map_location=map_location, weights_only=True)
    except (RuntimeError, EOFError, OSError, ValueError, pickle.UnpicklingError,
            zipfile.BadZipFile) as exc:
        raise CheckpointError(f'checkpoint: {str(path)!r} is truncated or not a torch '
                              f'checkpoint ({exc})') from exc
    if FORMAT_DLO in formats and isinstance(data, dict) and 'format' not in data \
            and data.get('kind') == _LEGACY_DLO_KIND:
        data = {**data, 'format': FORMAT_DLO, 'version': 1}
    if not isinstance(data, dict) or data.get('format') not in formats:
        got = data.get('format') if isinstance(data, dict) else type(data).__name__
        expected = repr(formats[0]) if len(formats) == 1 else f'one of {list(formats)}'
        raise CheckpointError(f'checkpoint: {str(path)!r} has format {got!r}, expected '
                              f'{expected}')
    if data.get('version') not in (1, VERSION):
        raise CheckpointError(f'checkpoint: {str(path)!r} has version {data.get("version")!r}, '
                              f'expected 1 or {VERSION}')
    missing = [k for k in ('config', *required) if k not in data]
    if missing:
        raise CheckpointError(f'checkpoint: {str(path)!r} lacks {missing}')
    if data['version'] == 1:
        data = _from_v1(data, data['format'])
    return data


def _from_v1(data: dict[str, Any], fmt: str) -> dict[str, Any]:
    """A version-1 checkpoint as version 2: its config's sampling fields become 'sampling'
    (steps and samples as version 1's predict defaulted: 50 and 1); WorldConfig.from_dict
    drops its training fields."""
    data = dict(data, version=VERSION)
    cfg = data['config']
    if fmt == FORMAT_WORLD and 'sampling' not in data:
        direct = float(cfg.get('sample_strength', 1.0))
        sweep = cfg.get('sweep_strength')
        data['sampling'] = {'steps': 50, 'samples': 1, 'seed': 0,
                            'direct_strength': direct,
                            'sweep_strength': direct if sweep is None else float(sweep),
                            'prior_decode': bool(cfg.get('prior_decode', True)),
                            'snap_iou': float(cfg.get('snap_iou', 0.0))}
        data.setdefault('recipe', None)
    return data


def half_state(state: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """Floating tensors to float16 (for the shipped file); others unchanged."""
    return {k: (v.half() if v.is_floating_point() else v) for k, v in state.items()}


def float_state(state: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """Floating tensors to float32 (the shipped file's float16 weights, to load or train);
    others unchanged."""
    return {k: (v.float() if v.is_floating_point() else v) for k, v in state.items()}
