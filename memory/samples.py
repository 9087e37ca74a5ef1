"""The calibration's samples from one session, chosen by labels and geometry only (never by appearance): the
positives and negatives that `ltmem.memory.calibration` learns what a cosine means from (its docstring says which
pairs count as which)."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from ..models import Observation, Status
from .calibration import Sample, effective_looks
from .labels import LabelMatcher, label_key
from .state import EnvironmentState, TrackState

NEGATIVE_PAIRS_PER_SESSION = 400
"""Negative pairs sampled per session (half label-compatible, half not): enough to learn, cheap at 10k
observations per session."""


def collect_samples(
    state: EnvironmentState,
    observations: Sequence[Observation],
    embeddings: Sequence[np.ndarray | None],
    labels: LabelMatcher,
    tolerance: Callable[[TrackState], float],
    seed: int,
    rate: float,
) -> tuple[dict[int, Sample], list[Sample], list[Sample]]:
    """This session's positives (by observation index), negatives and label-compatible negatives, chosen
    without looking at appearance: each a cosine with the effective looks of its track's appearance (`rate`: how
    far a sighting moves it)."""
    keys = {i: label_key(o.label) for i, o in enumerate(observations) if embeddings[i] is not None}
    if not keys:
        return {}, [], []
    emb = {i: np.asarray(embeddings[i], dtype=np.float64) for i in keys}
    tracks = [t for t in state.tracks.values() if t.position is not None]
    compat = labels.groups([observations[i].label for i in keys] + [n for t in tracks for n in t.names()])

    # Positives: geometrically unambiguous matches with the previous session's tracks.
    track_groups: dict[str, list[TrackState]] = {}
    for t in tracks:
        for k in t.name_keys():
            track_groups.setdefault(k, []).append(t)
    obs_groups: dict[str, list[int]] = {}
    for i, k in keys.items():
        obs_groups.setdefault(k, []).append(i)
    positives: dict[int, Sample] = {}

    def sample(i: int, t: TrackState) -> Sample:
        return float(emb[i] @ t.appearance), effective_looks(t.looks, rate)  # type: ignore[operator]

    partner: dict[int, TrackState] = {}
    for key, members in sorted(obs_groups.items()):
        compatible_keys = sorted(compat.get(key, {key}))
        pool = list({t.track_id: t for k in compatible_keys for t in track_groups.get(k, [])}.values())
        if not pool:
            continue
        rivals = [j for k in compatible_keys for j in obs_groups.get(k, [])]
        places = np.array([t.position for t in pool], dtype=np.float64)
        rival_places = np.array([observations[j].centroid for j in rivals], dtype=np.float64)
        if len(pool) == 1 and len(rivals) == 1:
            t = pool[0]
            recent = t.last_seen_session == state.last_applied_session
            if t.appearance is not None and t.status != Status.ABSENT and recent:
                positives[rivals[0]] = sample(rivals[0], t)
                partner[rivals[0]] = t
            continue
        here = np.array([observations[i].centroid for i in members], dtype=np.float64)
        dist = np.linalg.norm(here[:, None, :] - places[None, :, :], axis=2)  # members x pool
        nearest = np.argmin(dist, axis=1)
        for row, i in enumerate(members):
            best = int(nearest[row])
            t = pool[best]
            tol = tolerance(t)
            d = dist[row]
            if (
                d[best] > tol
                or t.appearance is None
                or t.multi_hypothesis
                or t.last_seen_session != state.last_applied_session
                or int(np.sum(d <= 3 * tol)) > 1
                or int(np.sum(np.linalg.norm(rival_places - places[best], axis=1) <= 3 * tol)) > 1
            ):
                continue
            positives[i] = sample(i, t)
            partner[i] = t
    negatives, compatible_neg = _negatives(keys, emb, partner, compat, np.random.default_rng(seed), rate)
    return positives, negatives, compatible_neg


def _negatives(
    keys: dict[int, str],
    emb: dict[int, np.ndarray],
    partner: dict[int, TrackState],
    compat: dict[str, set[str]],
    rng: np.random.Generator,
    rate: float,
) -> tuple[list[Sample], list[Sample]]:
    """Observation against the appearance of a track that is certainly another object: the unambiguous partner
    of another observation of the same session (the same kind of cosine that scoring compares). Label-compatible
    pairs are listed apart; each kind is sampled down to half of NEGATIVE_PAIRS_PER_SESSION."""
    half = NEGATIVE_PAIRS_PER_SESSION // 2
    groups: dict[str, list[int]] = {}
    for i, k in sorted(keys.items()):
        groups.setdefault(k, []).append(i)
    partners = sorted(partner)
    if len(partners) > half:  # a sample of partners keeps this linear in the session's size
        partners = [partners[int(k)] for k in sorted(rng.choice(len(partners), size=half, replace=False))]
    names = {j: set(partner[j].name_keys()) for j in partners}
    comp = [
        (i, j)
        for j in partners
        for k in sorted(set().union(*(compat.get(key, {key}) for key in names[j])))
        for i in groups.get(k, [])
        if i != j
    ]
    if len(comp) > half:
        comp = [comp[int(k)] for k in sorted(rng.choice(len(comp), size=half, replace=False))]
    other: list[tuple[int, int]] = []
    ids = sorted(keys)
    if partners:
        seen: set[tuple[int, int]] = set()
        for a, b in zip(rng.integers(0, len(ids), 4 * half), rng.integers(0, len(partners), 4 * half), strict=True):
            i, j = ids[int(a)], partners[int(b)]
            if i == j or (i, j) in seen or names[j] & compat.get(keys[i], {keys[i]}):
                continue
            seen.add((i, j))
            other.append((i, j))
            if len(other) >= half:
                break
    out = [
        [(float(emb[i] @ partner[j].appearance), effective_looks(partner[j].looks, rate)) for i, j in chosen]  # type: ignore[operator]
        for chosen in (other, comp)
    ]
    return out[0], out[1]
