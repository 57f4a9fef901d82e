# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Test session set-up: DDS on loopback only, a random ROS domain per session."""

import os
from pathlib import Path
import random
import tempfile

import pytest

REPO = Path(__file__).resolve().parents[1]

# Set before rclpy initializes anywhere in this process; inherited by every node process a test
# starts.
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ['ROS_DOMAIN_ID'] = str(random.SystemRandom().randint(1, 101))
os.environ.setdefault('ROS_LOG_DIR', tempfile.mkdtemp(prefix='forest-ros-log-'))
os.environ.setdefault('FASTRTPS_DEFAULT_PROFILES_FILE',
                      str(REPO / 'config' / 'fastdds_discovery.xml'))


@pytest.fixture(scope='session')
def test_seed() -> int:
    """The global seed of the numerics-sensitive tests (training, sampling): FOREST_TEST_SEED,
    default 0. `.ci/run` reruns them under other seeds and kernel sets; a test that holds only
    for one seed tests the seed, not the code."""
    return int(os.environ.get('FOREST_TEST_SEED', '0'))


@pytest.fixture
def ros_context():
    """An initialized rclpy context of this test alone, shut down afterwards."""
    import rclpy
    from rclpy.context import Context

    context = Context()
    rclpy.init(context=context)
    try:
        yield context
    finally:
        rclpy.try_shutdown(context=context)


@pytest.fixture(scope='session')
def world_checkpoint():
    """The shipped world-model checkpoint (FOREST_TEST_CHECKPOINT overrides, for development)."""
    from forest_model.checkpoints import default_world_model_path

    path = Path(os.environ.get('FOREST_TEST_CHECKPOINT') or default_world_model_path())
    assert path.is_file(), f'shipped checkpoint missing: {path}'
    return path


@pytest.fixture(scope='session')
def sample_test_bag():
    path = REPO / 'bags' / 'sample_test'
    assert path.exists(), f'sample bag missing: {path}'
    return path
