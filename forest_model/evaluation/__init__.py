# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Evaluation (paper section 4, appendix D): baselines, IoU tables, DLO, multi-stow, reports."""
