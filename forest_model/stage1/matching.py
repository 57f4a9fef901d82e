# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Hungarian item matching with the stow priors of paper appendix C."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

from forest_model.errors import ConfigError, InvalidInputError
from forest_model.types import StowIntent

__all__ = [
    'MatchConfig',
    'MatchResult',
    'box_centres',
    'cost_matrix',
    'intent_centres',
    'match_items',
    'order_prior',
    'position_prior',
]


@dataclass(frozen=True)
class MatchConfig:
    """Weights of C = (1 - cos) + lambda_pos * Phi_pos + lambda_ord * Phi_ord.

    :param sigma_pos: spatial decay of Phi_pos = exp(-d / sigma), normalized bin units.

    Defaults: grid search on the simulator's training seeds (bench/bench_matching.py --tune).
    """

    lambda_pos: float = 0.2
    lambda_ord: float = 0.05
    sigma_pos: float = 0.1

    def __post_init__(self):
        if not (self.lambda_pos >= 0 and self.lambda_ord >= 0):
            raise ConfigError(f'MatchConfig: lambdas must be >= 0, got '
                              f'{self.lambda_pos}, {self.lambda_ord}')
        if not self.sigma_pos > 0:
            raise ConfigError(f'MatchConfig.sigma_pos: must be > 0, got {self.sigma_pos}')


@dataclass(frozen=True)
class MatchResult:
    """post_of_pre[i]: the post instance index of pre item i; new_post: the new item's."""

    post_of_pre: np.ndarray
    new_post: int
    cost: np.ndarray


def box_centres(boxes: np.ndarray) -> np.ndarray:
    """(N, 4) [x1, y1, x2, y2] -> (N, 2) centres."""
    return np.stack([(boxes[:, 0] + boxes[:, 2]) / 2, (boxes[:, 1] + boxes[:, 3]) / 2], axis=1)


def intent_centres(intent: StowIntent) -> np.ndarray:
    """(K, 2) centres of the placement box and, for a sweep, the sweep box."""
    boxes = [intent.placement_box]
    if intent.sweep_box is not None:
        boxes.append(intent.sweep_box)
    return box_centres(np.asarray(boxes, dtype=np.float64))


def position_prior(post_centres: np.ndarray, intent: StowIntent, sigma: float) -> np.ndarray:
    """Phi_pos per post instance (N_post,): exp(-min distance to intent centres / sigma)."""
    targets = intent_centres(intent)  # (K, 2)
    d = np.linalg.norm(post_centres[:, None, :] - targets[None, :, :], axis=2).min(axis=1)
    return np.exp(-d / sigma)


def _normalized_ranks(x: np.ndarray) -> np.ndarray:
    ranks = np.empty(x.shape[0])
    ranks[np.argsort(x, kind='stable')] = np.arange(x.shape[0])
    return ranks / max(x.shape[0] - 1, 1)


def order_prior(pre_x: np.ndarray, post_x: np.ndarray) -> np.ndarray:
    """Phi_ord (N_pre, N_post): |normalized left-to-right rank difference|; 0 if N_pre == 1."""
    if pre_x.shape[0] <= 1:
        return np.zeros((pre_x.shape[0], post_x.shape[0]))
    return np.abs(_normalized_ranks(pre_x)[:, None] - _normalized_ranks(post_x)[None, :])


def cost_matrix(pre_emb: np.ndarray, post_emb: np.ndarray, pre_centres: np.ndarray,
                post_centres: np.ndarray, intent: StowIntent, config: MatchConfig) -> np.ndarray:
    """The appendix C cost C_ij (N_pre, N_post) from L2-normalized embeddings and centres."""
    cos = pre_emb.astype(np.float64) @ post_emb.astype(np.float64).T  # (N_pre, N_post)
    cost = 1.0 - cos
    if config.lambda_pos:
        cost = cost + config.lambda_pos * position_prior(post_centres, intent,
                                                         config.sigma_pos)[None, :]
    if config.lambda_ord:
        cost = cost + config.lambda_ord * order_prior(pre_centres[:, 0], post_centres[:, 0])
    return cost


def match_items(pre_emb: np.ndarray, post_emb: np.ndarray, pre_centres: np.ndarray,
                post_centres: np.ndarray, intent: StowIntent,
                config: MatchConfig = MatchConfig()) -> MatchResult:
    """Assign every pre item a distinct post instance; the one left over is the new item.

    :raises InvalidInputError: unless N_post == N_pre + 1.
    """
    n_pre, n_post = pre_emb.shape[0], post_emb.shape[0]
    if n_post != n_pre + 1:
        raise InvalidInputError(f'match_items: need N_post == N_pre + 1, got N_pre={n_pre}, '
                                f'N_post={n_post}')
    cost = cost_matrix(pre_emb, post_emb, pre_centres, post_centres, intent, config)
    rows, cols = linear_sum_assignment(cost)
    post_of_pre = np.empty(n_pre, dtype=np.int64)
    post_of_pre[rows] = cols
    new_post = int(np.setdiff1d(np.arange(n_post), cols)[0])
    return MatchResult(post_of_pre=post_of_pre, new_post=new_post, cost=cost)
