# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""The induct station's optional parts, shared by the engines: the catalogue's dimensions of
an item (noisy, sometimes missing) and the randomness they and the side camera draw from.

Both draw from a stream of their own (``station_rng``), so a bin's chain, its images and its
outcomes are the same with or without them.
"""

from __future__ import annotations

import numpy as np

from forest_model.types import ItemDimensions

__all__ = ['STATION', 'catalogue_dimensions', 'station_rng']

#: The purpose tag of the station's seed sequences [seed, bin, step, STATION].
STATION = 104


def station_rng(seed: int, bin_index: int, step: int) -> np.random.Generator:
    """The station's own randomness for one stow."""
    return np.random.default_rng(np.random.SeedSequence([int(seed), int(bin_index), int(step),
                                                         STATION]))


def catalogue_dimensions(edges_m: tuple[float, float, float], weight_kg: float,
                         rng: np.random.Generator, *, missing: float, noise: float
                         ) -> ItemDimensions | None:
    """What a catalogue says of an item: each edge and the weight with relative Gaussian
    error ``noise`` (sigma), in no particular order (sorted, longest first); the whole record
    missing with probability ``missing``, else the weight alone missing with that
    probability."""
    draws = rng.random(2)
    errors = rng.normal(0.0, noise, 4)
    if draws[0] < missing:
        return None
    edges = sorted((float(np.float32(e * max(0.5, 1 + x)))
                    for e, x in zip(edges_m, errors[:3])), reverse=True)
    weight = (float('nan') if draws[1] < missing
              else float(np.float32(weight_kg * max(0.5, 1 + 2 * errors[3]))))
    return ItemDimensions(tuple(edges), weight)  # type: ignore[arg-type]
