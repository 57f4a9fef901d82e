# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Evaluation tests share a 2-core machine: one torch thread."""

import pytest
import torch


@pytest.fixture(autouse=True, scope='session')
def _one_thread():
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)
