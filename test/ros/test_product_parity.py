# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""The product protocol of `forest eval` predicts what foresight_node publishes: the same stows
of a sample bag, replayed through the node over real DDS and scored by forest eval's product
predictor (the item read from the induct image, the checkpoint's sampling, the same seed),
give the same predicted masks."""

import os
import signal

import numpy as np

from forest_model.bag import iter_events
from forest_model.evaluation.predictors import forest_predictor
from forest_model.evaluation.run import PROTOCOL_ITEMS
from forest_model.launch import NodeProcess, local_ros_env
from forest_model.online.engine import slots_to_image
from forest_model.stage1.build import Stage1Config
from forest_model.stage1.cache import SampleCache
from forest_model.stage1.dataset import build_dataset
from forest_model.world.model import WorldModel
from forest_ros import convert

from .collector import Collector

EVENTS = 10
#: Tolerance: the two paths run the same code on the same inputs, but in two processes whose
#: float kernels may be composed differently (threads); a keep-in-place threshold met by a
#: hair in one of them can then change one slot. So: the label images agree on at least
#: this fraction of pixels in every stow but one, and on all of them in most stows.
PIXEL_AGREEMENT = 0.98


def test_node_and_eval_product_predict_the_same_masks(ros_context, world_checkpoint,
                                                      sample_test_bag, tmp_path):
    env = local_ros_env(domain_id=int(os.environ['ROS_DOMAIN_ID']), log_dir=tmp_path / 'log')
    events = [e for _, e in zip(range(EVENTS), iter_events(sample_test_bag))]
    collector = Collector(ros_context)
    # The node's defaults: the checkpoint's sampling config (steps, samples, seed).
    foresight = NodeProcess('foresight_node', {'model_path': str(world_checkpoint),
                                               'status_period_s': 0.5},
                            env=env, log_path=tmp_path / 'foresight.log')
    replay = None
    try:
        assert foresight.wait_for_log('ready', timeout=120), foresight.output()
        assert collector.wait_for_publishers(('forest/foresight',), timeout=60)
        replay = NodeProcess('bag_replay', {'bag': str(sample_test_bag), 'rate': 4.0,
                                            'max_events': EVENTS},
                             env=env, log_path=tmp_path / 'replay.log')
        m = collector.messages
        assert collector.spin_until(lambda: len(m['forest/foresight']) >= EVENTS,
                                    timeout=240), foresight.output()[-3000:]
        assert replay.wait(timeout=30) == 0, replay.output()
    finally:
        if replay is not None:
            replay.stop()
        foresight_rc = foresight.stop(signal.SIGINT)
        collector.close()
    assert foresight_rc == 0, foresight.output()[-3000:]
    published = {r.stow_id: r for r in m['forest/foresight'] if r.success}

    # forest eval's product predictor on the same stows, from stage 1 of the same bag.
    # at the precision forest eval and the node resolve (precision: auto; bf16 autocast where
    # the CPU has AVX512-BF16 or AMX): an fp32 model differs from a bf16 node by a few pixels
    model = WorldModel.load(world_checkpoint, precision='auto')
    build_dataset([sample_test_bag], tmp_path / 'cache', Stage1Config(resolution=model.resolution))
    samples = {s.stow_id: s for s in SampleCache(tmp_path / 'cache')}
    shared = [e for e in events if e.stow_id in samples and e.stow_id in published]
    assert len(shared) >= EVENTS - 3, (sorted(samples)[:EVENTS], sorted(published))
    predict = forest_predictor(model, model.sampling, item=PROTOCOL_ITEMS['product'],
                               as_node=True)
    preds = predict([(samples[e.stow_id].pre_slots, samples[e.stow_id].pre_rgb,
                      samples[e.stow_id]) for e in shared])
    agreement = []
    for event, slots in zip(shared, preds):
        result = published[event.stow_id]
        node_labels = convert.image_to_array(result.label_image, field='label_image',
                                             encodings=('mono16',))
        h, w = event.pre_rgb.shape[:2]
        eval_labels, _, _ = slots_to_image(slots, slots.astype(np.float32), h, w)
        assert node_labels.shape == eval_labels.shape
        agreement.append(float(np.mean(node_labels == eval_labels)))
    agreement = np.array(agreement)
    assert (agreement >= PIXEL_AGREEMENT).sum() >= len(shared) - 1, agreement
    assert (agreement == 1.0).mean() >= 0.5, agreement
