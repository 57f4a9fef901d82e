# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""The world stage's loop in its parts: setup and steps compose to train_world, the time
budget's arithmetic, keep_best's choice."""

import pytest
import torch

from forest_model.train.data import encode_samples
from forest_model.train.recipes import Recipe, WorldRecipe
from forest_model.train.world_train import (
    HeldOut,
    setup_training,
    steps_in_budget,
    train_step,
    train_world,
)
from forest_model.world.precision import resolve_precision
from forest_model.world.vae import MaskVAE

from .train_fixtures import make_samples


@pytest.fixture(scope='module')
def tiny_run(tiny_config):
    torch.manual_seed(0)
    vae = MaskVAE(tiny_config.vae)
    samples = make_samples(10)
    rec = Recipe(name='tiny', model=tiny_config,
                 world=WorldRecipe(iters=4, batch_size=4, warmup=2, eval_every=0))
    return rec, vae, samples, encode_samples(vae, samples[:8])


def test_setup_and_steps_are_what_train_world_runs(tiny_run, tmp_path):
    rec, vae, _, stows = tiny_run
    res = train_world(stows, [], rec, vae, out=tmp_path / 'w.pt', progress=False)
    run = setup_training(rec, seed=rec.seed)
    losses = [float(train_step(run, stows, step, rec).detach())
              for step in range(rec.world.iters)]
    # exact: the same train_step on the same batches, seed and process as train_world's loop
    assert [loss for step, loss in res.loss_history] == [losses[0], losses[-1]]
    saved = torch.load(tmp_path / 'w.pt', weights_only=True)
    for name in ('model', 'ema'):
        state = getattr(run, name).state_dict()
        same = all(torch.equal(saved[name][k], state[k])  # exact: one identical computation
                   for k in state)                          # (the same steps, seed, process)
        assert same, name
    # the batch stream continues from a resumed run's step
    resumed = setup_training(rec.with_('world', iters=6), seed=rec.seed, resume=saved)
    assert resumed.start == 4 and resumed.iters == 6
    assert resumed.gen.initial_seed() == rec.seed * 1000 + 7919 * 4


def test_the_time_budget_fits_the_steps_the_rate_allows():
    # 10 steps of a fresh run in 2 s: 5 steps/s; 18 s left fit 90 more
    assert steps_in_budget(9, 0, 1000, 20.0, 2.0) == 100
    assert steps_in_budget(9, 0, 50, 20.0, 2.0) == 50            # at most iters
    assert steps_in_budget(9, 0, 1000, 1.0, 2.0) == 11           # over budget: one more step
    assert steps_in_budget(14, 10, 1000, 20.0, 1.0) == 15 + 95   # a resumed run's own rate


def test_keep_best_keeps_the_best_held_out_weights(tiny_run):
    rec, vae, samples, _ = tiny_run
    precision = resolve_precision('fp32')
    plain = HeldOut.of(rec, samples[8:], vae, None, precision)
    assert not plain.keep_best and plain.item == 'post'
    assert (plain.sampling.samples, plain.sampling.steps) == (1, rec.world.eval_steps)
    keep = HeldOut.of(rec.with_('world', keep_best=True), samples[8:], vae, None, precision)
    assert keep.keep_best and keep.item == 'induct' and keep.sampling == rec.sampling
    run = setup_training(rec, seed=0)
    keep.offer(0.5, 2, run.ema, None)
    keep.offer(0.4, 4, run.ema, None)
    keep.offer(0.5, 6, run.ema, None)                  # a tie keeps the earlier step
    assert keep.best[:2] == (0.5, 2)
    plain.offer(0.9, 2, run.ema, None)
    assert plain.best is None
