# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""forest_ros: thin rclpy nodes around forest_model."""
