"""How precisely each anchor's place is known: the noise the integrity check judges its correspondences against.

An anchor's own history of unchanged sessions measures its noise (the median residual, robust to a small move among
them). An anchor without such a history takes what the environment's other anchors say about objects of its size,
since the centroid of a partial view of a sofa wanders more than a mug's: noise ~ a + b * size, fitted by Theil-Sen
over the anchors with a history, where this session's observations carry extents. Without extents it takes the
median noise of the others.

A lucky anchor is not shrunk toward the others: objects of different sizes differ by a factor of ten, and shrinking
hid a yaw error that only the precise anchors showed. Moderating every estimate toward a learned prior, as limma
moderates per-gene variances, was tried: it pooled a room's few mugs and sofas, and lost a 6 degree yaw error the
size prior alone catches. The verdict's drop-one test keeps a single anchor from deciding alone instead.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from .queries import CHI3_MEDIAN

MIN_RESIDUALS = 2
"""An anchor measures its own noise from this many residuals; with fewer it takes the environment's prior."""


def size_model(own: Sequence[float | None], sizes: Sequence[float | None]) -> tuple[float, float] | None:
    """noise ~ a + b * size from the anchors that have both a history and a size (Theil-Sen: the median of the
    pairwise slopes, so an anchor whose history holds a small move does not bend it). None with fewer than three
    such anchors or no spread of sizes."""
    pts = [(s, x) for s, x in zip(sizes, own, strict=True) if s is not None and x is not None]
    slopes = [(y2 - y1) / (s2 - s1) for i, (s1, y1) in enumerate(pts) for s2, y2 in pts[i + 1 :] if abs(s2 - s1) > 1e-6]
    if len(pts) < 3 or not slopes:
        return None
    b = max(0.0, float(np.median(slopes)))
    return float(np.median([y - b * s for s, y in pts])), b


def anchor_noise(
    tracks: Sequence[Any], sizes: Sequence[float | None], fallback: float, floor: float
) -> tuple[np.ndarray, int]:
    """Per-axis position noise of each anchor, and how many residuals it rests on (0: none has a history, and every
    anchor takes `fallback`)."""
    counts = [len(t.residuals_m) for t in tracks]
    own = [
        max(float(np.median(t.residuals_m)) / CHI3_MEDIAN, floor) if n >= MIN_RESIDUALS else None
        for t, n in zip(tracks, counts, strict=True)
    ]
    known = [x for x in own if x is not None]
    if not known:
        return np.full(len(tracks), max(fallback, floor)), 0
    model = size_model(own, sizes)
    typical = float(np.median(known))

    def prior(size: float | None) -> float:
        if model is None or size is None:
            return typical
        # Within the range the anchors measured: a size model extrapolated to a 5 m shelf knows nothing.
        return float(np.clip(model[0] + model[1] * size, min(known), max(known)))

    samples = sum(n for n, x in zip(counts, own, strict=True) if x is not None)
    return np.array([prior(s) if x is None else x for x, s in zip(own, sizes, strict=True)]), samples
