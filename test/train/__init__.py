# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Tests of forest_model.train."""
