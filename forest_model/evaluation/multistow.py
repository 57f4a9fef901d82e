# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Multi-stow reasoning (section 4.3, appendix D): chains, rollout vs teacher forcing.

Chains follow Sample.chain_prev (stage 1 links stows by bin id and timestamp); a stow whose
predecessor is not in the evaluated set starts a new chain, so a stage-1 rejection splits one.

Re-slotting: stage 1 orders the slots of each event by its own pre-stow labels, so slot k of
step t's post state is not slot k of step t+1's pre state. Step t's ground-truth post masks and
step t+1's ground-truth pre masks show the same physical bin state, so a Hungarian assignment
on their mask IoU recovers the permutation (ground-truth identity within a chain, measurement
only); the same permutation is applied to the prediction to form the rolled-out pre state.
A pre item of step t+1 without a counterpart gets an empty predicted mask.

RGB synthesis: the canonical induct texture (Sample.induct_rgb, aligned with Sample.item) is
warped onto the predicted new-item mask by the inverse of stage 1's canonical transform of that
mask (centroid and principal axis) and pasted over the previous RGB inside the mask; mask
pixels the warped texture does not cover take the texture's mean colour.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import cv2
import numpy as np
from scipy.optimize import linear_sum_assignment
from tqdm import tqdm

from forest_model.evaluation.predictors import Predictor
from forest_model.geometry import iou_matrix, n_iou
from forest_model.stage1.canonical import canonical_affine
from forest_model.stage1.sample import Sample

__all__ = ['MODES', 'build_chains', 'reslot', 'rollout_chains', 'run_multistow',
           'synthesize_rgb']

#: teacher: ground-truth pre state each step; rollout: predicted masks and synthesized RGB
#: fed forward; rollout_real_rgb: predicted masks fed forward, real pre RGB.
MODES = ('teacher', 'rollout', 'rollout_real_rgb')


def build_chains(samples: Sequence[Sample], min_length: int = 1) -> list[list[Sample]]:
    """Chains of stows into one bin in time order, linked by chain_prev."""
    by_id = {s.stow_id: s for s in samples}
    successor = {s.chain_prev: s for s in samples if s.chain_prev in by_id}
    chains = []
    for s in sorted(samples, key=lambda s: (s.bin_id, s.stamp_ns)):
        if s.chain_prev in by_id:
            continue
        chain = [s]
        while chain[-1].stow_id in successor:
            chain.append(successor[chain[-1].stow_id])
        if len(chain) >= min_length:
            chains.append(chain)
    return chains


def reslot(prev_post_gt: np.ndarray, next_pre_gt: np.ndarray) -> np.ndarray:
    """For each slot of the next pre state, the index of its slot in the previous post (-1)."""
    perm = np.full(next_pre_gt.shape[0], -1, dtype=np.int64)
    if next_pre_gt.shape[0] < 2 or prev_post_gt.shape[0] < 1:
        return perm
    overlap = iou_matrix(next_pre_gt[1:], prev_post_gt)  # (S_next - 1, S_prev)
    rows, cols = linear_sum_assignment(-overlap)
    ok = overlap[rows, cols] > 0
    perm[rows[ok] + 1] = cols[ok]
    return perm


def _apply(pred_post: np.ndarray, perm: np.ndarray) -> np.ndarray:
    out = np.zeros((perm.shape[0], *pred_post.shape[1:]), dtype=bool)
    for k, j in enumerate(perm):
        if k > 0 and j >= 0:
            out[k] = pred_post[j]
    return out


def synthesize_rgb(prev_rgb: np.ndarray, item_mask: np.ndarray, induct_rgb: np.ndarray
                   ) -> np.ndarray:
    """Paste the canonical induct texture into ``item_mask`` on ``prev_rgb``: (R, R, 3) uint8.

    :param prev_rgb: (R, R, 3) uint8 previous (real or synthesized) RGB.
    :param item_mask: (R, R) bool predicted new-item mask in the bin.
    :param induct_rgb: (R, R, 3) uint8 canonical induct texture (Sample.induct_rgb).
    """
    out = prev_rgb.copy()
    if not item_mask.any():
        return out
    r = item_mask.shape[0]
    to_bin = cv2.invertAffineTransform(canonical_affine(item_mask, r))  # canvas -> bin
    texture = cv2.warpAffine(induct_rgb, to_bin, (r, r), flags=cv2.INTER_LINEAR,
                             borderValue=0)  # (R, R, 3)
    covered = cv2.warpAffine((induct_rgb.any(axis=2)).astype(np.uint8), to_bin, (r, r),
                             flags=cv2.INTER_NEAREST, borderValue=0).astype(bool)  # (R, R)
    tex_pixels = induct_rgb[induct_rgb.any(axis=2)]
    mean = tex_pixels.mean(axis=0) if len(tex_pixels) else np.array([128.0, 128.0, 128.0])
    out[item_mask] = np.round(mean).astype(np.uint8)
    both = item_mask & covered
    out[both] = texture[both]
    return out


def rollout_chains(chains: Sequence[Sequence[Sample]], predict: Predictor, mode: str,
                   teacher: Mapping[str, np.ndarray] | None = None,
                   trace: list | None = None) -> list[list[float]]:
    """N-IoU per step of every chain under ``mode`` (one of MODES); step t of all chains is
    predicted in one batch.

    :param teacher: stow_id -> single-step prediction from the ground-truth pre state, reused
        for teacher forcing and for every chain's first step.
    :param trace: if given, (chain index, step, pre RGB fed, predicted post slots) is
        appended for every prediction (the multi-step figures).
    """
    if mode not in MODES:
        raise ValueError(f'mode: expected one of {MODES}, got {mode!r}')
    scores: list[list[float]] = [[] for _ in chains]
    prev_pred: list = [None] * len(chains)
    prev_rgb: list = [None] * len(chains)
    for t in range(max((len(c) for c in chains), default=0)):
        live = [i for i, c in enumerate(chains) if len(c) > t]
        requests, known = [], {}
        for i in live:
            s = chains[i][t]
            if mode == 'teacher' or t == 0:
                pre, rgb = s.pre_slots, s.pre_rgb
                if teacher is not None and s.stow_id in teacher:
                    known[i] = teacher[s.stow_id]
            else:
                prev = chains[i][t - 1]
                pre = _apply(prev_pred[i], reslot(prev.post_slots, s.pre_slots))
                rgb = (synthesize_rgb(prev_rgb[i], prev_pred[i][0], prev.induct_rgb)
                       if mode == 'rollout' else s.pre_rgb)
            prev_rgb[i] = rgb
            if i not in known:
                requests.append((i, (pre, rgb, s)))
        fresh = predict([r for _, r in requests]) if requests else []
        known.update({i: p for (i, _), p in zip(requests, fresh)})
        for i in live:
            prev_pred[i] = known[i]
            scores[i].append(n_iou(known[i], chains[i][t].post_slots))
            if trace is not None:
                trace.append((i, t, prev_rgb[i], known[i]))
    return scores


def run_multistow(chains: Sequence[Sequence[Sample]], predictors: Mapping[str, Predictor],
                  *, modes: Sequence[str] | Mapping[str, Sequence[str]] = MODES,
                  teacher: Mapping[str, Mapping[str, np.ndarray]] | None = None,
                  progress: bool = True) -> dict:
    """Per-step N-IoU for every predictor and mode.

    :param modes: the modes to run, for all predictors or per predictor name.
    :param teacher: optional method -> stow_id -> single-step prediction already computed
        from the ground-truth pre state.
    :returns: {'chains': n, 'length_counts': {length: n},
        'steps': [{'step', 'count', method: {mode: mean N-IoU}}]}.
    """
    per: dict[str, dict[str, dict[int, list[float]]]] = {}
    chosen = {n: list(modes[n] if isinstance(modes, Mapping) else modes) for n in predictors}
    jobs = [(name, mode) for name in predictors for mode in chosen[name]]
    for name, mode in tqdm(jobs, desc='multi-stow', unit='run', disable=not progress):
        cache = None if teacher is None else teacher.get(name)
        steps = per.setdefault(name, {}).setdefault(mode, {})
        for chain_scores in rollout_chains(chains, predictors[name], mode, cache):
            for t, v in enumerate(chain_scores):
                steps.setdefault(t + 1, []).append(v)
    n_steps = max((len(c) for c in chains), default=0)
    table = []
    for t in range(1, n_steps + 1):
        row: dict = {'step': t, 'count': sum(1 for c in chains if len(c) >= t)}
        for name in predictors:
            row[name] = {m: float(np.mean(per[name][m][t])) for m in chosen[name]}
        table.append(row)
    lengths: dict[int, int] = {}
    for c in chains:
        lengths[len(c)] = lengths.get(len(c), 0) + 1
    return {'chains': len(chains), 'length_counts': lengths, 'steps': table}
