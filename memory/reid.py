"""Cross-session re-identification: candidates, evidence, one-to-one assignment, hard rules, judge.

1. Candidates per observation: the top k of the label-compatible tracks (ltmem.memory.labels) by appearance:
   those of the persistent vector index's top k of every track when it holds k of them, else an exact search
   over the label pool's own tracks; a pool of k tracks or fewer is all of it.
   When retrieval is not confident (appearance uninformative in this environment by its calibration, or the
   best hit more likely another object, or no appearance), all compatible tracks. Compatible tracks whose
   place lies near the observation join as well, so a look-alike can never crowd the right track out of the
   top k.
2. Evidence E1..E5 and their weighted score per (observation, candidate) pair; E3 is the calibrated
   P(same | cosine) and weighs by the calibration's informativeness (ltmem.memory.calibration).
3. A globally consistent one-to-one assignment per connected group of observations and tracks, the most likely
   (maximum summed log-odds, Hungarian method), never greedy first-come matching; an observation may stay
   unassigned. An observation that the settled matches (score and margin) leave alone with its labels, facing
   the only track of them left, is then scored as a lone pair, and the assignment made again.
4. Hard rules settle the clear cases; the rest go to the judge (MATCH / NEW_TRACK / HOLD).
"""

from __future__ import annotations

from collections import Counter, defaultdict
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any, Protocol

import numpy as np
from scipy.optimize import linear_sum_assignment

from ..config import Config
from ..models import Decision, Observation
from . import evidence as ev
from .calibration import Calibration, effective_looks
from .geometry import distance
from .judge import CandidateEvidence, Judge, JudgeCase
from .labels import LabelMatcher, label_key
from .state import EnvironmentState, TrackState


class Retriever(Protocol):
    """Top-k tracks by cosine similarity of appearance, as of the previous session."""

    def query(self, vectors: np.ndarray, k: int) -> list[list[tuple[str, float]]]: ...


class ExactRetriever:
    """Exhaustive cosine search over the tracks' appearance (the reference the vector index must match)."""

    def __init__(self, tracks: Sequence[TrackState]) -> None:
        self.ids = [t.track_id for t in tracks if t.appearance is not None]
        mats = [t.appearance for t in tracks if t.appearance is not None]
        self.matrix = np.vstack(mats).astype(np.float32) if mats else None

    def query(self, vectors: np.ndarray, k: int) -> list[list[tuple[str, float]]]:
        if self.matrix is None or len(vectors) == 0:
            return [[] for _ in range(len(vectors))]
        sims = vectors.astype(np.float32) @ self.matrix.T
        k = min(k, sims.shape[1])
        top = np.argpartition(-sims, k - 1, axis=1)[:, :k]
        out = []
        for row, idx in enumerate(top):
            order = idx[np.argsort(-sims[row, idx])]
            out.append([(self.ids[j], float(sims[row, j])) for j in order])
        return out


@dataclass
class Assignment:
    observation: Observation
    decision: Decision
    track_id: str | None = None
    score: float | None = None
    rule: str = ""
    held_track_id: str | None = None
    """With HOLD: the track the observation may belong to (kept as it was, not marked gone)."""
    evidence: dict[str, Any] = field(default_factory=dict)


@dataclass
class AssociationResult:
    assignments: list[Assignment]
    judge_calls: int = 0
    tokens_prompt: int = 0
    tokens_completion: int = 0
    pair_evidence: dict[tuple[int, str], ev.Evidence] = field(default_factory=dict)


class _LabelGroup:
    """The tracks of one label with all their reference places as one array, for radius look-ups."""

    def __init__(self, tracks: list[TrackState]) -> None:
        self.tracks = tracks
        rows, owners = [], []
        for k, t in enumerate(tracks):
            for p in t.reference_positions():
                rows.append(p)
                owners.append(k)
        self.places = np.asarray(rows, dtype=np.float64).reshape(-1, 3)
        self.owners = np.asarray(owners, dtype=np.int64)
        self._search: ExactRetriever | None = None

    def top(self, vectors: np.ndarray, k: int) -> list[list[tuple[str, float]]]:
        """Per row of `vectors`, the k tracks of the group most like it (exact cosine search over their
        appearance)."""
        if self._search is None:
            self._search = ExactRetriever(self.tracks)
        return self._search.query(vectors, k)

    def near(self, point: Sequence[float], radius: float) -> list[str]:
        if not len(self.places):
            return []
        d = np.linalg.norm(self.places - np.asarray(point, dtype=np.float64), axis=1)
        return [self.tracks[k].track_id for k in np.unique(self.owners[d <= radius])]


def _candidates(
    state: EnvironmentState,
    observations: Sequence[Observation],
    embeddings: Sequence[np.ndarray | None],
    config: Config,
    retriever: Retriever | None,
    compat: dict[str, set[str]],
    calibration: Calibration,
) -> list[list[str]]:
    """Each observation's candidate tracks (module docstring, step 1); `compat`: label key -> compatible keys."""
    members: dict[str, list[TrackState]] = defaultdict(list)
    track_keys: dict[str, set[str]] = {}
    for track in state.tracks.values():
        track_keys[track.track_id] = set(track.name_keys())
        for key in track.name_keys():
            members[key].append(track)
    pools: dict[str, _LabelGroup] = {}
    obs_keys = [label_key(o.label) for o in observations]
    for key in obs_keys:
        if key not in pools:
            keys = compat.get(key, {key})
            pools[key] = _LabelGroup(list({t.track_id: t for k in sorted(keys) for t in members.get(k, [])}.values()))

    trusted = calibration.informativeness >= config.reid.appearance_trusted_above
    top_k = config.reid.top_k
    with_emb = [i for i, e in enumerate(embeddings) if e is not None]
    retrieved: dict[int, list[tuple[str, float]]] = {}
    if with_emb and retriever is not None:
        mat = np.vstack([e for i in with_emb if (e := embeddings[i]) is not None])
        for i, hits in zip(with_emb, retriever.query(mat, top_k), strict=True):
            retrieved[i] = hits

    # The label pool's top k: the index's top k of every track, where it holds k of the pool; else (under an
    # embedder whose vectors all point alike, CLIP, other labels fill it) an exact search over the pool itself.
    pool_hits: dict[int, list[tuple[str, float]]] = {}
    short: dict[str, list[int]] = defaultdict(list)
    for i, hits in retrieved.items():
        key = obs_keys[i]
        keys = compat.get(key, {key})
        pool_hits[i] = [(tid, s) for tid, s in hits if track_keys.get(tid, set()) & keys]
        if len(pool_hits[i]) < top_k < len(pools[key].tracks):
            short[key].append(i)
    for key, rows in short.items():
        mat = np.vstack([e for i in rows if (e := embeddings[i]) is not None])
        pool_hits.update(zip(rows, pools[key].top(mat, top_k), strict=True))

    out: list[list[str]] = []
    for i, (obs, key) in enumerate(zip(observations, obs_keys, strict=True)):
        group = pools[key]
        if len(group.tracks) <= top_k:
            out.append([t.track_id for t in group.tracks])  # (the pool's top k is all of it)
            continue
        hits = pool_hits.get(i, [])
        confident = trusted and any(
            calibration.posterior(s, effective_looks(state.tracks[tid].looks, config.reid.appearance_rate)) >= 0.5
            for tid, s in hits
        )
        # Every compatible track is a candidate unless appearance is trusted here, or the pool is too large for
        # that (then the top k by appearance and the tracks nearby still are).
        if confident or (len(group.tracks) > config.reid.exhaustive_up_to and i in retrieved):
            chosen = dict.fromkeys(tid for tid, _ in hits)
            chosen.update(dict.fromkeys(group.near(obs.centroid, config.reid.near_candidate_radius_m)))
            out.append(list(chosen))
        else:
            out.append([t.track_id for t in group.tracks])
    return out


def _lone_pairs(
    state: EnvironmentState,
    observations: Sequence[Observation],
    compat: dict[str, set[str]],
    settled: dict[int, str] | None = None,
) -> dict[int, str]:
    """Observations that are the only one of their compatible labels (`compat`: label key -> compatible keys),
    facing the only such track; with `settled` (settled matches, observation -> track), once those observations and
    tracks are set aside."""
    settled = settled or {}
    taken = set(settled.values())
    tracks: dict[str, set[str]] = defaultdict(set)
    for t in state.tracks.values():
        if t.track_id not in taken:
            for n in t.names():
                tracks[label_key(n)].add(t.track_id)
    obs_keys = [label_key(o.label) for o in observations]
    per_key = Counter(k for i, k in enumerate(obs_keys) if i not in settled)
    out: dict[int, str] = {}
    for i, key in enumerate(obs_keys):
        if i in settled:
            continue
        keys = compat.get(key, {key})
        if sum(per_key[k] for k in keys) != 1:
            continue  # (an observation's key group is asked for its tracks only when it is alone in the session)
        partners = {tid for k in keys for tid in tracks.get(k, ())}
        if len(partners) == 1:
            out[i] = next(iter(partners))
    return out


Rows = dict[int, list[tuple[float, str]]]
Cols = dict[str, list[tuple[float, int]]]


def _competition(edges: dict[tuple[int, str], float]) -> tuple[Rows, Cols]:
    """Each observation's scored tracks and each track's scored observations."""
    rows: Rows = defaultdict(list)
    cols: Cols = defaultdict(list)
    for (i, tid), s in edges.items():
        rows[i].append((s, tid))
        cols[tid].append((s, i))
    return rows, cols


def _margin(i: int, tid: str, s: float, rows: Rows, cols: Cols) -> float:
    """How far the pair's score `s` lies above every competitor: the observation's other tracks and the track's
    other observations."""
    competitors = [x for x, t in rows[i] if t != tid] + [x for x, j in cols[tid] if j != i]
    return s - max(competitors) if competitors else s


def _settles(s: float, margin: float, rc: Any) -> bool:
    """A high score and a clear margin over every competitor: the pair sets its observation and track aside."""
    return s >= rc.accept_score and margin >= rc.clear_margin


def _clear(e: ev.Evidence, s: float, margin: float, rc: Any) -> bool:
    """A hard-rule match: a settled pair whose calibrated appearance does not say "more likely another
    object"."""
    clear_look = e.e_feature is None or e.feature_factor == 0.0 or e.e_feature >= 0.5
    return _settles(s, margin, rc) and clear_look


def _vetoed(e: ev.Evidence, calibration: Calibration, rc: Any) -> bool:
    """Calibrated, informative appearance all but rules the pair out: another object, wherever it stands. Only
    once the environment has shown look-alike candidates apart (label-compatible negatives): that objects of
    different classes look different says little about two objects of one label."""
    return (
        e.e_feature is not None
        and e.feature_factor >= rc.appearance_trusted_above
        and calibration.compatible_negatives >= rc.appearance_veto_min_compatible
        and e.e_feature < rc.appearance_veto_posterior
    )


def _components(n_obs: int, edges: dict[tuple[int, str], float]) -> list[tuple[list[int], list[str]]]:
    parent: dict[Any, Any] = {}

    def find(x: Any) -> Any:
        while parent.setdefault(x, x) != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    for i, tid in edges:
        parent[find(("o", i))] = find(("t", tid))
    groups: dict[Any, tuple[dict[int, None], dict[str, None]]] = {}
    for i, tid in edges:
        g = groups.setdefault(find(("o", i)), ({}, {}))
        g[0].setdefault(i, None)
        g[1].setdefault(tid, None)
    return [(list(o), list(t)) for o, t in groups.values()]


def _assign(edges: dict[tuple[int, str], float], n_obs: int, reject_score: float) -> dict[int, str]:
    """The most likely one-to-one assignment within each connected group. A pair's score is the probability that
    it is one object, so an assignment is weighed by its pairs' summed log-odds: summed scores made two pairs of
    0.66 and 0.80 outweigh one of 0.95 (odds 2 and 4 against 19). Each pair's log-odds are counted above those of
    `reject_score`, the weakest pair that may still match (a pair just below even odds reaches the judge when
    nothing competes for it). An observation may stay unassigned: a pair that is no edge costs nothing, so one
    strong pair is never given up for two weak ones that would leave nobody unassigned."""
    result: dict[int, str] = {}
    floor = ev.logit(reject_score)
    by_obs: dict[int, list[tuple[str, float]]] = defaultdict(list)
    for (i, tid), score in edges.items():
        by_obs[i].append((tid, score))
    for obs_ids, track_ids in _components(n_obs, edges):
        if len(obs_ids) == 1 and len(track_ids) == 1:
            result[obs_ids[0]] = track_ids[0]
            continue
        col = {tid: c for c, tid in enumerate(track_ids)}
        cost = np.zeros((len(obs_ids), len(track_ids)))
        edge = np.zeros(cost.shape, dtype=bool)
        for r, i in enumerate(obs_ids):
            for tid, score in by_obs[i]:
                cost[r, col[tid]] = floor - ev.logit(score)
                edge[r, col[tid]] = True
        rows, cols = linear_sum_assignment(cost)
        for r, c in zip(rows, cols, strict=True):
            if edge[r, c]:
                result[obs_ids[r]] = track_ids[c]
    return result


def associate(
    state: EnvironmentState,
    session_index: int,
    observations: Sequence[Observation],
    embeddings: Sequence[np.ndarray | None],
    config: Config,
    judge: Judge,
    retriever: Retriever | None = None,
    labels: LabelMatcher | None = None,
    calibrations: Sequence[Calibration] | None = None,
    across_labels: Sequence[Calibration] | None = None,
) -> AssociationResult:
    """Re-identify a session's observations. `calibrations` (one per observation) give appearance its meaning
    here (without them, appearance carries no weight); `across_labels` its meaning against objects of other
    labels, for an observation that may be a track under another name (default: `calibrations`); `labels`
    decides label compatibility (keys only without one)."""
    rc = config.reid
    labels = labels or LabelMatcher()
    if calibrations is None:
        calibrations = [Calibration()] * len(observations)
    calibration = calibrations[-1] if calibrations else Calibration()
    if not state.tracks or not config.use_reid:
        rule = "first observation of the environment" if config.use_reid else "re-identification disabled"
        return AssociationResult([Assignment(o, Decision.NEW_TRACK, rule=rule) for o in observations])

    if not rc.use_retrieval:
        retriever = None
    elif retriever is None:
        retriever = ExactRetriever(list(state.tracks.values()))
    # Label compatibility among this session's labels and the tracks' names, once for every step below.
    compat = labels.groups([n for t in state.tracks.values() for n in t.names()] + [o.label for o in observations])
    cands = _candidates(state, observations, embeddings, config, retriever, compat, calibration)
    fixed_v = None if config.use_volatility else config.fixed_volatility

    lone = _lone_pairs(state, observations, compat)
    pair: dict[tuple[int, str], ev.Evidence] = {}
    edges: dict[tuple[int, str], float] = {}
    vetoed: set[tuple[int, str]] = set()

    def score(i: int, tid: str, alone: bool) -> None:
        at, track = observations[i].centroid, state.tracks[tid]
        e = ev.compute(at, embeddings[i], track, session_index, rc, calibrations[i], fixed_v, alone)
        pair[(i, tid)] = e
        edges.pop((i, tid), None)
        vetoed.discard((i, tid))
        s = e.score(rc)
        if s < rc.reject_score:
            return
        if _vetoed(e, calibrations[i], rc):
            vetoed.add((i, tid))
        else:
            edges[(i, tid)] = s

    for i, tids in enumerate(cands):
        for tid in tids:
            score(i, tid, lone.get(i) == tid)
    assigned = _assign(edges, len(observations), rc.reject_score)
    # Once the settled matches are made, an observation left alone with its labels facing the only track left of
    # them is a lone pair too: the other chair matched in its place says nothing against this chair having moved.
    # A match settles by its score and margin; appearance alone is not asked again (it is in the score already,
    # and a poor crop of the other chair in its own place, with no rival near, settles it as well).
    row_best, col_best = _competition(edges)
    settled = {
        i: t
        for i, t in assigned.items()
        if _settles(edges[(i, t)], _margin(i, t, edges[(i, t)], row_best, col_best), rc)
    }
    later = {i: t for i, t in _lone_pairs(state, observations, compat, settled).items() if i not in lone}
    for i, tid in later.items():
        if tid in cands[i]:
            score(i, tid, True)
    if later:
        assigned = _assign(edges, len(observations), rc.reject_score)
        del row_best, col_best  # (one pair of these at a time: at 10,000 observations each holds every edge)
        row_best, col_best = _competition(edges)

    result = AssociationResult([], pair_evidence=pair)
    claimed = set(assigned.values())
    for i, obs in enumerate(observations):
        proposed = assigned.get(i)
        if proposed is None:
            why = "no candidate track of this label" if not cands[i] else "no admissible candidate"
            result.assignments.append(
                Assignment(obs, Decision.NEW_TRACK, rule=why, evidence=_explain(i, cands[i], pair, rc, vetoed))
            )
            continue
        s = edges[(i, proposed)]
        e = pair[(i, proposed)]
        margin = _margin(i, proposed, s, row_best, col_best)
        explain = _explain(i, cands[i], pair, rc, vetoed)
        explain["margin"] = round(margin, 4)
        if _clear(e, s, margin, rc):
            result.assignments.append(Assignment(obs, Decision.MATCH, proposed, s, "clear evidence", evidence=explain))
            continue
        case = _case(state, session_index, obs, proposed, i, row_best, col_best, pair, rc)
        verdict = judge.decide(case)
        result.judge_calls += 1
        result.tokens_prompt += verdict.tokens_prompt
        result.tokens_completion += verdict.tokens_completion
        explain["judge"] = {"name": judge.name, "decision": verdict.decision.value, "reason": verdict.reason}
        rule = f"judge {judge.name}"
        if verdict.decision == Decision.MATCH and verdict.track_id is not None:
            chosen = verdict.track_id
            if chosen == proposed or (chosen not in claimed and (i, chosen) in edges):
                if chosen != proposed:
                    claimed.discard(proposed)
                    claimed.add(chosen)
                result.assignments.append(
                    Assignment(obs, Decision.MATCH, chosen, edges[(i, chosen)], rule, evidence=explain)
                )
                continue
            explain["judge"]["overruled"] = "named a track that is taken or not a candidate"
            result.assignments.append(
                Assignment(obs, Decision.HOLD, None, s, rule, held_track_id=proposed, evidence=explain)
            )
        elif verdict.decision == Decision.NEW_TRACK:
            claimed.discard(proposed)
            result.assignments.append(Assignment(obs, Decision.NEW_TRACK, None, s, rule, evidence=explain))
        else:
            result.assignments.append(
                Assignment(obs, Decision.HOLD, None, s, rule, held_track_id=proposed, evidence=explain)
            )
    _relabel(state, session_index, observations, embeddings, result, labels, across_labels or calibrations, rc, fixed_v)
    return result


def _relabel(
    state: EnvironmentState,
    session_index: int,
    observations: Sequence[Observation],
    embeddings: Sequence[np.ndarray | None],
    result: AssociationResult,
    labels: LabelMatcher,
    calibrations: Sequence[Calibration],
    rc: Any,
    fixed_v: float | None,
) -> None:
    """Labels are evidence, not only a gate: an observation about to found a track, where a track of another label
    that this session has not seen stands, is that track when everything but the label says so (a score that
    matches outright, and informative calibrated appearance that finds the two more likely one object than two),
    one to one. The text model misses synonyms a detector uses (rucksack / backpack at 0.36, shelves / bookcase at
    0.60), and an object renamed in place would otherwise disappear while a twin appeared on its spot. Appearance
    is read against objects of other labels (`calibrations` are those): the other story is another object standing
    there under its own name, not a look-alike of the track's label. A match that only the lone-pair prior made,
    against appearance, is asked the same: the only track of its labels may stand metres away while the object's
    own track, under the name it had last time, stands where it is."""
    taken = {a.track_id for a in result.assignments if a.track_id} | {
        a.held_track_id for a in result.assignments if a.held_track_id
    }
    free = [t for t in state.tracks.values() if t.track_id not in taken and t.position is not None]
    found: dict[tuple[int, str], ev.Evidence] = {}
    for i, a in enumerate(result.assignments):
        emb = embeddings[i]
        if (
            not (a.decision == Decision.NEW_TRACK or _lone_against_look(i, a, result.pair_evidence, rc))
            or emb is None
            or calibrations[i].informativeness < rc.appearance_trusted_above
        ):
            continue
        obs = observations[i]
        for t in free:
            refs = t.reference_positions()
            if min(distance(obs.centroid, p) for p in refs) > rc.near_candidate_radius_m:
                continue
            if any(labels.compatible(obs.label, n) for n in t.names()):
                continue  # a candidate already, and turned down
            e = ev.compute(obs.centroid, emb, t, session_index, rc, calibrations[i], fixed_v)
            if e.score(rc) >= rc.accept_score and e.e_feature is not None and e.e_feature >= 0.5:
                found[(i, t.track_id)] = e
    per_obs = Counter(i for i, _ in found)
    per_track = Counter(tid for _, tid in found)
    for (i, tid), e in found.items():
        if per_obs[i] == 1 and per_track[tid] == 1:
            before = result.assignments[i]
            result.assignments[i] = Assignment(
                before.observation,
                Decision.MATCH,
                tid,
                e.score(rc),
                "same place and look under another label",
                evidence={**before.evidence, "relabelled": {"track_id": tid, **e.as_dict(rc)}},
            )


def _lone_against_look(i: int, a: Assignment, pair: dict[tuple[int, str], ev.Evidence], rc: Any) -> bool:
    """A match that only the lone-pair prior made (without it the judge would not match), while calibrated
    appearance finds the pair more likely two objects: the only track of its labels is not the only story when a
    track of another label stands here."""
    e = pair.get((i, a.track_id)) if a.decision == Decision.MATCH and a.track_id else None
    if e is None or not e.lone or e.e_feature is None or e.e_feature >= 0.5:
        return False
    return replace(e, lone=False).score(rc) < rc.judge_match_score


def _explain(
    i: int,
    tids: Sequence[str],
    pair: dict[tuple[int, str], ev.Evidence],
    rc: Any,
    vetoed: set[tuple[int, str]],
) -> dict[str, Any]:
    """The best candidates' evidence; `vetoed` marks those the appearance veto made inadmissible."""
    scored = sorted(((pair[(i, t)].score(rc), t) for t in tids), reverse=True)[:5]
    return {
        "candidates": [
            {"track_id": t, **pair[(i, t)].as_dict(rc), **({"vetoed": True} if (i, t) in vetoed else {})}
            for _, t in scored
        ]
    }


def _case(
    state: EnvironmentState,
    session_index: int,
    obs: Observation,
    tid: str,
    i: int,
    row_best: Rows,
    col_best: Cols,
    pair: dict[tuple[int, str], ev.Evidence],
    rc: Any,
) -> JudgeCase:
    def cand(track_id: str) -> CandidateEvidence:
        e = pair[(i, track_id)]
        t = state.tracks[track_id]
        return CandidateEvidence(
            track_id=track_id,
            label=t.label,
            e_spatial=e.e_spatial,
            e_temporal=e.e_temporal,
            e_feature=e.e_feature if e.e_feature is not None else 0.5,
            appearance_weight=e.feature_factor if e.e_feature is not None else 0.0,
            e_motion=e.e_motion,
            e_occlusion=e.e_occlusion,
            score=e.score(rc),
            distance_m=e.distance_m,
            last_seen_session=t.last_seen_session,
            volatility=t.volatility,
        )

    others = [t for _, t in sorted(row_best[i], reverse=True) if t != tid][:4]
    return JudgeCase(
        environment=state.environment,
        session=session_index,
        observation_id=obs.id,
        label=obs.label,
        proposed_track_id=tid,
        candidates=tuple([cand(tid)] + [cand(t) for t in others]),
        competing_observations=sum(1 for _, j in col_best[tid] if j != i),
    )
