# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""DDP on 2 gloo processes makes one synchronized training step."""

import os
import socket

import torch
import torch.multiprocessing as mp

from forest_model.train import distributed
from forest_model.train.data import encode_samples
from forest_model.train.recipes import Recipe, WorldRecipe
from forest_model.train.world_train import train_world
from forest_model.world.vae import MaskVAE

from .train_fixtures import make_samples


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


def _step(config, world_size: int, dist_info, out_path: str) -> None:
    torch.set_num_threads(1)
    torch.manual_seed(0)
    vae = MaskVAE(config.vae)
    stows = encode_samples(vae, make_samples(6))
    recipe = Recipe('tiny', config, world=WorldRecipe(iters=1, batch_size=4 * world_size,
                                                      eval_every=0))
    res = train_world(stows, [], recipe, vae, progress=False, dist=dist_info)
    flat = torch.cat([p.detach().flatten() for p in res.ema.parameters()])
    torch.save(flat, out_path)


def _worker(rank: int, world_size: int, port: int, config, tmp: str) -> None:
    os.environ.update(MASTER_ADDR='127.0.0.1', MASTER_PORT=str(port), RANK=str(rank),
                      WORLD_SIZE=str(world_size), LOCAL_RANK=str(rank))
    info = distributed.setup('cpu')
    try:
        assert info.world_size == world_size and info.rank == rank
        _step(config, world_size, info, os.path.join(tmp, f'rank{rank}.pt'))
    finally:
        distributed.cleanup(info)


def test_ddp_two_gloo_processes_one_synchronized_step(tiny_config, tmp_path):
    mp.spawn(_worker, args=(2, _free_port(), tiny_config, str(tmp_path)), nprocs=2, join=True)
    r0 = torch.load(tmp_path / 'rank0.pt', weights_only=True)
    r1 = torch.load(tmp_path / 'rank1.pt', weights_only=True)
    # gradients were all-reduced: both ranks take the same step (a gloo all-reduce of two
    # ranks gives both the same sum; the tolerance only guards the last bit of the update)
    torch.testing.assert_close(r0, r1, atol=1e-7, rtol=0)
    # a lone process on rank 0's data alone takes another step: its parameters differ by
    # about one Adam step (lr 5e-4 / 100 warm-up steps, about 5e-6), far beyond that tolerance
    _step(tiny_config, 1, distributed.DistInfo(), str(tmp_path / 'alone.pt'))
    alone = torch.load(tmp_path / 'alone.pt', weights_only=True)
    assert float((alone - r0).abs().max()) > 1e-6


def test_a_time_budget_sets_the_steps_at_the_end_of_the_warm_up(tiny_config, tmp_path):
    """WorldRecipe.seconds: the rate over the warm-up decides how many steps fit (at most
    iters). A budget already spent by then leaves one step after the warm-up; a budget no
    run reaches leaves iters as it is."""
    torch.manual_seed(0)
    vae = MaskVAE(tiny_config.vae)
    stows = encode_samples(vae, make_samples(6))
    spent = Recipe('tiny', tiny_config, world=WorldRecipe(iters=10_000, batch_size=4,
                                                          warmup=3, eval_every=0, seconds=1e-9))
    res = train_world(stows, [], spent, vae, progress=False, out=str(tmp_path / 'w.pt'))
    assert res.step == 4 and res.loss_history[-1][0] == 3
    assert torch.load(tmp_path / 'w.pt', weights_only=True)['step'] == 4
    ample = spent.with_('world', iters=6, seconds=1e9)
    assert train_world(stows, [], ample, vae, progress=False).step == 6
