"""One session through the reasoning layer: re-identify, check alignment, detect changes, update.

`process_session` is pure: it takes the environment's state and returns the new state with everything
that changed (events, observation records, volatility rows, counts). The store commits the outcome in
one transaction, so a session is in memory wholly or not at all.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from ltmem.config import DEFAULT_CONFIG, Config
from ltmem.memory import volatility as vol
from ltmem.memory.alignment import AlignmentCheck, check
from ltmem.memory.geometry import as_vec3, unit
from ltmem.memory.judge import DeterministicJudge, Judge
from ltmem.memory.policy import Policy
from ltmem.memory.reid import Assignment, AssociationResult, Retriever, associate
from ltmem.memory.state import EnvironmentState, TrackState
from ltmem.models import (
    Action,
    Decision,
    Event,
    EventType,
    ObservationRecord,
    SessionFile,
    SessionRecord,
    Status,
)


@dataclass
class SessionOutcome:
    state: EnvironmentState
    record: SessionRecord
    events: list[Event]
    observations: list[ObservationRecord]
    volatility: list[tuple[str, int, float]]
    label_counts: dict[str, int]
    alignment: AlignmentCheck
    actions: dict[str, Action] = field(default_factory=dict)
    changed_tracks: set[str] = field(default_factory=set)

    def counts_by_type(self) -> dict[str, int]:
        return dict(Counter(e.type.value for e in self.events if e.session == self.record.index))


def normalise_embeddings(
    session: SessionFile, embeddings: Sequence[np.ndarray | None] | None
) -> list[np.ndarray | None]:
    """Unit-norm float32 embeddings, from the argument or else from the file's `embedding` fields."""
    out: list[np.ndarray | None] = []
    for i, obs in enumerate(session.observations):
        e = embeddings[i] if embeddings is not None else None
        if e is None and obs.embedding is not None:
            e = np.asarray(obs.embedding, dtype=np.float32)
        out.append(None if e is None else unit(np.asarray(e, dtype=np.float32)))
    return out


def process_session(
    state: EnvironmentState,
    session: SessionFile,
    embeddings: Sequence[np.ndarray | None] | None = None,
    *,
    config: Config = DEFAULT_CONFIG,
    judge: Judge | None = None,
    retriever: Retriever | None = None,
    prior: vol.PriorFn | None = None,
) -> SessionOutcome:
    """Run one session (the next in index order) against `state`; `state` itself is not modified."""
    idx = session.index
    if idx <= state.last_session:
        raise ValueError(f"session {idx} is not after the last ingested session {state.last_session}")
    new = state.clone()
    embs = normalise_embeddings(session, embeddings)
    dims = {len(e) for e in embs if e is not None}
    if dims:
        new.embedding_dim = new.embedding_dim or dims.pop()
    judge = judge or DeterministicJudge(config.reid)
    assoc = associate(new, idx, session.observations, embs, config, judge, retriever)
    alignment = check(new, assoc, config.alignment) if config.use_reid else AlignmentCheck(False, None, 0)
    labels = Counter(o.label for o in session.observations)
    record = SessionRecord(
        environment=session.environment,
        index=idx,
        id=session.session_id,
        recorded_at=session.session.recorded_at,
        metadata=dict(session.session.metadata),
        held=alignment.held,
        anchor_displacement_m=None
        if alignment.mean_displacement_m is None
        else round(alignment.mean_displacement_m, 4),
        anchors=alignment.anchors,
        observations=len(session.observations),
        judge_calls=assoc.judge_calls,
        tokens_prompt=assoc.tokens_prompt,
        tokens_completion=assoc.tokens_completion,
    )
    new.last_session = idx
    if alignment.held:
        return _held(new, session, assoc, alignment, record, dict(labels))

    policy = Policy(config, session.environment, idx)
    boxes = session.coverage.boxes if session.coverage is not None else None
    seen: set[str] = set()
    held_tracks: set[str] = set()
    obs_records: list[ObservationRecord] = []
    for a, emb in zip(assoc.assignments, embs, strict=True):
        obs = a.observation
        track_id: str | None = None
        if a.decision == Decision.MATCH and a.track_id is not None:
            track = new.tracks[a.track_id]
            policy.observed(track, obs)
            _blend_appearance(track, emb, config.reid.appearance_rate)
            seen.add(track.track_id)
            track_id = track.track_id
            record.matches += 1
        elif a.decision == Decision.NEW_TRACK:
            asked = prior(obs.label) if prior else None
            v0 = vol.label_prior(obs.label, config.volatility) if asked is None else asked
            track = TrackState(
                track_id=new.new_track_id(),
                label=obs.label,
                created_session=idx,
                v0=v0,
                volatility=v0,
                status=Status.PRESENT,
                position=as_vec3(obs.centroid),
                last_seen_session=idx,
                appearance=emb,
            )
            new.tracks[track.track_id] = track
            policy.appear(track, obs)
            seen.add(track.track_id)
            track_id = track.track_id
            record.new_tracks += 1
        else:
            if a.held_track_id:
                held_tracks.add(a.held_track_id)
            record.holds += 1
        obs_records.append(_obs_record(session, a, track_id))
    for track in new.tracks.values():
        if track.track_id not in seen:
            policy.missing(track, boxes, track.track_id in held_tracks)
    new.last_applied_session = idx
    changed = {e.track_id for e in policy.events if e.track_id} | set(policy.actions)
    return SessionOutcome(
        state=new,
        record=record,
        events=policy.events,
        observations=obs_records,
        volatility=policy.volatility,
        label_counts=dict(labels),
        alignment=alignment,
        actions=policy.actions,
        changed_tracks=changed,
    )


def _held(
    new: EnvironmentState,
    session: SessionFile,
    assoc: AssociationResult,
    alignment: AlignmentCheck,
    record: SessionRecord,
    labels: dict[str, int],
) -> SessionOutcome:
    """Session hold: only the alignment failure and the audit of what was seen are recorded."""
    event = Event(
        environment=session.environment,
        session=session.index,
        track_id=None,
        type=EventType.ALIGNMENT_FAILURE,
        decided_session=session.index,
        displacement_m=alignment.mean_displacement_m,
        details={"anchors": list(alignment.anchor_ids), "mean_anchor_displacement_m": alignment.mean_displacement_m},
    )
    obs_records = []
    for a in assoc.assignments:
        rec = _obs_record(session, a, None)
        rec.decision = Decision.HOLD
        rec.evidence = {**rec.evidence, "held": "session held by the structural integrity check"}
        obs_records.append(rec)
    return SessionOutcome(new, record, [event], obs_records, [], labels, alignment)


def _obs_record(session: SessionFile, a: Assignment, track_id: str | None) -> ObservationRecord:
    obs = a.observation
    return ObservationRecord(
        environment=session.environment,
        session=session.index,
        observation_id=obs.id,
        label=obs.label,
        centroid=as_vec3(obs.centroid),
        track_id=track_id,
        decision=a.decision,
        score=None if a.score is None else round(a.score, 4),
        evidence={"rule": a.rule, **a.evidence},
        volume=obs.volume,
        confidence=obs.confidence,
    )


def _blend_appearance(track: TrackState, emb: np.ndarray | None, rate: float) -> None:
    if emb is None:
        return
    if track.appearance is None:
        track.appearance = emb
    else:
        track.appearance = unit((1.0 - rate) * track.appearance + rate * emb).astype(np.float32)
