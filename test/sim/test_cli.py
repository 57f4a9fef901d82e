# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""`forest sim`: bag and ARMBench folder written, bad arguments rejected."""

from forest_model.bag import bag_info
from forest_model.cli import main


def test_forest_sim_writes_bag_and_armbench(tmp_path, capsys):
    rc = main(['sim', '--events', '5', '--out', str(tmp_path / 'b'), '--seed', '1',
               '--height', '32', '--armbench-dir', str(tmp_path / 'ab'), '--no-progress'])
    assert rc == 0
    assert bag_info(tmp_path / 'b').events == 5
    assert (tmp_path / 'b' / 'metadata.yaml').exists()
    assert len(list((tmp_path / 'ab' / 'Stows').iterdir())) == 5
    assert 'phenomena:' in capsys.readouterr().out
    assert main(['sim', '--events', '0', '--out', str(tmp_path / 'c')]) == 1
    assert main(['sim', '--events', '2', '--out', str(tmp_path / 'b')]) == 1


def test_large_seeds_give_valid_ros_stamps():
    """Seeds of the documented large sets (4000, 5000, ...) must give int32 seconds."""
    from forest_model.sim import SimConfig, generate_events
    for seed in (4000, 5000, 99_999):
        event = next(generate_events(1, seed, config=SimConfig(height_px=32), progress=False))
        assert 0 < event.stamp_ns // 1_000_000_000 < 2**31 - 30 * 86_400
