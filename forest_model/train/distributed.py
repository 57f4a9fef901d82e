# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Multi-process training under torchrun (DDP): init from the environment, rank helpers."""

from __future__ import annotations

from dataclasses import dataclass
import os

import torch
import torch.distributed as dist

__all__ = ['DistInfo', 'cleanup', 'min_over_ranks', 'setup']


@dataclass(frozen=True)
class DistInfo:
    rank: int = 0
    world_size: int = 1
    local_rank: int = 0

    @property
    def enabled(self) -> bool:
        return self.world_size > 1

    @property
    def is_main(self) -> bool:
        return self.rank == 0


def setup(device: str) -> DistInfo:
    """init_process_group from torchrun's env (gloo on CPU, nccl on CUDA); no-op alone."""
    world = int(os.environ.get('WORLD_SIZE', '1'))
    if world <= 1:
        return DistInfo()
    if not dist.is_initialized():
        dist.init_process_group(backend='nccl' if device == 'cuda' else 'gloo')
    info = DistInfo(dist.get_rank(), dist.get_world_size(),
                    int(os.environ.get('LOCAL_RANK', '0')))
    if device == 'cuda':
        torch.cuda.set_device(info.local_rank)
    return info


def cleanup(info: DistInfo) -> None:
    if info.enabled and dist.is_initialized():
        dist.destroy_process_group()


def min_over_ranks(info: DistInfo, value: int, device: str | torch.device) -> int:
    """The smallest of every process's value (value itself alone): a decision all ranks of
    a DDP run must share."""
    if not info.enabled:
        return int(value)
    t = torch.tensor([int(value)], dtype=torch.int64, device=device)
    dist.all_reduce(t, op=dist.ReduceOp.MIN)
    return int(t.item())
