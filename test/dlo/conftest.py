# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""DLO tests share a 2-core machine: one torch thread, as the evaluation tests."""

from evaluation.conftest import _one_thread  # noqa: F401 - the autouse fixture
