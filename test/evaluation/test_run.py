# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""`forest eval`'s workflow (evaluation/run.py) with a real (tiny, untrained) checkpoint."""

from pathlib import Path

import numpy as np

from forest_model.evaluation.predictors import forest_predictor
from forest_model.evaluation.run import EvalConfig, evaluate, product_sampling
from forest_model.evaluation.runner import score_events
from forest_model.evaluation.samples import stage1_samples
from forest_model.stage1.build import Stage1Config
from forest_model.world.model import WorldModel

SAMPLE_CHAINS = Path(__file__).resolve().parents[2] / 'bags' / 'sample_chains'


def test_each_events_confidence_is_that_of_its_own_single_stow_prediction(tiny_checkpoint,
                                                                        tmp_path):
    """The multi-stow rollouts predict the same stow ids again from predicted pre states;
    metrics.json's per-event confidence must stay the one of the prediction its N-IoU
    scores (before, the rollouts overwrote most of them)."""
    ckpt = tiny_checkpoint
    settings = {'steps': 2, 'samples': 2}
    got = evaluate(EvalConfig(bags=(str(SAMPLE_CHAINS),), out=tmp_path / 'e',
                              checkpoint=str(ckpt), protocol='product', sampling=settings,
                              use_dlo=False, qualitative=0, max_events=24))
    assert got['multistow'] is not None and got['multistow']['steps']
    loaded = WorldModel.load(ckpt, precision='auto')   # as evaluate loads it
    chosen = stage1_samples([str(SAMPLE_CHAINS)], tmp_path / 'e' / 'cache',
                            Stage1Config(resolution=loaded.resolution),
                            max_slots=loaded.max_slots, max_events=24)
    alone: dict[str, float] = {}
    predict = forest_predictor(loaded, product_sampling(loaded, settings), item='induct',
                               as_node=True, confidences=alone)
    score_events(chosen.samples, {'forest': predict}, progress=False)   # as evaluate batches
    rows = got['per_event']
    assert len(rows) == len(alone) > 10
    for row in rows:
        assert np.isclose(row['confidence']['forest'], alone[row['stow_id']], atol=1e-6), \
            row['stow_id']
