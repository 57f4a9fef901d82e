# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Stage 1: from pre/post snapshots to slot-aligned supervision (paper section 3.2)."""

from forest_model.stage1.build import (
    SlotMatch,
    Stage1Config,
    build_sample,
    match_post_to_pre,
    prepare_pre_state,
)
from forest_model.stage1.cache import SampleCache
from forest_model.stage1.canonical import (
    canonicalize_item,
    item_from_induct,
    item_mask_from_induct,
)
from forest_model.stage1.embed import DinoV2Embedder, Embedder, OpenCVDescriptor, make_embedder
from forest_model.stage1.filtering import FilterConfig, Rejection, RejectReason
from forest_model.stage1.masks import MaskSource, masks_from_labels
from forest_model.stage1.matching import MatchConfig, MatchResult, match_items
from forest_model.stage1.sample import Sample

__all__ = [
    'DinoV2Embedder',
    'Embedder',
    'FilterConfig',
    'MaskSource',
    'MatchConfig',
    'MatchResult',
    'OpenCVDescriptor',
    'RejectReason',
    'Rejection',
    'Sample',
    'SampleCache',
    'SlotMatch',
    'Stage1Config',
    'build_sample',
    'canonicalize_item',
    'item_from_induct',
    'item_mask_from_induct',
    'make_embedder',
    'masks_from_labels',
    'match_items',
    'match_post_to_pre',
    'prepare_pre_state',
]
