# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Online foresight: one stow query in image space -> predicted masks, DLO, self-score.

What the foresight node does between decoding a message and publishing one, as plain numpy
and torch code that needs no ROS: prepares the stage-1 inputs from the pre-stow image and
label map, runs the world model for K candidate intents in one batch, brings the slot masks
back to the image size, applies the DLO predictor, and, when the real post-stow state
arrives, matches it to the pre-stow items and scores the prediction and the copy-paste +
gravity baseline.
"""

from __future__ import annotations

from collections.abc import Sequence
from contextlib import contextmanager
from dataclasses import dataclass
import os
from pathlib import Path
import re
import time

import cv2
import numpy as np
import torch
from torch.profiler import record_function

from forest_model.dlo import DloPredictor
from forest_model.errors import InvalidInputError
from forest_model.geometry import copy_paste_gravity, lo_from_masks, n_iou, o_iou
from forest_model.stage1.build import (
    Stage1Config,
    induct_px_per_m,
    match_post_to_pre,
    prepare_pre_state,
    read_station,
)
from forest_model.stage1.canonical import (
    INDUCT_THRESHOLD,
    check_item_fits,
    item_from_mask,
)
from forest_model.stage1.filtering import Rejection
from forest_model.types import ItemDimensions, ItemProps, StowIntent
from forest_model.world.model import WorldModel
from forest_model.world.sampling import SamplingConfig

__all__ = ['AUTO_ONE_THREAD_UP_TO', 'Foresight', 'ForesightEngine', 'SelfScore', 'StowQuery',
           'overlay_path', 'slots_to_image']

#: threads=0 (auto) runs a request of at most this many candidate samples (K x samples) on one
#: torch thread. In-process one and two threads tie at K = 1 (bench/bench_world.py); in the
#: node the second core then serves the executor and DDS, and PredictStow K = 1 at 50 steps
#: answers in 222 ms instead of 262 ms (bench/bench_ros.py --torch-threads 0 vs 2).
AUTO_ONE_THREAD_UP_TO = 1

#: Overlay file names keep at most this many characters of the (sanitized) stow_id.
OVERLAY_ID_CHARS = 64
_UNSAFE = re.compile(r'[^A-Za-z0-9._-]')

#: Colours (RGB) of the overlay: new item, then pre-existing items cycling.
_NEW_COLOUR = (0, 255, 0)
_PALETTE = np.array([(230, 25, 75), (255, 225, 25), (0, 130, 200), (245, 130, 48),
                     (145, 30, 180), (70, 240, 240), (240, 50, 230), (210, 245, 60),
                     (250, 190, 212), (0, 128, 128), (220, 190, 255), (170, 110, 40)],
                    dtype=np.uint8)


@dataclass
class StowQuery:
    """What is known before a stow, in image space.

    :param pre_labels: (H, W) label map of the pre-stow items (0 = background); slot k >= 1
        of every prediction is the item with the k-th smallest label id.
    :param item_mask: optional (h, w) bool silhouette of the item at the induct image scale;
        when None the item is read from the induct station (stage1.build.read_station):
        ``side_rgb``, the side camera's view of the face the bin will see, where the cell has
        one; else ``induct_rgb`` (the top view), with ``dimensions`` where the catalogue has
        them.
    """

    stow_id: str
    pre_rgb: np.ndarray
    pre_labels: np.ndarray
    induct_rgb: np.ndarray | None
    props: ItemProps
    bin_width_m: float
    bin_height_m: float
    item_mask: np.ndarray | None = None
    side_rgb: np.ndarray | None = None
    dimensions: ItemDimensions | None = None


@dataclass
class Foresight:
    """The prediction for one candidate intent, at the pre-stow image size (H, W)."""

    intent: StowIntent
    slot_masks: np.ndarray            # (S, H, W) bool, slot 0 the new item
    label_image: np.ndarray           # (H, W) uint16: 0 background, 1 new item, k + 1 slot k
    new_item_probability: np.ndarray  # (H, W) float32
    slots_model: np.ndarray           # (S, R, R) bool at model resolution (used for scoring)
    pre_slots_model: np.ndarray       # (S, R, R) bool model inputs, kept for self-scoring
    item_model: np.ndarray            # (R, R) bool canonical item the prediction used
    dlo_m: float
    dlo_geometric_m: float
    confidence: float
    latency_ms: float
    steps: int
    samples: int
    #: where the new item was read from (stage1.canonical.ITEM_SOURCES, or 'item_mask'), and
    #: why a better view of the station was not used.
    item_source: str = 'top'
    item_warnings: tuple[str, ...] = ()


@dataclass(frozen=True)
class SelfScore:
    """Online score of one prediction against the observed post-stow state."""

    n_iou: float
    o_iou: float
    baseline_n_iou: float


@dataclass
class _Prepared:
    pre_slots: np.ndarray   # (S, R, R) bool
    pre_rgb: np.ndarray     # (R, R, 3) uint8
    item: np.ndarray        # (R, R) bool canonical item
    source: str = 'top'
    warnings: tuple[str, ...] = ()


class ForesightEngine:
    """World model + DLO predictor + stage 1, for one query at a time (not thread-safe)."""

    def __init__(self, model: WorldModel, dlo: DloPredictor | None = None, *,
                 stage1: Stage1Config | None = None,
                 device: str = 'cpu', threads: int = 0):
        """:param threads: torch threads per prediction; 0 = auto: one thread for requests of
            at most AUTO_ONE_THREAD_UP_TO candidate samples, else the threads torch had when
            the engine was built."""
        self.model = model
        self.dlo = dlo
        self.device = device
        if int(threads) < 0:
            raise InvalidInputError(f'threads: expected >= 0 (0 = auto), got {threads}')
        self.threads = int(threads)
        self._all_threads = torch.get_num_threads()
        self.stage1 = stage1 or Stage1Config(resolution=model.resolution)
        if self.stage1.resolution != model.resolution:
            raise InvalidInputError(f'stage 1 resolution {self.stage1.resolution} != model '
                                    f'resolution {model.resolution}')

    @classmethod
    def load(cls, model_path: str | os.PathLike, *,
             dlo_path: str | os.PathLike | None = None, device: str = 'cpu',
             threads: int = 0, induct_px_per_m: float | None = None,
             induct_threshold: float = INDUCT_THRESHOLD, item_views: str | None = None,
             precision: str = 'fp32') -> ForesightEngine:
        """Load the world model (and the DLO predictor when dlo_path names a file).

        :param induct_px_per_m: the induct camera's scale; None: the simulator's.
        :param induct_threshold: item/tray colour distance of the induct segmentation.
        :param item_views: what of the station is read (Stage1Config.item_views); None: the
            default.
        :param precision: the world model's arithmetic (world/precision.py).
        """
        model = WorldModel.load(model_path, device=device, precision=precision)
        dlo = DloPredictor.load(dlo_path, device=device) if dlo_path else None
        stage1 = Stage1Config(resolution=model.resolution, induct_px_per_m=induct_px_per_m,
                              induct_threshold=induct_threshold,
                              **({} if item_views is None else {'item_views': item_views}))
        return cls(model, dlo, stage1=stage1, device=device, threads=threads)

    def threads_for(self, candidate_samples: int) -> int:
        """Torch threads for a request of K x samples candidate samples."""
        if self.threads:
            return self.threads
        return 1 if candidate_samples <= AUTO_ONE_THREAD_UP_TO else self._all_threads

    @contextmanager
    def _threads(self, candidate_samples: int):
        before = torch.get_num_threads()
        wanted = self.threads_for(candidate_samples)
        if wanted != before:
            torch.set_num_threads(wanted)
        try:
            yield
        finally:
            if wanted != before:
                torch.set_num_threads(before)

    @property
    def name(self) -> str:
        return str(self.model.name)

    def describe(self) -> str:
        dlo = 'learned DLO predictor' if self.dlo is not None else 'geometric DLO only'
        return (f'{self.name} (R={self.model.resolution}, max {self.model.max_slots - 1} '
                f'items, {dlo}) on {self.device}, {self.model.precision.describe()}')

    # -- inputs ----------------------------------------------------------------------------
    def prepare(self, query: StowQuery) -> _Prepared:
        """Validate a query and build the model inputs; InvalidInputError names the field."""
        for name in ('bin_width_m', 'bin_height_m'):
            value = getattr(query, name)
            if not (np.isfinite(value) and 0.01 < value < 10.0):
                raise InvalidInputError(f'{name}: expected meters in (0.01, 10), got {value}')
        rgb = np.asarray(query.pre_rgb)
        if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
            raise InvalidInputError(f'pre_image: expected (H, W, 3) uint8, got {rgb.shape} '
                                    f'{rgb.dtype}')
        labels = np.asarray(query.pre_labels)
        if labels.shape != rgb.shape[:2]:
            raise InvalidInputError(f'pre_masks: size {labels.shape[::-1]} differs from '
                                    f'pre_image {rgb.shape[1::-1]}')
        r = self.model.resolution
        pre_slots, pre_rgb = prepare_pre_state(rgb, labels.astype(np.uint16), r)
        if pre_slots.shape[0] > self.model.max_slots:
            raise InvalidInputError(f'pre_masks: {pre_slots.shape[0] - 1} items, the model '
                                    f'holds at most {self.model.max_slots - 1}')
        px_per_m = induct_px_per_m(self.stage1)
        size = dict(induct_px_per_m=px_per_m, bin_width_m=query.bin_width_m,
                    bin_height_m=query.bin_height_m, resolution=r)
        if query.item_mask is not None:
            mask = np.asarray(query.item_mask, dtype=bool)
            check_item_fits(mask, px_per_m, query.bin_width_m, query.bin_height_m, 'item_mask')
            return _Prepared(pre_slots, pre_rgb, item_from_mask(mask, **size), 'item_mask')
        if query.induct_rgb is None:
            raise InvalidInputError('induct_image: neither an induct image nor an item mask')
        station = read_station(    # the one reading of the induct station (stage 1)
            np.asarray(query.induct_rgb),
            None if query.side_rgb is None else np.asarray(query.side_rgb), query.dimensions,
            self.stage1, bin_width_m=query.bin_width_m, bin_height_m=query.bin_height_m)
        return _Prepared(pre_slots, pre_rgb, station.mask, station.source, station.warnings)

    # -- prediction --------------------------------------------------------------------------
    def predict(self, query: StowQuery, intents: Sequence[StowIntent], *,
                sampling: SamplingConfig | None = None, steps: int | None = None,
                samples: int | None = None, seed: int | None = None) -> list[Foresight]:
        """Predict every intent of the query in one batched world-model call.

        :param sampling: default the model's (its checkpoint's); steps, samples and seed
            override its fields.
        """
        start = time.perf_counter()
        intents = list(intents)
        if not intents:
            raise InvalidInputError('intents: none given')
        sampling = self.model.resolve(sampling, steps=steps, samples=samples, seed=seed)
        steps, samples = sampling.steps, sampling.samples
        with record_function('forest.prepare'):
            prep = self.prepare(query)
        with self._threads(len(intents) * int(samples)):
            predictions = self.model.predict(prep.pre_slots, prep.pre_rgb, prep.item,
                                             query.props.as_array(), intents,
                                             sampling=sampling)
        posts = [np.asarray(p.slots, dtype=bool) for p in predictions]
        return self._results(query, prep, intents, posts,
                             [np.asarray(p.prob, np.float32) for p in predictions],
                             [float(p.confidence) for p in predictions], start,
                             steps=int(steps), samples=int(samples))

    def predict_pod(self, queries: Sequence[StowQuery],
                    intents: Sequence[Sequence[StowIntent]], *,
                    sampling: SamplingConfig | None = None, steps: int | None = None,
                    samples: int | None = None, seed: int | None = None
                    ) -> list[list[Foresight]]:
        """Predict the candidates of several bins (one query each, the same item) in one
        batched world-model call: a pod decision. Each Foresight's latency is the whole
        call's.

        :param intents: per query its candidate intents (at least one each).
        """
        start = time.perf_counter()
        queries, intents = list(queries), [list(i) for i in intents]
        if not queries or len(queries) != len(intents):
            raise InvalidInputError(f'predict_pod: {len(queries)} bins, {len(intents)} '
                                    'candidate lists; expected as many, at least one')
        if any(not i for i in intents):
            raise InvalidInputError('predict_pod: a bin without candidate intents')
        sampling = self.model.resolve(sampling, steps=steps, samples=samples, seed=seed)
        with record_function('forest.prepare'):
            preps = [self.prepare(q) for q in queries]
        total = sum(len(i) for i in intents) * int(sampling.samples)
        with self._threads(total):
            groups = self.model.predict_groups(
                [(p.pre_slots, p.pre_rgb, p.item, q.props.as_array(), i)
                 for p, q, i in zip(preps, queries, intents)], sampling=sampling)
        return [self._results(q, p, i, [np.asarray(x.slots, dtype=bool) for x in g],
                              [np.asarray(x.prob, np.float32) for x in g],
                              [float(x.confidence) for x in g], start,
                              steps=int(sampling.steps), samples=int(sampling.samples))
                for q, p, i, g in zip(queries, preps, intents, groups)]

    def predict_baseline(self, query: StowQuery,
                         intents: Sequence[StowIntent]) -> list[Foresight]:
        """Copy-paste + gravity for every intent, on the same model-grid inputs as predict.

        The masks of ``copy_paste_gravity`` on the prepared pre-stow slots and item, brought
        to the image size and given a DLO as FOREST's predictions are (the DLO predictor on
        those masks); confidence 0 (none is measured), steps and samples 0.
        """
        start = time.perf_counter()
        intents = list(intents)
        if not intents:
            raise InvalidInputError('intents: none given')
        prep = self.prepare(query)
        posts = [copy_paste_gravity(prep.pre_slots, prep.item, intent.as_vector())
                 for intent in intents]                               # K x (S, R, R) bool
        return self._results(query, prep, intents, posts,
                             [post.astype(np.float32) for post in posts],
                             [0.0] * len(posts), start, steps=0, samples=0)

    def _results(self, query: StowQuery, prep: _Prepared, intents: list[StowIntent],
                 posts: list[np.ndarray], probs: list[np.ndarray], confidences: list[float],
                 start: float, *, steps: int, samples: int) -> list[Foresight]:
        """Predicted model-grid slots -> Foresights at the image size, with their DLO."""
        with record_function('forest.dlo'):
            lo_pre = lo_from_masks(prep.pre_slots, query.bin_width_m)
            geometric = [lo_from_masks(post, query.bin_width_m) - lo_pre for post in posts]
            if self.dlo is not None:
                learned = self.dlo.predict_batch([prep.pre_rgb] * len(posts),
                                                 [prep.pre_slots] * len(posts), posts,
                                                 query.bin_width_m)
            else:
                learned = geometric
        height, width = query.pre_rgb.shape[:2]
        with record_function('forest.to_image'):
            images = [slots_to_image(post, prob, height, width)
                      for post, prob in zip(posts, probs)]
        latency_ms = (time.perf_counter() - start) * 1e3
        results = []
        for intent, (labels, slot_masks, new_prob), post, confidence, dlo, geo in zip(
                intents, images, posts, confidences, learned, geometric):
            results.append(Foresight(
                intent=intent, slot_masks=slot_masks, label_image=labels,
                new_item_probability=new_prob, slots_model=post,
                pre_slots_model=prep.pre_slots, item_model=prep.item, dlo_m=float(dlo),
                dlo_geometric_m=float(geo), confidence=confidence,
                latency_ms=latency_ms, steps=steps, samples=samples, item_source=prep.source,
                item_warnings=prep.warnings))
        return results

    # -- self-scoring ------------------------------------------------------------------------
    def score(self, query: StowQuery, intent: StowIntent, foresight: Foresight,
              post_rgb: np.ndarray, post_labels: np.ndarray) -> SelfScore:
        """Match the observed post-stow state to the pre-stow items and score the prediction.

        :raises InvalidInputError: when stage 1 rejects the pair (the reason is named).
        """
        match = match_post_to_pre(query.pre_rgb, query.pre_labels, post_rgb,
                                  np.asarray(post_labels).astype(np.uint16), intent,
                                  self.stage1)
        if isinstance(match, Rejection):
            raise InvalidInputError(f'post-stow state not usable: {match.reason.value}: '
                                    f'{match.detail}')
        baseline = copy_paste_gravity(foresight.pre_slots_model, foresight.item_model,
                                      intent.as_vector())
        return SelfScore(n_iou=n_iou(foresight.slots_model, match.post_slots),
                         o_iou=o_iou(foresight.slots_model, match.post_slots),
                         baseline_n_iou=n_iou(baseline, match.post_slots))

    # -- viewing ----------------------------------------------------------------------------
    def overlay(self, query: StowQuery, foresight: Foresight) -> np.ndarray:
        """Colourized (H, W, 3) uint8 overlay of the prediction on the pre-stow image."""
        return render_overlay(query.pre_rgb, foresight.label_image, foresight.intent)

    @staticmethod
    def save_overlay(path: str | os.PathLike, overlay: np.ndarray) -> None:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        cv2.imwrite(str(path), cv2.cvtColor(overlay, cv2.COLOR_RGB2BGR))


def overlay_path(folder: str | os.PathLike, stamp_ns: int, stow_id: str) -> Path:
    """The overlay file of a stow in folder: the name never comes from the stow_id alone.

    ``{stamp_ns}_{stow_id sanitized to [A-Za-z0-9._-], at most OVERLAY_ID_CHARS}.png``; the
    result is checked to lie directly inside folder.
    """
    safe = _UNSAFE.sub('_', str(stow_id))[:OVERLAY_ID_CHARS].strip('.') or 'stow'
    root = Path(folder).resolve()
    path = (root / f'{int(stamp_ns)}_{safe}.png').resolve()
    if path.parent != root:
        raise InvalidInputError(f'stow_id {stow_id!r}: overlay path {path} leaves {root}')
    return path


def slots_to_image(slots: np.ndarray, prob: np.ndarray, height: int, width: int
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The prediction at the image size: (label image, slot masks, new-item probability).

    The label image and slot masks are the predicted (S, R, R) slots (the medoid sample's)
    resized (bilinear, then each pixel to its strongest slot where that reaches 0.5); the
    new item's probability is its (R, R) occupancy over all samples, resized.
    """
    up = np.stack([cv2.resize(m.astype(np.float32), (width, height),
                              interpolation=cv2.INTER_LINEAR) for m in slots])   # (S, H, W)
    best = up.argmax(axis=0)                                         # (H, W)
    labels = np.where(up.max(axis=0) >= 0.5, best + 1, 0).astype(np.uint16)
    slot_masks = labels[None] == np.arange(1, slots.shape[0] + 1)[:, None, None]
    new_prob = cv2.resize(np.asarray(prob[0], np.float32), (width, height),
                          interpolation=cv2.INTER_LINEAR)
    return labels, slot_masks, new_prob


def render_overlay(rgb: np.ndarray, labels: np.ndarray, intent: StowIntent) -> np.ndarray:
    """Blend instance colours onto rgb, outline the new item, draw the intent boxes."""
    out = rgb.astype(np.float32).copy()
    colours = np.zeros_like(out)
    for k in range(2, int(labels.max()) + 1):
        colours[labels == k] = _PALETTE[(k - 2) % len(_PALETTE)]
    colours[labels == 1] = _NEW_COLOUR
    fg = labels > 0
    out[fg] = 0.45 * out[fg] + 0.55 * colours[fg]
    out = out.astype(np.uint8)
    new = (labels == 1).astype(np.uint8)
    contours, _ = cv2.findContours(new, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    cv2.drawContours(out, contours, -1, (255, 255, 255), 1)
    h, w = labels.shape
    boxes = [(intent.placement_box, (0, 255, 0))]
    if intent.sweep_box is not None:
        boxes.append((intent.sweep_box, (0, 120, 255)))
    for (x1, y1, x2, y2), colour in boxes:
        cv2.rectangle(out, (int(x1 * (w - 1)), int(y1 * (h - 1))),
                      (int(x2 * (w - 1)), int(y2 * (h - 1))), colour, 1)
    return out
