# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Slot priors: what each post-stow slot would look like if nothing moved.

Pre-existing slot k: its pre-stow mask. New item (slot 0): the copy-paste+gravity placement
of the canonical item in the placement box, or, for a model with WorldConfig.learned_prior,
where the learned placement prior puts it (world/placement.py, computed from the same
inputs). All are inputs the paper's model also has (pre state, item mask, intent); handing
them to each noisy slot token as a latent lets the DiT learn the residual physics instead of
rediscovering where a box is on our CPU budget.
"""

from __future__ import annotations

import numpy as np

from forest_model.geometry import copy_paste_gravity

__all__ = ['new_item_prior']


def new_item_prior(pre_slots: np.ndarray, item: np.ndarray, intent: np.ndarray) -> np.ndarray:
    """(R, R) bool: the canonical item pasted into the placement box and dropped."""
    return copy_paste_gravity(pre_slots, item, intent)[0]
