# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""One stow event -> one slot-aligned Sample (offline), and the same steps for the node."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from functools import lru_cache

import cv2
import numpy as np

from forest_model.errors import ConfigError, InvalidInputError
from forest_model.settings import check, setting
from forest_model.stage1.canonical import (
    INDUCT_PX_PER_M,
    INDUCT_THRESHOLD,
    ITEM_VIEWS,
    StationItem,
    canonicalize_item,
    item_from_station,
    slot_states,
)
from forest_model.stage1.embed import Embedder, make_embedder
from forest_model.stage1.filtering import (
    FilterConfig,
    Rejection,
    RejectReason,
    check_consistency,
    check_count,
    check_image_pair,
    check_instance_count,
    check_masks,
    coerce_intent,
)
from forest_model.stage1.masks import (
    MaskSource,
    label_ids,
    labels_or_segment,
    mask_boxes,
    masks_from_labels,
    resize_masks,
)
from forest_model.stage1.matching import MatchConfig, MatchResult, box_centres, match_items
from forest_model.stage1.sample import Sample
from forest_model.types import ItemDimensions, StowEvent, StowIntent

__all__ = [
    'SlotMatch',
    'Stage1Config',
    'build_sample',
    'induct_px_per_m',
    'match_post_to_pre',
    'prepare_pre_state',
    'read_station',
    'resize_rgb',
]


@dataclass(frozen=True)
class Stage1Config:
    """Everything that decides a Sample; stored in the cache manifest.

    :param induct_px_per_m: induct image scale; None: the default cell's INDUCT_PX_PER_M.
    :param induct_threshold: colour distance (CIE Lab) between item and tray above which an
        induct pixel is the item's; the tray colour itself is measured on the image border.
    """

    resolution: int = 64
    match: MatchConfig = field(default_factory=MatchConfig)
    filter: FilterConfig = field(default_factory=FilterConfig)
    embedder: str = 'opencv'
    induct_px_per_m: float | None = setting(
        None, 'induct camera scale in pixels per meter at the tray, with which item sizes are '
        "read from induct images (the simulator's base world renders at the default; a real "
        "cell's induct camera sets its own)", low=0.0, low_open=True, metavar='PX',
        none_means=INDUCT_PX_PER_M)
    induct_threshold: float = setting(
        INDUCT_THRESHOLD, 'item/tray colour distance (CIE Lab) above which an induct pixel is '
        "the item's; the tray colour is measured on the image border", low=0.0, high=200.0,
        low_open=True, high_open=True, metavar='LAB')
    item_views: str = setting(
        'side+dimensions', "what of the induct station the new item is read from, beside the "
        "top view: 'side' the side camera's view of the face the bin will see, when a stow "
        "has one; 'dimensions' the catalogue's edges (the top view's face estimate, where "
        "there is no side view); 'top' neither", choices=ITEM_VIEWS, metavar='VIEWS')

    def __post_init__(self):
        if not 8 <= int(self.resolution) <= 1024:
            raise ConfigError(f'resolution: expected 8..1024, got {self.resolution}')
        check(self)

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> Stage1Config:
        d = dict(d)
        return cls(match=MatchConfig(**d.pop('match', {})),
                   filter=FilterConfig(**d.pop('filter', {})), **d)


@dataclass(frozen=True)
class SlotMatch:
    """Slot-aligned states of one pre/post pair at model resolution R (S = N_pre + 1)."""

    pre_slots: np.ndarray  # (S, R, R) bool, slot 0 empty
    post_slots: np.ndarray  # (S, R, R) bool, slot 0 the new item
    item: np.ndarray  # (R, R) bool canonical new-item mask
    pre_rgb: np.ndarray  # (R, R, 3) uint8
    match: MatchResult
    pre_ids: np.ndarray  # (N_pre,) pre-stow label ids, slot k = pre_ids[k - 1]
    post_ids: np.ndarray  # (N_post,) post-stow label ids indexed by match


def read_station(induct_rgb: np.ndarray, side_rgb: np.ndarray | None,
                 dimensions: ItemDimensions | None, config: Stage1Config, *,
                 bin_width_m: float, bin_height_m: float) -> StationItem:
    """The new item of one stow as the config reads the induct station (item_from_station
    with the config's scale, threshold and item_views): stage 1, foresight_node, planner_node,
    plan-eval and the ranking all read it here."""
    return item_from_station(
        induct_rgb, side_rgb=side_rgb if 'side' in config.item_views else None,
        dimensions=dimensions, use_dimensions='dimensions' in config.item_views,
        induct_px_per_m=induct_px_per_m(config), bin_width_m=bin_width_m,
        bin_height_m=bin_height_m, resolution=config.resolution,
        threshold=config.induct_threshold)


def induct_px_per_m(config: Stage1Config) -> float:
    """The induct image scale: the config's, else the default cell's (INDUCT_PX_PER_M)."""
    if config.induct_px_per_m is not None:
        return float(config.induct_px_per_m)
    return float(INDUCT_PX_PER_M)


def resize_rgb(rgb: np.ndarray, resolution: int) -> np.ndarray:
    """(H, W, 3) uint8 -> (R, R, 3) uint8 over the same extent (area interpolation)."""
    return cv2.resize(np.ascontiguousarray(rgb), (resolution, resolution),
                      interpolation=cv2.INTER_AREA)


def prepare_pre_state(pre_rgb: np.ndarray, pre_labels: np.ndarray, resolution: int
                      ) -> tuple[np.ndarray, np.ndarray]:
    """Pre-stow slots (S, R, R) bool (slot 0 empty, then items in label order) and RGB (R,R,3).

    :raises InvalidInputError: when the label map does not match the image size.
    """
    bad = check_image_pair(pre_rgb, pre_labels, 'pre_labels')
    if bad is not None:
        raise InvalidInputError(bad.detail)
    small = resize_masks(masks_from_labels(pre_labels), resolution)  # (N_pre, R, R)
    slots = np.zeros((small.shape[0] + 1, resolution, resolution), dtype=bool)
    slots[1:] = small
    return slots, resize_rgb(pre_rgb, resolution)


@lru_cache(maxsize=4)
def _embedder(name: str) -> Embedder:
    return make_embedder(name)


def match_post_to_pre(pre_rgb: np.ndarray, pre_labels: np.ndarray, post_rgb: np.ndarray | None,
                      post_labels: np.ndarray, intent: StowIntent | np.ndarray,
                      config: Stage1Config = Stage1Config(), *,
                      embedder: Embedder | None = None) -> SlotMatch | Rejection:
    """Match post-stow instances to pre-stow items and build slot-aligned states.

    Used offline by build_sample and online by the foresight node to score itself.

    :param intent: a StowIntent or its 9-vector (NaN boxes give a BAD_INTENT rejection).
    """
    intent = coerce_intent(intent)
    if isinstance(intent, Rejection):
        return intent
    for rgb, labels, name in ((pre_rgb, pre_labels, 'pre_labels'),
                              (post_rgb, post_labels, 'post_labels')):
        bad = check_image_pair(rgb, labels, name)
        if bad is not None:
            return bad
    pre_ids, post_ids = label_ids(pre_labels), label_ids(post_labels)
    bad = (check_instance_count(len(pre_ids), 'pre_labels')
           or check_instance_count(len(post_ids), 'post_labels'))
    if bad is not None:
        return bad
    pre_masks = masks_from_labels(pre_labels, pre_ids)  # (N_pre, H, W)
    post_masks = masks_from_labels(post_labels, post_ids)  # (N_post, H', W')
    bad = (check_masks(pre_masks, 'pre_labels', config.filter, allow_none=True)
           or check_masks(post_masks, 'post_labels', config.filter, allow_none=False)
           or check_count(pre_masks.shape[0], post_masks.shape[0]))
    if bad is not None:
        return bad
    embedder = embedder if embedder is not None else _embedder(config.embedder)
    pre_boxes, post_boxes = mask_boxes(pre_masks), mask_boxes(post_masks)  # (N, 4)
    match = match_items(embedder.embed(pre_rgb, pre_masks), embedder.embed(post_rgb, post_masks),
                        box_centres(pre_boxes), box_centres(post_boxes), intent, config.match)
    pre_area = np.count_nonzero(pre_masks, axis=(1, 2)) / pre_labels.size  # (N_pre,)
    post_area = np.count_nonzero(post_masks, axis=(1, 2)) / post_labels.size  # (N_post,)
    bad = check_consistency(pre_boxes, post_boxes, pre_area, post_area, match.post_of_pre,
                            match.new_post, intent, config.filter)
    if bad is not None:
        return bad
    r = config.resolution
    pre_small = resize_masks(pre_masks, r)
    post_small = resize_masks(post_masks, r)
    pre_slots, post_slots = slot_states(pre_small, post_small, match.post_of_pre, match.new_post)
    return SlotMatch(pre_slots=pre_slots, post_slots=post_slots,
                     item=canonicalize_item(post_slots[0]), pre_rgb=resize_rgb(pre_rgb, r),
                     match=match, pre_ids=pre_ids, post_ids=post_ids)


def build_sample(event: StowEvent, config: Stage1Config = Stage1Config(), *,
                 embedder: Embedder | None = None, segmenter: MaskSource | None = None
                 ) -> Sample | Rejection:
    """Turn one StowEvent into a Sample (chain fields left empty) or a Rejection.

    :raises InvalidInputError: when the event has no masks and no segmenter is given.
    """
    def tag(rej: Rejection) -> Rejection:
        return Rejection(rej.reason, rej.detail, event.stow_id)

    if event.post_rgb is None:
        return tag(Rejection(RejectReason.NO_POST_IMAGE, 'post_rgb: missing'))
    pre_labels = labels_or_segment(event.pre_rgb, event.pre_labels, segmenter, 'pre_labels')
    post_labels = labels_or_segment(event.post_rgb, event.post_labels, segmenter, 'post_labels')
    slots = match_post_to_pre(event.pre_rgb, pre_labels, event.post_rgb, post_labels,
                              event.intent, config, embedder=embedder)
    if isinstance(slots, Rejection):
        return tag(slots)
    try:
        station = read_station(event.induct_rgb, event.induct_side_rgb, event.dimensions,
                               config, bin_width_m=event.bin_width_m,
                               bin_height_m=event.bin_height_m)
        induct_item, induct = station.mask, station.rgb
    except InvalidInputError as exc:
        return tag(Rejection(RejectReason.BAD_INDUCT, str(exc)))
    intent = coerce_intent(event.intent)
    return Sample(
        stow_id=event.stow_id, bin_id=event.bin_id, stamp_ns=int(event.stamp_ns),
        chain_prev='', chain_step=0,
        intent=intent.as_vector(), props=event.props.as_array(),
        pre_slots=slots.pre_slots, post_slots=slots.post_slots, pre_rgb=slots.pre_rgb,
        item=slots.item, induct_rgb=induct, induct_item=induct_item,
        bin_width_m=float(event.bin_width_m), bin_height_m=float(event.bin_height_m),
        lo_before_m=float(event.lo_before_m), lo_after_m=float(event.lo_after_m),
        success=bool(event.success))
