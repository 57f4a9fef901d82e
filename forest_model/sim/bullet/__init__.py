# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""The bullet engine: a 3D stow cell on PyBullet, seen through perspective cameras."""
