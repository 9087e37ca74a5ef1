"""Structural integrity check: do this session's anchors sit where Live memory has them?

Anchors are stable tracks (volatility at most `anchor_max_volatility`, seen in the previous applied
session) matched on appearance, or without appearance by a label only one track carries. If their common
displacement exceeds tau_align the session is held whole: its observations would corrupt memory under a
misaligned frame.

The common displacement is found by consensus rather than as a plain mean of norms: each anchor's
offset proposes a frame shift, the proposal most anchors agree with (within `consensus_radius_m`) wins,
and the shift is the mean offset of that consensus set. A misaligned frame moves every anchor the same
way, so they agree on one large shift; in a healthy session the consensus sits near zero, because
segmentation noise (static objects wander by up to ~0.4 m between sessions in the authors' real data)
points every way, and anchors that really moved each point somewhere else. A mean of the norms would
add the noise up (it held healthy sessions of the real data) and one moved anchor could hold a session.
The shift only counts when at least half of the anchors, and `min_anchors`, agree on it.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

import numpy as np

from ltmem.config import AlignmentConfig
from ltmem.memory.reid import AssociationResult
from ltmem.memory.state import EnvironmentState
from ltmem.memory.volatility import normalise_label
from ltmem.models import Decision, Status


@dataclass(frozen=True)
class AlignmentCheck:
    held: bool
    mean_displacement_m: float | None
    """Norm of the consensus frame shift (the statistic compared with tau_align)."""
    anchors: int
    anchor_ids: tuple[str, ...] = ()


def _anchor_offsets(
    state: EnvironmentState, assoc: AssociationResult, config: AlignmentConfig
) -> dict[str, np.ndarray]:
    label_counts = Counter(normalise_label(t.label) for t in state.tracks.values())
    out: dict[str, np.ndarray] = {}
    for i, a in enumerate(assoc.assignments):
        if a.decision != Decision.MATCH or a.track_id is None:
            continue
        track = state.tracks[a.track_id]
        if track.volatility > config.anchor_max_volatility or track.status != Status.PRESENT:
            continue
        if track.last_seen_session != state.last_applied_session or track.position is None or track.multi_hypothesis:
            continue
        e = assoc.pair_evidence.get((i, a.track_id))
        if e is None:
            continue
        by_look = e.e_feature is not None and e.e_feature >= config.anchor_min_feature
        by_label = e.e_feature is None and label_counts[normalise_label(track.label)] == 1
        if by_look or by_label:
            out[a.track_id] = np.subtract(a.observation.centroid, track.position)
    return out


def check(state: EnvironmentState, assoc: AssociationResult, config: AlignmentConfig) -> AlignmentCheck:
    offsets = _anchor_offsets(state, assoc, config)
    ids = tuple(sorted(offsets))
    if len(ids) > config.max_anchors:
        # A deterministic, evenly spread subset: the consensus needs a few hundred anchors, not all.
        step = len(ids) / config.max_anchors
        ids = tuple(ids[int(k * step)] for k in range(config.max_anchors))
    n = len(ids)
    if n < config.min_anchors:
        return AlignmentCheck(False, None, n, ids)
    mat = np.vstack([offsets[t] for t in ids])
    pairwise = np.linalg.norm(mat[:, None, :] - mat[None, :, :], axis=2)
    support = (pairwise <= config.consensus_radius_m).sum(axis=1)
    # Most supported proposal; among equals, the one whose supporters agree most tightly.
    spread = np.where(pairwise <= config.consensus_radius_m, pairwise, 0.0).sum(axis=1)
    best = min(range(n), key=lambda i: (-int(support[i]), float(spread[i])))
    members = pairwise[best] <= config.consensus_radius_m
    shift = float(np.linalg.norm(mat[members].mean(axis=0)))
    agreed = int(members.sum()) >= max(config.min_anchors, (n + 1) // 2)
    return AlignmentCheck(agreed and shift > config.tau_align_m, shift, n, ids)
