# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Test session set-up: DDS on loopback only, a random ROS domain per session."""

import os
import random
import tempfile

# Must be set before rclpy initializes anywhere in this process (and is inherited by every
# node process a test starts).
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('ROS_DOMAIN_ID', str(random.SystemRandom().randint(1, 101)))
os.environ.setdefault('ROS_LOG_DIR', tempfile.mkdtemp(prefix='forest-ros-log-'))
