"""How precisely each anchor's place is known: the noise the integrity check judges its correspondences against.

An anchor's own history of unchanged sessions measures its noise (the median residual, robust to a small move among
them). An anchor without such a history takes what the environment's other anchors say about objects of its size,
since the centroid of a partial view of a sofa wanders more than a mug's: noise ~ a + b * size, fitted by Theil-Sen
over the anchors with a history, where this session's observations carry extents. Without extents it takes the
median noise of the others. Before any anchor has a history (the third session), the fit uses their single
displacements. The change policy's prior for a track's motion tolerance comes from the same fit (`size_prior`).

A lucky anchor is not shrunk toward the others: objects of different sizes differ by a factor of ten, and shrinking
hid a yaw error that only the precise anchors showed. Moderating every estimate toward a learned prior, as limma
moderates per-gene variances, was tried: it pooled a room's few mugs and sofas, and lost a 6 degree yaw error the
size prior alone catches. The verdict's drop-one test keeps a single anchor from deciding alone instead.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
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


def own_noise(residuals_m: Sequence[float], floor: float) -> float | None:
    """A track's per-axis noise from its own displacements in unchanged sessions (None with too few of them)."""
    return max(float(np.median(residuals_m)) / CHI3_MEDIAN, floor) if len(residuals_m) >= MIN_RESIDUALS else None


def footprint(extent: Sequence[float] | None, up: int = 2) -> float | None:
    """The larger horizontal side of an observation's extent (`up`: the frame's vertical axis, ltmem.memory.frame):
    the size that position noise grows with."""
    return None if extent is None else max(v for k, v in enumerate(extent[:3]) if k != up)


def size_prior(own: Sequence[float | None], sizes: Sequence[float | None]) -> Callable[[float | None], float | None]:
    """The noise of an object of a given size, as the tracks with a history (`own`, None: none) and a size show it:
    the size model within the range they measured (a model extrapolated to a 5 m shelf knows nothing); None without
    a model or a size."""
    model = size_model(own, sizes)
    if model is None:
        return lambda size: None
    a, b = model
    known = [x for x in own if x is not None]
    lo, hi = min(known), max(known)  # once: the policy asks for every observation of a session
    return lambda size: None if size is None else min(max(a + b * size, lo), hi)


def anchor_noise(
    tracks: Sequence[Any], sizes: Sequence[float | None], fallback: float, floor: float
) -> tuple[np.ndarray, int]:
    """Per-axis position noise of each anchor, and how many residuals it rests on (0: none has a history, and every
    anchor takes `fallback`)."""
    counts = [len(t.residuals_m) for t in tracks]
    own = [own_noise(t.residuals_m, floor) for t in tracks]
    # The environment's prior learns from the anchors with a history; while none has one yet (the third session),
    # from their single displacements: too few for an anchor's own noise (a move the first band let pass is one),
    # but across the room's sizes they show what noise objects of a size have, which `fallback` does not.
    hint = own if any(x is not None for x in own) else [_single(t.residuals_m, floor) for t in tracks]
    known = [x for x in hint if x is not None]
    if not known:
        return np.full(len(tracks), max(fallback, floor)), 0
    typical = float(np.median(known))
    prior = size_prior(hint, sizes)

    def noise(x: float | None, size: float | None) -> float:
        if x is not None:
            return x
        p = prior(size)
        return typical if p is None else p

    samples = sum(n for n, x in zip(counts, hint, strict=True) if x is not None)
    return np.array([noise(x, s) for x, s in zip(own, sizes, strict=True)]), samples


def _single(residuals_m: Sequence[float], floor: float) -> float | None:
    return max(float(residuals_m[0]) / CHI3_MEDIAN, floor) if len(residuals_m) == 1 else None
