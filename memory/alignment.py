"""Structural integrity check: do this session's anchors sit where Live memory has them?

Anchors are stable tracks (low volatility, seen in the previous applied session) matched on appearance
(or, without appearance, by a label that only one track carries). If their mean displacement exceeds
tau_align the session is held whole: its observations would corrupt memory under a misaligned frame.

The displacement that counts is the anchors' common one: the norm of their (component-wise) median
displacement vector. A misaligned frame moves every anchor the same way, while segmentation noise
(static objects wander by up to ~0.4 m between sessions in the authors' real data) points every way and
cancels; the mean of the norms adds that noise up and held healthy sessions of the real data. The median
also keeps a minority of anchors that really moved (or jumped by noise) from holding a session. A pure
rotation of the frame about the anchors' own centroid is not detected by this statistic.
"""

from __future__ import annotations

import statistics
from collections import Counter
from dataclasses import dataclass

from ltmem.config import AlignmentConfig
from ltmem.memory.geometry import distance
from ltmem.memory.reid import AssociationResult
from ltmem.memory.state import EnvironmentState
from ltmem.memory.volatility import normalise_label
from ltmem.models import Decision, Status


@dataclass(frozen=True)
class AlignmentCheck:
    held: bool
    mean_displacement_m: float | None
    anchors: int
    anchor_ids: tuple[str, ...] = ()


def check(state: EnvironmentState, assoc: AssociationResult, config: AlignmentConfig) -> AlignmentCheck:
    label_counts = Counter(normalise_label(t.label) for t in state.tracks.values())
    displacements: list[tuple[float, tuple[float, ...], str]] = []
    for i, a in enumerate(assoc.assignments):
        if a.decision != Decision.MATCH or a.track_id is None:
            continue
        track = state.tracks[a.track_id]
        if track.volatility > config.anchor_max_volatility or track.status != Status.PRESENT:
            continue
        if track.last_seen_session != state.last_applied_session or track.position is None:
            continue
        if track.multi_hypothesis:
            continue
        e = assoc.pair_evidence.get((i, a.track_id))
        if e is None:
            continue
        by_look = e.e_feature is not None and e.e_feature >= config.anchor_min_feature
        by_label = e.e_feature is None and label_counts[normalise_label(track.label)] == 1
        if by_look or by_label:
            offset = tuple(a.observation.centroid[k] - track.position[k] for k in range(3))
            displacements.append((distance(a.observation.centroid, track.position), offset, a.track_id))
    if len(displacements) < config.min_anchors:
        return AlignmentCheck(False, None, len(displacements))
    displacements.sort()
    median_vec = [statistics.median(o[k] for _, o, _ in displacements) for k in range(3)]
    shift = distance(median_vec, (0.0, 0.0, 0.0))
    return AlignmentCheck(shift > config.tau_align_m, shift, len(displacements), tuple(t for _, _, t in displacements))
