# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""forest_model: the FOREST library (simulator, bags, stage 1, world model, evaluation).

Never imports rclpy: the model trains on machines with no ROS at all.
"""

__version__ = '0.1.0'

__all__ = ['__version__']
