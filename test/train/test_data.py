# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""The training/held-out split keeps every bin on one side."""

from dataclasses import replace

from forest_model.train.data import split_holdout

from .train_fixtures import make_samples


def test_split_holdout_holds_out_whole_bins():
    base = make_samples(60)
    # 20 bins of 3 consecutive stows, the layout of simulated chains
    samples = [replace(s, bin_id=f'bin-{i // 3}') for i, s in enumerate(base)]
    train, held = split_holdout(samples, 5, seed=0)
    assert len(train) + len(held) == 60
    assert {s.stow_id for s in train}.isdisjoint({s.stow_id for s in held})
    assert {s.bin_id for s in train}.isdisjoint({s.bin_id for s in held})
    assert len(held) == 6                                        # two whole bins reach 5
    assert split_holdout(samples, 5, seed=0)[1] == held          # seeded
    assert {s.bin_id for s in split_holdout(samples, 5, seed=1)[1]} != {s.bin_id for s in held}
    # never past 10 %, never more than asked for when it is 0
    assert len(split_holdout(samples, 1000, seed=0)[1]) == 6
    assert split_holdout(samples, 0, seed=0)[1] == []
    # one long chain: no bin fits in 10 %, so its latest stows are held out
    one_bin = [replace(s, bin_id='b', stamp_ns=100 - i) for i, s in enumerate(base)]
    train, held = split_holdout(one_bin, 5, seed=0)
    assert held == one_bin[:5] and train == one_bin[5:]
