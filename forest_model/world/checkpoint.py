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

__all__ = ['FORMAT_VAE', 'FORMAT_WORLD', 'VERSION', 'half_state', 'load_checkpoint',
           'save_checkpoint']

FORMAT_VAE = 'forest-vae'
FORMAT_WORLD = 'forest-world'
VERSION = 1


def save_checkpoint(data: dict[str, Any], path: str | os.PathLike) -> None:
    """Write atomically (temporary file, then rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + '.tmp')
    torch.save(data, tmp)
    os.replace(tmp, path)


def load_checkpoint(path: str | os.PathLike, fmt: str, required: tuple[str, ...] = (),
                    map_location='cpu') -> dict[str, Any]:
    """Load and validate a checkpoint of format fmt; CheckpointError on any defect."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f'checkpoint: no such file {str(path)!r}')
    try:
        data = torch.load(path, map_location=map_location, weights_only=True)
    except (RuntimeError, EOFError, OSError, ValueError, pickle.UnpicklingError,
            zipfile.BadZipFile) as exc:
        raise CheckpointError(f'checkpoint: {str(path)!r} is truncated or not a torch '
                              f'checkpoint ({exc})') from exc
    if not isinstance(data, dict) or data.get('format') != fmt:
        got = data.get('format') if isinstance(data, dict) else type(data).__name__
        raise CheckpointError(f'checkpoint: {str(path)!r} has format {got!r}, expected {fmt!r}')
    if data.get('version') != VERSION:
        raise CheckpointError(f'checkpoint: {str(path)!r} has version {data.get("version")!r}, '
                              f'expected {VERSION}')
    missing = [k for k in ('config', *required) if k not in data]
    if missing:
        raise CheckpointError(f'checkpoint: {str(path)!r} lacks {missing}')
    return data


def half_state(state: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """Floating tensors to float16 (for the shipped file); others unchanged."""
    return {k: (v.half() if v.is_floating_point() else v) for k, v in state.items()}
